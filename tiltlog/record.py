"""`tiltlog record`: a board's stream into a recording, losing nothing that reached the host.

The session: open the port, ask the board who it is (CMD_GET_INFO → HELLO), optionally set
the rate and the on-board filter (each confirmed by the new HELLO that follows), start
streaming, then read → decode → write until the duration (device time),
Ctrl-C, SIGTERM or a pulled cable; always stop the board and finish the file. Every second the
chunk is closed and fsync'd (the writer writes /link by device time; the loop adds one when a
wall second brought no device time, a stalled board). The display and the keyboard are
optional collaborators (tiltlog.recording.live), so the same loop runs under tests without a
terminal.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import struct
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from tiltlog.errors import BoardError, ConfigError, Disconnected, NotATiltlogBoard, TiltlogError
from tiltlog.experiments import Experiment
from tiltlog.files import check_output_path
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import layout
from tiltlog.recording.ports import open_port
from tiltlog.recording.session import Session, default_output_path, utc_now_iso
from tiltlog.recording.terminal_text import for_terminal
from tiltlog.recording.writer import RecordingWriter
from tiltlog.wire.commands import CommandEncoder
from tiltlog.wire.decoder import StreamDecoder, merge_batches
from tiltlog.wire.device_info import DeviceInfo
from tiltlog.wire.records import Ack, Batch, Error, Hello, Reset, TextLine

DEVICE_TEXT_CHARS = 200  # the most of what the device printed that an error message quotes
HELLO_TIMEOUT_S = 5.0  # the board calibrates its gyro (~1 s) before it answers at power-up
REPLY_TIMEOUT_S = 3.0
READ_CHUNK = 65536
# While streaming, a read waits until this long after the previous one unless a batch's worth
# is already waiting. Each read costs the recorder a fixed amount whatever it brings (a batch
# to decode, convert and write: a few hundred µs here), and a USB full-speed port hands over
# 64 bytes, two samples, at a time: read as they came, a 1 kHz board cost 3-4 times the CPU
# per sample that 16 KB reads do (benchmarks/record.py). 50 ms is the port's read timeout
# (tiltlog.recording.ports), how long the loop already waits on a silent port, so Ctrl-C and
# the live panel (redrawn every 250 ms) are served as promptly as before. The wait is counted
# from the previous read, so it never adds to a slow iteration (an fsync): reads are at most
# max(50 ms, one iteration) apart, and 50 ms of a 1 kHz board (1.6 KB) sits well inside the
# kernel's 4 KB tty buffer (~125 ms of data).
BATCH_WAIT_S = 0.05
# A batch's worth: half that tty buffer (in_waiting never reaches 4 KB on a tty). After a
# read that brought this much the stream is faster than the wait could gather (a backlog, a
# simulated board at full speed behind a pty, whose 4 KB would otherwise be all a wait ever
# got): the next read does not wait.
BATCH_BYTES = 2048
# The reads of a real-time stream are decoded at once (a reply, a reset, a text line is seen as
# it comes), but handed to the writer together, up to this much device time (or this long
# after the first of them arrived): the writer's cost per batch (converting, formatting and
# indexing a batch takes some fifty numpy and list calls whatever its size) was, at a 1 kHz
# board's 50 samples a read, as much again as its cost per sample (benchmarks/record.py). A
# batch with anything but samples in it (a STATUS, a HELLO, a reset, text) is written with
# those before it at once, and so is everything before the loop writes anything itself (a
# marker, a log line, /link for a stall, a flush): the file's messages are those the reads
# would have given one by one. Only their publish_time (the host time the bytes had been
# received) is that of the latest read of the batch, at most this much later.
WRITE_EVERY_S = 0.25


@dataclass(frozen=True)
class RecordOptions:
    port: str
    output: Path | None = None
    duration_s: float | None = None
    rate_hz: int | None = None
    # None: the experiment a sim:// port's scenario reproduces (free when none), else free
    experiment: Experiment | None = None
    trial: int = 1
    note: str = ""
    ref_angles: tuple[float, ...] = ()  # empty: a sim:// scenario's own, else none
    force: bool = False
    live: bool = False
    # The on-board Kalman filter's parameters, sent with CMD_SET_FILTER before streaming; one
    # not given keeps the board's current value. None of them: the board's filter untouched.
    q_angle: float | None = None
    q_bias: float | None = None
    r_measure: float | None = None
    # HOST:PORT of a live Foxglove view (tiltlog.recording.live_view) served while recording;
    # None: no view.
    foxglove: str | None = None
    # A sim:// board runs in a process of its own, making its bytes while this one records
    # (tiltlog.sim.ahead): the same file, on two cores (tiltlog simulate). Other ports ignore it.
    ahead: bool = False

    def filter_values(self) -> dict[str, float]:
        """The filter parameters asked for, by DeviceInfo field name."""
        given = {"q_angle": self.q_angle, "q_bias": self.q_bias, "r_measure": self.r_measure}
        return {name: value for name, value in given.items() if value is not None}


# The command-line option of each filter parameter, for messages.
FILTER_OPTIONS = {"q_angle": "--q", "q_bias": "--q-bias", "r_measure": "--r"}


def parse_filter_value(option: str, text: str | None) -> float | None:
    """One filter parameter from the command line: a single positive number the board's 32-bit
    floats can hold. A list or a range is refused: the board runs one filter."""
    if text is None:
        return None
    text = text.strip()
    if "," in text or ":" in text:
        raise ConfigError(
            f"{option} takes one value when recording, not {text!r}: the board runs one "
            "filter (compare several with tiltlog replay or tiltlog tune on the recording)."
        )
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(
            f"{option} must be a number, e.g. {option} 0.001, not {text!r}."
        ) from None
    check_filter_value(option, value)
    return value


def check_filter_value(option: str, value: float) -> None:
    """A ConfigError unless value is positive, finite and survives the board's float32."""
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(
            f"{option} must be a positive finite number (a noise variance), not {value:g}."
        )
    try:
        as_f32 = _f32(value)
    except OverflowError:
        as_f32 = math.inf
    if not 0 < as_f32 < math.inf:
        raise ConfigError(
            f"{option} {value:g} does not fit the board's 32-bit floats (about 1e-45 to 3e38)."
        )


