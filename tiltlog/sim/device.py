"""The simulated board: the firmware's own loop (tiltlog.firmware.main) on the emulated MPU6050.

``SimulatedDevice`` boots the firmware at construction (probe, configure, calibrate, HELLO with
seq 0), then idles until CMD_START, like a board plugged in. It runs ``Firmware.step()`` in
virtual time: after each step the virtual clock jumps to the deadline the step returned, so
nothing ever busy-waits. Its host side is a byte pipe: ``read()``, ``in_waiting``, ``write()``.

* ``speed=None`` (max): bytes are made on demand, as fast as the CPU allows: a read runs the
  board until it has the bytes asked for or has run a slice of virtual time. An idle board (not
  streaming, no command waiting) does not let virtual time pass: it waits for the host, so the
  same seed and the same commands give the same bytes however the host's reads are timed.
* ``speed=1.0`` (realtime) or any factor: virtual time follows wall time since construction
  (times the factor); a read waits up to its timeout, like a real port.

After each SAMPLE the firmware writes comes a TRUTH frame with the same seq: the scenario's
true angle (continuous, like the on-board filter's angle) and rate at the virtual instant the
burst read of that sample began. Once the scenario's duration has passed the board keeps
running, and the motion holds its final angle at rest (rate 0): a motor-driven wheel stops.

Faults (tiltlog.sim.faults) are applied where they happen: bit errors, lost bytes and
inserted bytes on the USB link, frame by frame; a stall makes the board's writes fail (it counts
them dropped, as on the board); a reset starts a new Firmware whose ticks restart from 0 while
physical time and the truth go on; a pulled cable ends the host side; EIO is the I2C bus's.
"""

from __future__ import annotations

import errno
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from serial import SerialException

from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware import config as fwconfig
from tiltlog.firmware.main import Firmware
from tiltlog.sim.clock import TICKS_PERIOD, VirtualClock, ticks_add, ticks_diff
from tiltlog.sim.faults import Counter, FaultCounts, FaultPlan, LinkInjector
from tiltlog.sim.hardware import build_hardware
from tiltlog.sim.i2c_bus import EioSchedule
from tiltlog.sim.profiles import profile
from tiltlog.sim.scenarios import Scenario, make_scenario
from tiltlog.sim.sensor_model import MotionTruth, SensorParams
from tiltlog.sim.url import SimOptions
from tiltlog.wire.columns import TRUTH_FRAME_SIZE, pack_truth_frames

# What pyserial's posix port raises when the USB device goes away under it.
READ_DISCONNECTED = (
    "device reports readiness to read but returned no data "
    "(device disconnected or multiple access on port?)"
)
WRITE_DISCONNECTED = "write failed: [Errno 5] Input/output error"

MAX_SLICE_NS = 250_000_000  # virtual time one read may run at max speed before returning
CHUNK = 16384  # bytes in_waiting makes ready at max speed when fewer are waiting
_BOARD_INPUT_CHUNK = 64  # the board's USB read takes at most this much per loop (main.py)
_MASK = TICKS_PERIOD - 1
_HALF = TICKS_PERIOD // 2
_SFS = bp.SAMPLE_FRAME_SIZE
_SAMPLE = bp.SAMPLE
_unpack_seq_t = struct.Struct("<HI").unpack_from

_TRUTH_BLANK = bytes(TRUTH_FRAME_SIZE)  # a TRUTH frame's place, filled in by _resolve_truth
_REPL_BANNER = (
    b"MicroPython v1.24.1 on 2024-11-29; Raspberry Pi Pico with RP2040\r\n"
    b'Type "help()" for more information.\r\n'
    b">>> "
)


class PlayedMotion:
    """A scenario's motion as the board plays it: timed from ``origin_s`` (the end of the
    board's first boot, calibration included: the motion a scenario describes starts once the
    board is ready, however long its calibration takes), and at rest at its final angle once
    ``duration_s`` has passed. Before the origin the board rests as the motion starts."""

    def __init__(self, motion: Callable[[np.ndarray], MotionTruth], duration_s: float) -> None:
        self.motion = motion
        self.duration_s = duration_s
        self.origin_s = 0.0

    def __call__(self, t_s: np.ndarray) -> MotionTruth:
        tau = np.asarray(t_s, dtype=float) - self.origin_s
        after = tau > self.duration_s
        truth = self.motion(np.minimum(tau, self.duration_s))
        if not after.any():
            return truth
        rate = np.where(after, 0.0, truth.rate_dps)
        accel = np.where(after, 0.0, truth.accel_dps2)
        # At rest after the end: no hand moves the board any more either.
        return truth._replace(
            rate_dps=rate,
            accel_dps2=accel,
            linear_h_g=np.where(after, 0.0, truth.linear_h_g),
            linear_v_g=np.where(after, 0.0, truth.linear_v_g),
        )


