"""The simulated board in a process of its own, making its bytes ahead of the host.

At max speed the in-process device (tiltlog.sim.device) makes bytes only when the host reads,
so the board's loop and the host's decoding and writing take turns on one core: a simulation
runs at the speed of their sum. Here a child process runs the same ``SimulatedDevice`` and
makes, ahead of time, each batch the recorder's read will take (``in_waiting``, then a read of
that much: tiltlog.record's pump), sending them through a pipe while the host records the
previous ones, so both cores work.

The bytes, and how they are cut into batches, are those the in-process device gives for the
same calls. The board's behaviour depends only on the commands it gets and when, in its
virtual time, they arrive. A board idle at max speed does not let time pass (it waits for the
host), and that is when a recorder sends its commands: at the start, and after a reset (the
board boots idle). The one command sent while it streams is the last CMD_STOP, after which
nothing more is read. A command sent while it streams arrives wherever the board has got to,
as on a real board. The pipe bounds how far ahead it runs (one batch and the pipe's buffer).

Messages from the child: ``R`` (the board is up) or ``E`` (it could not be made) first, then
``D`` + bytes (a batch), ``I`` + how many writes it had (idle:
nothing comes until the host writes again; an ``I`` that crossed a later write is stale), ``E``
+ the pickled exception the device raised (a pulled cable), re-raised by the host's next call,
as the device itself would. The child leaves Ctrl-C and SIGTERM to the host, which stops the
board and closes the port.
"""

from __future__ import annotations

import multiprocessing
import pickle
import signal
import struct
import threading
import time

from serial import SerialException

READ_CHUNK = 65536  # the largest read the recorder makes (tiltlog.record.READ_CHUNK)
# in_waiting gathers the batches the child already sent until this many bytes wait: the
# recorder's own batch (tiltlog.record.BATCH_BYTES), so it does not wait for more, and no more,
# so that a batch still spans well under a device second at 100 Hz (the recorder closes chunks
# and writes /link at the device seconds a batch crosses).
DRAIN_BYTES = 2048
_READY, _DATA, _IDLE, _ERROR = b"R", b"D", b"I", b"E"
_CLOSE_WAIT_S = 2.0


def _serve(conn, url: str, timeout: float | None) -> None:
    """The child: a SimulatedDevice, read the way the recorder reads it, batch after batch."""
    from tiltlog.sim.device import SimulatedDevice
    from tiltlog.sim.url import parse_sim_url

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is the host's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    writes = 0
    try:
        try:
            device = SimulatedDevice(parse_sim_url(url))
        except Exception as err:  # said by the host's constructor, as the device's own would
            conn.send_bytes(_ERROR + pickle.dumps(err))
            return
        conn.send_bytes(_READY)
        while True:
            # The host's writes one at a time, each taken by the board before the next: the
            # board's timeline (and so every sample it reads) is then the same whether the host's
            # writes reach this process together or apart.
            if conn.poll():
                data = conn.recv_bytes()
                if not data:
                    return  # the host closed the port
                device.write(data)
                writes += 1
            try:
                waiting = device.in_waiting
                if waiting == 0 and device.waiting_for_host:
                    conn.send_bytes(_IDLE + struct.pack("<Q", writes))
                    conn.poll(None)  # nothing happens until the host writes
                    continue
                batch = device.read(min(max(waiting, 1), READ_CHUNK), timeout)
            except Exception as err:  # a pulled cable: the host's next read raises it
                conn.send_bytes(_ERROR + pickle.dumps(err))
                while conn.recv_bytes():  # until the host closes
                    pass
                return
            conn.send_bytes(_DATA + batch)
    except (BrokenPipeError, EOFError, ConnectionResetError):
        return  # the host went away


class AheadDevice:
    """The host's side: the byte pipe of SimulatedDevice (in_waiting, read, write), fed by the
    child. ``in_waiting`` waits for the child's next batch unless the board idles."""

    def __init__(self, url: str, *, timeout: float | None = None) -> None:
        # fork: the child starts at once with tiltlog already imported (spawn would import it
        # again, half a second before the first byte); nothing else runs in a recorder yet.
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self._conn, child = context.Pipe(duplex=True)
        self._process = context.Process(
            target=_serve, args=(child, url, timeout), name="tiltlog-sim-board", daemon=True
        )
        self._process.start()
        child.close()
        try:
            first = self._conn.recv_bytes()
        except EOFError:
            first = _ERROR + pickle.dumps(SerialException("the simulated board did not start"))
        if first != _READY:
            self.close()
            raise pickle.loads(first[1:])
        self._buffer = b""
        self._idle = False
        self._writes = 0  # sent to the child
        self._error: BaseException | None = None
        self._timeout = timeout
        self._lock = threading.Lock()

    def _noticed_a_dead_board(self) -> None:
        """An idle board sends nothing until the host writes, so a child that died while idle
        would go unnoticed: look for its end of the pipe (EOF) instead."""
        if self._idle and self._error is None and not self._process.is_alive():
            self._idle = False
            self._receive()

    @property
    def in_waiting(self) -> int:
        with self._lock:
            self._noticed_a_dead_board()
            if not self._buffer and not self._idle and self._error is None:
                self._receive()
            self._drain()
            if not self._buffer and self._error is not None:
                raise self._error
            return len(self._buffer)

    def read(self, size: int = 1, timeout: float | None = None) -> bytes:
        if size <= 0:
            return b""
        with self._lock:
            self._noticed_a_dead_board()
            if not self._buffer and not self._idle and self._error is None:
                self._receive()
            if not self._buffer:
                if self._error is not None:
                    raise self._error
                # Idle: nothing comes until the host writes, as the in-process device, which
                # waits out the timeout.
                wait = self._timeout if timeout is None else timeout
                if wait:
                    time.sleep(wait)
                return b""
            data, self._buffer = self._buffer[:size], self._buffer[size:]
            return data

    def write(self, data) -> int:
        data = bytes(data)
        with self._lock:
            if self._error is not None:
                raise self._error
            if data:
                self._conn.send_bytes(data)
                self._writes += 1
                self._idle = False
            return len(data)

    def _receive(self) -> None:
        """The child's next message; an idle that a later write has overtaken is skipped."""
        while True:
            try:
                message = self._conn.recv_bytes()
            except EOFError:  # the board's process ended without a word (killed)
                self._error = SerialException("the simulated board's process ended")
                return
            kind, body = message[:1], message[1:]
            if kind == _DATA:
                self._buffer += body
            elif kind == _IDLE:
                if struct.unpack("<Q", body)[0] < self._writes:
                    continue  # it went idle before our latest write reached it
                self._idle = True
            else:
                self._error = pickle.loads(body)
            return

    def _drain(self) -> None:
        """The batches the child has already sent, until DRAIN_BYTES wait: the child runs ahead
        a slice of virtual time at a time (0.25 s, 1.3 KB at 100 Hz), and a recorder that found
        fewer than its batch's bytes waiting would wait for more that are already here."""
        while (
            not self._idle
            and self._error is None
            and len(self._buffer) < DRAIN_BYTES
            and self._conn.poll(0)
        ):
            self._receive()

    def close(self) -> None:
        try:
            self._conn.send_bytes(b"")
        except OSError:
            pass
        self._conn.close()
        self._process.join(_CLOSE_WAIT_S)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(_CLOSE_WAIT_S)