def _f32(value: float) -> float:
    """value as the board holds it (IEEE binary32, the SET_FILTER and HELLO fields)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


@dataclass
class LiveState:
    """What the live display shows; updated by the loop, read by the display."""

    path: Path
    port: str
    elapsed_s: float = 0.0
    device_s: float = 0.0
    samples: int = 0
    rate_hz: float = 0.0
    frames_ok: int = 0
    frames_lost: int = 0
    loss_percent: float = 0.0
    crc_errors: int = 0
    resets: int = 0
    bytes_discarded: int = 0
    angle_acc: float | None = None
    angle_board: float | None = None
    file_size: int = 0
    markers: int = 0
    last_text: str = ""
    typed: str = ""  # digits typed so far for a reference-angle marker


# The stop reason (RecordResult.stop_reason) of each signal that ends a recording early.
SIGNAL_STOPS = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}


@dataclass(frozen=True)
class RecordResult:
    path: Path
    samples: int
    duration_s: float
    stop_reason: str
    frames_lost: int
    crc_errors: int
    resets: int

    @property
    def stopped_by_signal(self) -> str | None:
        """The signal that ended the recording, maybe before its duration ("Ctrl-C" or
        "SIGTERM"), else None: a caller that needs the whole recording (simulate, demo) must
        not take it as done."""
        return self.stop_reason if self.stop_reason in SIGNAL_STOPS.values() else None

    def summary(self) -> str:
        rate = self.samples / self.duration_s if self.duration_s > 0 else 0.0
        return (
            f"Recorded {self.samples} samples ({self.duration_s:.1f} s at {rate:.1f} Hz) to "
            f"{self.path}; {self.frames_lost} frames lost, {self.crc_errors} CRC errors, "
            f"{self.resets} board resets; stopped by {self.stop_reason}."
        )


@dataclass
class _Stop:
    reason: str | None = None
    signals: list = field(default_factory=list)

    def request(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason


@contextlib.contextmanager
def _stop_on_signals(stop: _Stop):
    """SIGINT and SIGTERM end the recording cleanly instead of killing it mid-write."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}

    def handler(signum, _frame):
        stop.request(SIGNAL_STOPS[signum])

    for sig in SIGNAL_STOPS:
        previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class _Link:
    """The port, the decoder and the writer, glued: read → decode → write."""

    def __init__(self, port, writer: RecordingWriter) -> None:
        self.port = port
        self.writer = writer
        self.decoder = StreamDecoder()
        self.commands = CommandEncoder()
        self.text_seen: list[str] = []
        self.replies: dict[int, object] = {}
        self.resets_to_handle = 0  # board resets seen: it idles again until told to stream
        self.hellos = 0  # HELLO frames seen: one after a SET_FILTER confirms it
        self.filter: dict[str, float] | None = None  # what SET_FILTER set, kept for resets
        self._last_read = 0.0  # time.monotonic() after the latest read
        self._last_size = 0  # the bytes it brought
        self._held: list[Batch] = []  # decoded, not yet written (WRITE_EVERY_S says why)
        self._held_since = 0  # time.monotonic_ns() of the first of them
        self._held_host_ns = 0  # time.time_ns() of the latest of them
        # device time of their first and latest sample (None: none held)
        self._held_first_ns: int | None = None
        self._held_last_ns: int | None = None

    def send(self, encoded: tuple[int, bytes]) -> int:
        seq, frame = encoded
        try:
            self.port.write(frame)
        except Exception as err:  # pyserial raises SerialException, OSError, or its timeout
            raise _as_disconnect(err) from err
        return seq

    def pump(self, *, batch_s: float = 0.0) -> int:
        """Reads what is there (waits up to the port timeout) and records it; returns bytes.
        batch_s: unless BATCH_BYTES wait or the previous read brought as much, let bytes
        gather until that long after the previous read (BATCH_WAIT_S says why); 0 (answers to
        commands): read at once."""
        try:
            waiting = self.port.in_waiting
            if batch_s and waiting < BATCH_BYTES and self._last_size < BATCH_BYTES:
                pause = self._last_read + batch_s - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
                    waiting = self.port.in_waiting
            data = self.port.read(min(max(waiting, 1), READ_CHUNK))
        except Exception as err:
            raise _as_disconnect(err) from err
        # After a read that waited out the timeout for nothing, the next one does not wait
        # again first: a silent port comes round every timeout, as it did.
        self._last_read = time.monotonic() if data else -math.inf
        self._last_size = len(data)
        now = time.time_ns()
        batch = (
            self.decoder.feed(data, time.monotonic_ns())
            if data
            else self.decoder.poll(time.monotonic_ns())
        )
        for _index, record in batch.events:
            if isinstance(record, (Ack, Error)):
                self.replies[record.cmd_seq] = record
            elif isinstance(record, Reset):
                self.resets_to_handle += 1
            elif isinstance(record, Hello):
                self.hellos += 1
            elif isinstance(record, TextLine) and len(self.text_seen) < 20:
                self.text_seen.append(record.text)
        self._write(batch, now, hold=bool(batch_s))
        return len(data)

    def _write(self, batch: Batch, host_ns: int, *, hold: bool) -> None:
        """Hands the batch to the writer, with those held before it; or, when hold allows it,
        holds it for the next (WRITE_EVERY_S): a batch of samples and TRUTH frames alone, once
        the file has its first sample, while the held ones span less than WRITE_EVERY_S."""
        held = self._held
        samples = batch.samples
        empty = not len(samples) and not len(batch.truths)  # (nothing in it to write)
        if hold and not batch.events and self.writer.samples_written and (held or not empty):
            mono = time.monotonic_ns()
            if not empty:
                if not held:
                    self._held_since = mono
                held.append(batch)
                self._held_host_ns = host_ns
            if len(samples):  # (a batch may hold only the TRUTH of a sample read before)
                last = int(samples.device_time_ns[-1])
                if self._held_first_ns is None:
                    self._held_first_ns = int(samples.device_time_ns[0])
                self._held_last_ns = last
            every = WRITE_EVERY_S * 1e9  # (0: every batch at once, as each read came)
            span = 0 if self._held_first_ns is None else self._held_last_ns - self._held_first_ns
            if span >= every or mono - self._held_since >= every:
                self.write_held()
            return
        self.write_held()
        self.writer.handle(batch, host_ns)

    @property
    def seen_s(self) -> float:
        """The writer's seen_s (device seconds of the latest sample received), counting the
        held batches: the recording ends at its duration whether they are written yet or not."""
        if self._held_last_ns is not None:
            held_s = float(self.writer.device_seconds(self._held_last_ns))
            return max(self.writer.seen_s, held_s)
        return self.writer.seen_s

    def write_held(self) -> None:
        """Hands the held batches to the writer: before it is asked to write anything else."""
        self._held_first_ns = self._held_last_ns = None
        if self._held:
            held, self._held = self._held, []
            self.writer.handle(
                held[0] if len(held) == 1 else merge_batches(held), self._held_host_ns
            )

    def finish(self, *, stream_ended: bool) -> None:
        """The end of the recording. Only when the stream itself ended (the port failed) are
        held-back bytes a truncated frame; after a stop they were merely cut by our last read,
        and counting them as discarded would report link damage on a perfect link."""
        self.write_held()
        if stream_ended:
            self.writer.handle(self.decoder.finish(), time.time_ns())

    def command(self, encoded, what: str, timeout: float = REPLY_TIMEOUT_S) -> None:
        """Sends a command and waits for its ACK; an ERROR or silence is a clear failure."""
        seq = self.send(encoded)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.pump()
            reply = self.replies.pop(seq, None)
            if isinstance(reply, Ack):
                return
            if isinstance(reply, Error):
                message = for_terminal(reply.message, DEVICE_TEXT_CHARS)
                raise BoardError(f"The board refused to {what}: {message}.")
        raise BoardError(
            f"The board did not answer the request to {what} within {timeout:g} s; "
            "check the cable and try again."
        )

    def hello(self, timeout: float = HELLO_TIMEOUT_S) -> None:
        """Asks for HELLO until one arrives; a device that never answers is not our board."""
        deadline = time.monotonic() + timeout
        next_ask = 0.0
        while self.writer.device is None:
            now = time.monotonic()
            if now >= deadline:
                raise NotATiltlogBoard(_not_a_board_message(self.port.name, self.text_seen))
            if now >= next_ask:
                self.send(self.commands.get_info())
                next_ask = now + 1.0
            self.pump()