def played_scenario(options: SimOptions) -> Scenario:
    """The scenario a board with these options plays: its motion timed from the end of the
    board's boot (SimulatedDevice sets the origin) and held after its end."""
    scenario = make_scenario(options.scenario, options.scenario_options)
    return replace(scenario, motion=PlayedMotion(scenario.motion, scenario.duration_s))


class BoardClock:
    """The board's view of time: MicroPython's ``time`` API over the physical clock, with the
    ticks counted from the board's last reset (physical time goes on through a reset)."""

    TICKS_PERIOD = TICKS_PERIOD
    ticks_add = staticmethod(ticks_add)
    ticks_diff = staticmethod(ticks_diff)

    def __init__(self, clock: VirtualClock, *, start_us: int = 0) -> None:
        self.clock = clock
        self.offset_us = start_us  # ticks_us() = (offset_us + physical µs) mod TICKS_PERIOD

    def restart(self) -> None:
        """A reset: the RP2040's timer starts again from 0 now."""
        self.offset_us = -(self.clock.now_ns() // 1_000)

    # The hot path reads the VirtualClock's counter directly (same package): a method call
    # per ticks_us() would be a tenth of the whole loop's time.
    def ticks_us(self) -> int:
        c = self.clock
        c._now_ns += c.call_cost_ns
        return (self.offset_us + c._now_ns // 1_000) & _MASK

    def ticks_ms(self) -> int:
        c = self.clock
        c._now_ns += c.call_cost_ns
        return ((self.offset_us + c._now_ns // 1_000) // 1_000) & _MASK

    def ticks_cpu(self) -> int:
        return self.ticks_us()

    def sleep_us(self, us: int) -> None:
        self.clock.advance_ns(int(us) * 1_000)

    def sleep_ms(self, ms: int) -> None:
        self.clock.advance_ns(int(ms) * 1_000_000)

    def sleep(self, seconds: float) -> None:
        self.clock.advance_ns(round(seconds * 1e9))


class _ReadTimer:
    """The I2C bus as the firmware sees it, noting when each read transfer begins (the instant
    whose truth belongs to the sample it returns)."""

    def __init__(self, i2c, clock: VirtualClock) -> None:
        self._i2c = i2c
        self._clock = clock
        self._read = i2c.readfrom_mem_into
        self.last_read_ns = 0

    def readfrom_mem_into(self, addr, memaddr, buf, *, addrsize: int = 8):
        self.last_read_ns = self._clock._now_ns
        self._read(addr, memaddr, buf, addrsize=addrsize)

    def __getattr__(self, name):
        return getattr(self._i2c, name)


class _BoardPort:
    """The board's end of the USB cable, as Firmware(port=...) wants it."""

    def __init__(self, write, read) -> None:
        self.write = write
        self.read = read


def _eio_schedule(plan: FaultPlan, seed: int) -> EioSchedule | None:
    """When the I2C bus fails (faults eio, eio_burst, eio_at), or None for a sound bus."""
    if not plan.any_eio:
        return None
    return EioSchedule(
        windows=tuple((t, t + d) for t, d in plan.eio_windows),
        bursts_per_s=plan.eio_per_s,
        burst_s=plan.eio_burst_s,
        seed=seed,
    )


def _scheduled_events(plan: FaultPlan) -> list[tuple[int, str, float]]:
    """(virtual ns, what, how long) of the resets, stalls and the pulled cable, in time order."""
    events = [(round(t * 1e9), "reset", 0.0) for t in plan.resets_s]
    events += [(round(t * 1e9), "stall", d) for t, d in plan.stalls]
    if plan.unplug_s is not None:
        events.append((round(plan.unplug_s * 1e9), "unplug", 0.0))
    return sorted(events)


def _firmware_config(options: SimOptions, scenario: Scenario) -> dict | None:
    """The config.py settings the URL and the profile override (the board's defaults
    otherwise): the study's board ran its own program, with its own calibration."""
    config = dict(profile(scenario.profile).firmware)
    if options.rate_hz:
        config["sample_rate_hz"] = options.rate_hz
    if options.gyro_axis is not None:
        config["gyro_axis"] = options.gyro_axis  # e.g. the study's Exp 5 wrong axis
    return config or None


class SimulatedDevice:
    """A board running the firmware against the emulated sensor; host side: a byte pipe."""

    def __init__(
        self,
        options: SimOptions | None = None,
        *,
        params: SensorParams | None = None,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        options = options if options is not None else SimOptions()
        self.options = options
        plan = options.faults
        seed = options.seed
        self.scenario: Scenario = played_scenario(options)
        self.hardware = build_hardware(self.scenario, params=params, eio=_eio_schedule(plan, seed))
        self._phys = self.hardware.clock
        self.board_clock = BoardClock(self._phys, start_us=options.ticks_start)
        self._i2c = _ReadTimer(self.hardware.i2c, self._phys)
        self._port = _BoardPort(self._board_write, self._board_read)
        self._fw_config = _firmware_config(options, self.scenario)
        self._uid = b"SIM" + struct.pack(">I", seed & 0xFFFFFFFF) + b"\x00"

        self._counts = Counter()
        self._link = LinkInjector(plan, self._counts, seed=seed)
        self._link_next_ns = self._link.next_s * 1e9
        self._out = bytearray()  # bytes on their way to the host
        self._in = bytearray()  # host bytes the board has not read yet
        self._last_in = -1
        # TRUTH frames are packed in bulk when bytes leave (one vectorised truth evaluation):
        # where each goes in _out and the instant its sample was read.
        self._truth_pos: list[int] = []
        self._truth_ns: list[int] = []
        self._truth_fixed: dict[int, tuple[int, int]] = {}  # index -> seq, t_us when damaged

        self._events = _scheduled_events(plan)
        self._event_ns = self._events[0][0] if self._events else math.inf
        self._stalled = False
        self._stall_end_ns = 0
        self._stall_lost = False
        self._unplugged = False
        self._link_down = False  # stalled or unplugged: the board's writes fail

        self._max_speed = options.speed is None
        self._speed = options.speed or 1.0
        self._frozen = False  # max speed: idle, waiting for the host
        self._closed = False
        self._lock = threading.Lock()
        self._wall = wall_clock
        self.firmware: Firmware | None = None
        self.boots = 0
        self._next_ns = 0  # virtual time of the board's next step
        self._boot()
        self._start_motion()
        self._v0_ns = self._phys.now_ns()
        self._w0 = wall_clock()

    # -- what the recorder and the tests look at --------------------------------------------

    @property
    def scenario_duration_s(self) -> float:
        return self.scenario.duration_s

    @property
    def fault_counts(self) -> FaultCounts:
        return self._counts.snapshot(unplugged=self._unplugged, eio=self.hardware.i2c.eio_injected)

    @property
    def motion_start_s(self) -> float:
        """Physical (virtual) seconds since power-on at which the scenario's motion began: the
        end of the board's first boot, calibration included."""
        return self.scenario.motion.origin_s

    @property
    def virtual_time_s(self) -> float:
        """Physical (virtual) seconds since power-on."""
        return self._phys.now_s()

    @property
    def waiting_for_host(self) -> bool:
        """At max speed: the board is idle (or at the REPL) and virtual time stands still."""
        return self._max_speed and (
            self._frozen or self.firmware is None or not self.firmware.running
        )

    # -- host side ---------------------------------------------------------------------------

    @property
    def in_waiting(self) -> int:
        with self._lock:
            if self._max_speed:
                if len(self._out) < CHUNK:
                    self._run(self._phys.now_ns() + MAX_SLICE_NS, CHUNK)
            else:
                self._catch_up()
            if self._unplugged and not self._out:
                raise OSError(errno.EIO, "Input/output error")
            return len(self._out)

    def read(self, size: int = 1, timeout: float | None = None) -> bytes:
        """Up to ``size`` bytes; waits up to ``timeout`` wall seconds (None: until size)."""
        if size <= 0:
            return b""
        end = None if timeout is None else self._wall() + timeout
        while True:
            with self._lock:
                if self._max_speed:
                    self._run(self._phys.now_ns() + MAX_SLICE_NS, size)
                else:
                    self._catch_up()
                have = len(self._out)
                if have >= size or (self._unplugged and have):
                    return self._take(size)  # after a pull, what had arrived is still read
                if self._unplugged:
                    raise SerialException(READ_DISCONNECTED)
                waiting_for_host = self._max_speed and (self._frozen or self.firmware is None)
                next_ns = self._next_ns
            now = self._wall()
            if end is not None and now >= end:
                with self._lock:
                    return self._take(size)
            if self._max_speed and not waiting_for_host:
                continue  # more slices: the board has more to say
            # Sleep until the board's next step (realtime) or a while (max, waiting for the
            # host's next command, which another thread may write).
            pause = 0.001 if self._max_speed else self._wall_until(next_ns)
            if end is not None:
                pause = min(pause, end - now)
            time.sleep(max(0.0, min(pause, 0.01)))

    def write(self, data) -> int:
        with self._lock:
            if self._unplugged:
                raise SerialException(WRITE_DISCONNECTED)
            if not self._max_speed:
                self._catch_up()  # the bytes arrive now, not at the board's last step
            self._in += data
            self._frozen = False
            return len(data)

    def reset_input_buffer(self) -> None:
        with self._lock:
            self._resolve_truth()
            self._out.clear()

    def close(self) -> None:
        self._closed = True

    # -- running the board --------------------------------------------------------------------

    def _boot(self) -> None:
        # What boot() in firmware/main.py does, with the simulated bus, clock and port.
        self.boots += 1
        self.firmware = None
        fw = Firmware(
            self._i2c, self.board_clock, self._port, config=self._fw_config, uid=self._uid
        )
        try:
            fw.start()
        except OSError as err:  # SensorError: the board prints why and falls back to the REPL
            self._print(
                b"tiltlog firmware: %s\r\n" % str(err.args[0] if err.args else err).encode()
            )
            wiring = "wiring (config.py): SDA GP%d, SCL GP%d on I2C%d\r\n" % (
                fwconfig.SDA_PIN,
                fwconfig.SCL_PIN,
                fwconfig.I2C_ID,
            )
            self._print(wiring.encode() + _REPL_BANNER)
            return
        self.firmware = fw
        self._next_ns = self._phys.now_ns()

    def _start_motion(self) -> None:
        """The scenario's motion starts now that the board has booted and calibrated. The
        sensor samples made ahead of time are made again with the same noise, so the data
        follow the motion's new timing and every later draw is what it would have been."""
        self.scenario.motion.origin_s = self._phys.now_s()
        self.hardware.chip.remake_ahead()

    def _print(self, text: bytes) -> None:
        # REPL output is text on the same wire (whole lines, so the link's rules hold).
        if not self._link_down:
            self._out += text

    def _catch_up(self) -> None:
        elapsed = max(0.0, self._wall() - self._w0)
        self._run(self._v0_ns + round(elapsed * self._speed * 1e9), math.inf)

    def _wall_until(self, ns: float) -> float:
        return (ns - self._v0_ns) / (self._speed * 1e9) + self._w0 - self._wall()

    def _run(self, until_ns: float, want: float) -> None:
        """Step the board until virtual time ``until_ns`` or until ``want`` bytes wait (and, at
        max speed, no further than the moment it goes idle with no command to read)."""
        out = self._out
        phys = self._phys
        board = self.board_clock
        inbox = self._in
        freeze = self._max_speed
        postponed = False  # an event is due but must wait: step past it once
        while len(out) < want and not self._unplugged:
            fw = self.firmware
            if fw is None or not fw.running:
                return  # at the REPL: nothing more comes
            if self._frozen:
                if not inbox:
                    return
                self._frozen = False
            step = fw.step
            t = self._next_ns
            event_ns = self._event_ns
            # The hot loop: one firmware step per iteration, the clock jumping to its deadline.
            while t <= until_ns and len(out) < want:
                if t > phys._now_ns:
                    phys._now_ns = t
                if t >= event_ns and not postponed:
                    break
                if freeze and not inbox and not fw.streaming:
                    # Idle at max speed: skip the idle polls (they would only see no input)
                    # so the next command is read at the same virtual time however the host
                    # timed its reads.
                    break
                postponed = False
                deadline = step()
                now = phys._now_ns
                wait = (
                    (deadline - ((board.offset_us + now // 1_000) & _MASK) + _HALF) & _MASK
                ) - _HALF
                t = (now // 1_000 + wait) * 1_000 if wait > 0 else now
                if not fw.running:
                    break
            self._next_ns = t
            if t > until_ns or len(out) >= want:
                return
            if not fw.running:
                self._print(_REPL_BANNER)  # CMD_EXIT or Ctrl-C twice: main.py returns
                return
            if freeze and not fw.streaming and not inbox:
                self._frozen = True
                return
            if t >= self._event_ns:
                postponed = not self._event_due()  # the board may reset, stall, be unplugged

    def _event_due(self) -> bool:
        """Carry out the scheduled event due now, if it can happen; True if one did.

        A reset, a stall or a pull waits while the last frame with a seq was damaged or lost,
        so that the gap it left is seen by the host before a new seq 0 or another loss hides it.
        """
        now = self._phys.now_ns()
        if self._stalled and now >= self._stall_end_ns:
            self._stalled = False
            self._link_down = self._unplugged
        elif self._events and now >= self._events[0][0] and self._link.seq_ok:
            _, kind, length = self._events.pop(0)
            if kind == "reset":
                self._counts.resets += 1
                self._in.clear()  # whatever the host had sent is lost with the board's state
                self._last_in = -1
                self.board_clock.restart()
                self._boot()
            elif kind == "stall":
                self._counts.stalls += 1
                self._stalled = self._link_down = True
                self._stall_lost = False
                self._stall_end_ns = now + round(length * 1e9)
            else:
                self._unplugged = self._link_down = True
        else:
            return False
        head = self._events[0][0] if self._events else math.inf
        self._event_ns = min(head, self._stall_end_ns if self._stalled else math.inf)
        return True

    # -- the board's end of the cable -------------------------------------------------------

    def _board_write(self, frame):
        """The firmware's port.write: one whole frame; None when it would block."""
        if self._link_down:
            return self._blocked(frame)
        out = self._out
        now_ns = self._phys._now_ns
        n = len(frame)
        if now_ns < self._link_next_ns:
            out += frame
            if n == _SFS and frame[3] == _SAMPLE:
                # seq and t_us are read back from the frame in bulk by _resolve_truth
                self._truth_pos.append(len(out))
                self._truth_ns.append(self._i2c.last_read_ns)
                out += _TRUTH_BLANK  # filled in by _resolve_truth
            return n
        # The link may damage this frame: note its seq and t_us before it does.
        self._link.deliver(frame, out, now_ns * 1e-9)
        self._link_next_ns = self._link.next_s * 1e9
        if n == _SFS and frame[3] == _SAMPLE:
            self._truth_fixed[len(self._truth_pos)] = _unpack_seq_t(frame, 4)
            self._truth_pos.append(len(out))
            self._truth_ns.append(self._i2c.last_read_ns)
            out += _TRUTH_BLANK
        return n

    def _blocked(self, frame) -> None:
        if self._stalled:
            c = self._counts
            c.stall_frames += 1
            if len(frame) == _SFS and frame[3] == _SAMPLE:
                c.stall_samples += 1
            if not self._stall_lost:
                self._stall_lost = True
                c.stalls_with_loss += 1
            self._link.lost()
            self._link_next_ns = 0.0
        return None

    def _board_read(self):
        """The firmware's port.read: what the host sent, 64 bytes at most, never waiting; it
        stops after a second consecutive 0x03 (the rest is the REPL's), as on the board."""
        data = self._in
        if not data:
            return None
        chunk = bytes(data[:_BOARD_INPUT_CHUNK])
        end = bp.after_ctrl_c_twice(chunk, self._last_in)
        if end >= 0:
            chunk = chunk[:end]
        self._last_in = chunk[-1]
        del data[: len(chunk)]
        return chunk

    # -- bytes leaving -----------------------------------------------------------------------

    def _resolve_truth(self) -> None:
        """Fill in the TRUTH frames of the samples made since the last call, all at once."""
        pos = self._truth_pos
        if not pos:
            return
        out = self._out
        # Each SAMPLE ends where its TRUTH begins: its seq and t_us are 28..22 bytes before.
        # (A SAMPLE that lost a byte is one shorter; its values come from _truth_fixed.)
        first = max(0, pos[0] - _SFS)
        starts = np.array(pos) - (first + _SFS - 4)
        head = np.frombuffer(bytes(out[first : pos[-1]]), np.uint8)
        fields = head[starts[:, None] + np.arange(6)].copy()
        seq = fields[:, :2].view("<u2")[:, 0]
        t_us = fields[:, 2:].view("<u4")[:, 0]
        for i, (s, t) in self._truth_fixed.items():  # samples the link damaged
            seq[i] = s
            t_us[i] = t
        truth = self.scenario.truth(np.array(self._truth_ns, dtype=float) * 1e-9)
        frames = pack_truth_frames(seq, t_us, truth.angle_deg, truth.rate_dps)
        size = TRUTH_FRAME_SIZE
        # Every blank filled in at once (a slice assignment each was a tenth of the device's
        # time per sample); the view is let go before _out changes size again.
        view = np.frombuffer(out, np.uint8)
        places = np.array(pos)[:, None] + np.arange(size)
        view[places] = np.frombuffer(frames, np.uint8).reshape(-1, size)
        del view
        pos.clear()
        self._truth_ns.clear()
        self._truth_fixed.clear()

    def _take(self, size: int) -> bytes:
        self._resolve_truth()
        out = self._out
        data = bytes(out[:size])
        del out[:size]
        return data