def _not_a_board_message(port: str, text: list[str]) -> str:
    if text:
        # Quoted with its control characters escaped: a device's ESC [2J must not clear the
        # user's screen through our message.
        quoted = " | ".join(t.strip() for t in text[:3] if t.strip())
        shown = for_terminal(quoted, DEVICE_TEXT_CHARS)
        return (
            f"The device on {port} sent no tiltlog HELLO within {HELLO_TIMEOUT_S:g} s, only "
            f"text ({shown}); it is probably running the MicroPython REPL without the tiltlog "
            f"firmware: run tiltlog firmware install --port {port}."
        )
    return (
        f"The device on {port} sent nothing tiltlog understands within {HELLO_TIMEOUT_S:g} s; "
        f"is it a board with the tiltlog firmware? (tiltlog firmware install --port {port})"
    )


def _as_disconnect(err: Exception) -> Disconnected:
    return Disconnected(f"the port failed ({err})")


def record_session(
    options: RecordOptions, *, display=None, keys=None, announce=None
) -> RecordResult:
    """Records until a stop condition; returns what was recorded. Raises TiltlogError.
    announce(text), if given, is told where the live Foxglove view listens."""
    if options.experiment is not None:
        Experiment.parse(options.experiment)  # an unknown name is refused before the port
    if options.duration_s is not None and options.duration_s <= 0:
        raise ConfigError(f"--duration must be positive, not {options.duration_s:g}.")
    if options.rate_hz is not None and not bp.MIN_RATE_HZ <= options.rate_hz <= bp.MAX_RATE_HZ:
        raise ConfigError(
            f"--rate must be between {bp.MIN_RATE_HZ} and {bp.MAX_RATE_HZ} Hz, "
            f"not {options.rate_hz}."
        )
    for name, value in options.filter_values().items():
        check_filter_value(FILTER_OPTIONS[name], value)
    if options.output is not None:
        check_output_path(options.output, force=options.force)  # before touching the port
    # The live view listens before the port is opened: an address in use is refused before
    # anything is asked of the board. It stops after the file is finished, however it ends.
    with _live_view(options.foxglove, announce) as view:
        port = open_port(options.port, ahead=options.ahead)
        try:
            scenario = getattr(port, "scenario", None)  # what a simulated board plays
            session = _session(options, scenario)
            path = options.output or default_output_path(session, datetime.now())
            check_output_path(path, force=options.force)
            scenario_end = getattr(port, "scenario_duration_s", None)
            if options.duration_s is None and scenario_end is not None:
                # The simulated device plays a scenario of known length (at full speed, by
                # default): without --duration, the recording is that scenario.
                options = dataclasses.replace(options, duration_s=float(scenario_end))
            if display is None and options.live:
                from tiltlog.recording.live import LiveDisplay

                display = LiveDisplay()
            if keys is None and options.live:
                from tiltlog.recording.live import KeyReader

                keys = KeyReader()
            return _record(port, path, session, options, display, keys, view)
        finally:
            with contextlib.suppress(Exception):
                port.close()


@contextlib.contextmanager
def _live_view(address: str | None, announce):
    """The live Foxglove view on address (None: no view, and foxglove is never imported)."""
    if address is None:
        yield None
        return
    from tiltlog.recording.live_view import LiveView

    view = LiveView.start(address)
    try:
        if announce is not None:
            announce(
                f"Foxglove live view on {view.url} (in Foxglove: Open connection, Foxglove "
                "WebSocket); the file keeps every sample."
            )
        yield view
    finally:
        view.stop()


def _session(options: RecordOptions, scenario) -> Session:
    """The session of this recording. What a simulated board plays says what is recorded:
    without --experiment, its scenario names the experiment (the study's experiment it
    reproduces; free for one that reproduces none), and without --ref-angles its reference
    angles are the session's. Given options always win."""
    experiment = options.experiment
    ref_angles = options.ref_angles
    if scenario is not None:
        if experiment is None:
            experiment = Experiment.numbered(scenario.experiment)
        if not ref_angles:
            ref_angles = tuple(scenario.reference_angles_deg)
    return Session(
        experiment=Experiment.FREE if experiment is None else experiment,
        trial=options.trial,
        note=options.note,
        ref_angles=ref_angles,
        started_utc=utc_now_iso(),
        port=options.port,
        scenario=options.port if options.port.startswith("sim://") else "",
    )


def _record(port, path, session, options, display, keys, view=None) -> RecordResult:
    writer = RecordingWriter(path, session)
    writer.limit_s = options.duration_s
    writer.started_ns = time.time_ns()  # /link's elapsed_s counts from here
    if view is not None:
        writer.listener = view.send  # every message the file gets, as written
    link = _Link(port, writer)
    stop = _Stop()
    state = LiveState(path=path, port=options.port)
    started = time.monotonic()
    failure: TiltlogError | None = None
    with (
        _stop_on_signals(stop),
        display or contextlib.nullcontext(),
        keys or contextlib.nullcontext(),
    ):
        try:
            link.send(link.commands.stop())  # a board left streaming by an earlier session
            link.hello()
            _start_streaming(link, options)
            writer.log(
                bp.LOG_INFO, f"recording started on {options.port}", "tiltlog", time.time_ns()
            )
            _loop(link, writer, options, stop, state, started, display, keys)
        except Disconnected as err:
            stop.request("the board disconnecting")
            link.write_held()  # what was received before the port failed comes first
            writer.log(bp.LOG_WARNING, f"port lost: {err}", "tiltlog", time.time_ns())
            failure = err
        except TiltlogError as err:
            failure = err
        finally:
            if not isinstance(failure, Disconnected):
                with contextlib.suppress(TiltlogError):
                    link.send(link.commands.stop())
            link.finish(stream_ended=isinstance(failure, Disconnected))
            writer.close(
                link.decoder.stats,
                stopped_by=stop.reason or "the end",
                requested_s=options.duration_s,
            )
    if writer.samples_written == 0 and failure is not None:
        path.unlink(missing_ok=True)  # nothing was recorded: leave no empty file behind
        raise failure
    stats = link.decoder.stats
    result = RecordResult(
        path=path,
        samples=writer.samples_written,
        duration_s=writer.duration_s,
        stop_reason=stop.reason or "the end",
        frames_lost=stats.frames_lost,
        crc_errors=stats.crc_errors,
        resets=stats.resets,
    )
    if isinstance(failure, Disconnected):
        raise Disconnected(
            f"The board disconnected after {result.duration_s:.1f} s; {path} is complete and "
            f"holds all {result.samples} samples received. Check the cable and record again."
        ) from failure  # (the failure itself, for a caller that discards the file: simulate)
    if failure is not None:
        # The same kind of failure, now saying that what was received is kept.
        raise type(failure)(
            f"{failure} {path} keeps the {result.samples} samples received."
        ) from failure
    return result


def _start_streaming(link: _Link, options: RecordOptions) -> None:
    """Sets what was asked and starts the stream: at the start and after every board reset (a
    reset board boots with its default rate and filter)."""
    if options.rate_hz is not None:
        link.command(link.commands.set_rate(options.rate_hz), f"set {options.rate_hz} Hz")
    if options.filter_values():
        _set_filter(link, options)
    link.command(link.commands.start(), "start streaming")


def _set_filter(link: _Link, options: RecordOptions) -> None:
    """CMD_SET_FILTER, confirmed: the board ACKs it and then sends a HELLO that must carry the
    new parameters. Only then are they what the board runs, and what the recording's
    tiltlog.device metadata (from that HELLO) says it runs."""
    if link.filter is None:
        # A parameter not given keeps the board's value at the start of the session (hello()
        # has run, so the device is known); after a reset the same values are sent again.
        current = link.writer.device
        wanted = {name: float(getattr(current, name)) for name in FILTER_OPTIONS}
        wanted.update({name: _f32(v) for name, v in options.filter_values().items()})
        link.filter = wanted
    wanted = link.filter
    what = f"set its filter to {_filter_text(wanted)}"
    hellos = link.hellos
    link.command(
        link.commands.set_filter(wanted["q_angle"], wanted["q_bias"], wanted["r_measure"]), what
    )
    deadline = time.monotonic() + REPLY_TIMEOUT_S
    reported = None
    while True:
        if link.hellos > hellos and link.writer.device is not None:
            reported = _filter_of(link.writer.device)
            if reported == wanted:
                return
        if time.monotonic() >= deadline:
            break
        link.pump()
    port = link.port.name
    if reported is None:
        raise BoardError(
            f"The board acknowledged the filter {_filter_text(wanted)} but sent no HELLO "
            f"confirming it within {REPLY_TIMEOUT_S:g} s, so the recording could not say what "
            f"it runs; update its firmware (tiltlog firmware install --port {port})."
        )
    raise BoardError(
        f"The board was asked for the filter {_filter_text(wanted)} but reports "
        f"{_filter_text(reported)}; update its firmware (tiltlog firmware install --port {port})."
    )


def _filter_of(device: DeviceInfo) -> dict[str, float]:
    return {name: float(getattr(device, name)) for name in FILTER_OPTIONS}


def _filter_text(values: dict[str, float]) -> str:
    return ", ".join(f"{FILTER_OPTIONS[name][2:]} {values[name]:g}" for name in FILTER_OPTIONS)


def _loop(link: _Link, writer, options, stop: _Stop, state, started, display, keys) -> None:
    next_flush = time.monotonic() + layout.FLUSH_INTERVAL_S
    next_display = 0.0
    # the rate by device time: reads come in batches (50 ms apart), so samples counted over a
    # wall second jitter by a batch while the board's own clock says what its rate is
    last_samples, last_rate_s = 0, writer.seen_s
    seen_s = writer.seen_s  # device time at the last flush
    while stop.reason is None:
        link.pump(batch_s=BATCH_WAIT_S)
        if link.resets_to_handle:
            # A reset board boots idle (new HELLO, seq 0): ask it to stream again.
            link.resets_to_handle = 0
            writer.log(
                bp.LOG_WARNING,
                "the board reset; asking it to stream again",
                "tiltlog",
                time.time_ns(),
            )
            _start_streaming(link, options)
        now = time.monotonic()
        if options.duration_s is not None and link.seen_s >= options.duration_s:
            stop.request("the duration")
        if keys is not None:
            for label, angle in keys.markers():
                link.write_held()  # the marker sits at the latest sample received
                writer.marker(label, angle, time.time_ns())
                state.markers += 1
            state.typed = keys.typed
        if now >= next_flush:
            link.write_held()  # every second received is durable
            device_s = writer.seen_s - last_rate_s
            new_samples = writer.samples_written - last_samples
            state.rate_hz = new_samples / device_s if device_s > 0 else 0.0
            last_samples, last_rate_s = writer.samples_written, writer.seen_s
            if writer.seen_s == seen_s:
                # No device time passed for a wall second (a stall, a silent board), so no
                # device second was crossed to bring a /link: one by the wall clock shows it.
                writer.silent_link(link.decoder.stats, time.time_ns())
            seen_s = writer.seen_s
            writer.flush()
            next_flush = now + layout.FLUSH_INTERVAL_S
        if display is not None and now >= next_display:
            _update_state(state, link, writer, now - started)
            display.update(state)
            next_display = now + 0.25


def _update_state(state: LiveState, link: _Link, writer: RecordingWriter, elapsed: float) -> None:
    stats = link.decoder.stats
    state.elapsed_s = elapsed
    state.device_s = writer.duration_s
    state.samples = writer.samples_written
    state.frames_ok = stats.frames_ok
    state.frames_lost = stats.frames_lost
    state.loss_percent = stats.loss_percent
    state.crc_errors = stats.crc_errors
    state.resets = stats.resets
    state.bytes_discarded = stats.bytes_discarded
    state.angle_acc = writer.last_acc_angle
    state.angle_board = writer.last_board_angle
    state.file_size = writer.file_size
    if link.text_seen:
        state.last_text = link.text_seen[-1]
