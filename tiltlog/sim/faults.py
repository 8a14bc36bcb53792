"""Faults of the USB link and the board, injected by the simulated device and counted exactly.

A fault plan comes from the ``faults=`` option of a ``sim://`` URL, ``name:value`` items
separated by commas (see docs/simulator.md): rates per second of virtual time for the link
faults and I2C bursts, times (and durations) for the board events.

Every link fault is applied to one frame the firmware writes, at the first frame at or after
its due time, and only when the frame before it arrived intact (and, for damage, when the last
frame carrying a sequence number did). That rule is what makes each injection show up in the
host's decoder (tiltlog.wire.decoder) exactly once, under its own counter, however faults mix:

* a bit flip (payload or CRC of a SAMPLE) is one CRC failure, one sequence gap of one frame and
  one discarded line of 32 bytes;
* a dropped byte (payload or CRC of a SAMPLE) is one CRC failure (the decoder reads one byte of
  the next frame into the CRC check, then resyncs on it), one gap of one frame, 31 bytes;
* a garbage run (1-16 control bytes between frames) is one discarded line of its length;
* a text line is one text line, a traceback four.

Damage is only applied to a frame in which, after the damage, no ``A5 5A`` follows the sync
and no ``\\n`` occurs (otherwise it waits for the next SAMPLE): a sync inside the damaged bytes
would be a second candidate frame and a second CRC failure, and a newline would split the
discarded bytes into lines, some of which might even pass as text.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields

from tiltlog.errors import FaultSpecError
from tiltlog.firmware import binary_protocol as bp


@dataclass(frozen=True)
class FaultPlan:
    """Which faults to inject and when; the default injects nothing."""

    bitflip_per_s: float = 0.0  # one bit flipped in a SAMPLE frame
    drop_per_s: float = 0.0  # one byte of a SAMPLE frame lost
    garbage_per_s: float = 0.0  # a run of 1-16 non-text bytes between frames
    text_per_s: float = 0.0  # one line of REPL output between frames
    traceback_per_s: float = 0.0  # a four-line MicroPython traceback between frames
    resets_s: tuple[float, ...] = ()  # board resets at these virtual times
    stalls: tuple[tuple[float, float], ...] = ()  # (start_s, length_s): USB delivers nothing
    unplug_s: float | None = None  # the cable is pulled at this virtual time
    eio_per_s: float = 0.0  # random I2C EIO bursts (EioSchedule.bursts_per_s)
    eio_burst_s: float = 0.005  # length of each random burst
    eio_windows: tuple[tuple[float, float], ...] = ()  # (start_s, length_s) of fixed EIO windows

    @property
    def link_rates(self) -> dict[str, float]:
        """The per-frame link faults that are switched on, with their rates."""
        rates = {
            "bitflip": self.bitflip_per_s,
            "drop": self.drop_per_s,
            "garbage": self.garbage_per_s,
            "text": self.text_per_s,
            "traceback": self.traceback_per_s,
        }
        return {name: rate for name, rate in rates.items() if rate > 0}

    @property
    def any_eio(self) -> bool:
        return self.eio_per_s > 0 or bool(self.eio_windows)


# name -> (kind of value, FaultPlan field)
_RATES = {
    "bitflip": "bitflip_per_s",
    "drop": "drop_per_s",
    "garbage": "garbage_per_s",
    "text": "text_per_s",
    "traceback": "traceback_per_s",
    "eio": "eio_per_s",
}
_SPANS = {"stall": "stalls", "eio_at": "eio_windows"}  # value START/LENGTH, repeatable
FAULT_NAMES = (*_RATES, "eio_burst", "reset", *_SPANS, "unplug")


def _number(item: str, text: str, *, positive: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultSpecError(f"The fault '{item}' needs a number, not '{text}'.") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        need = "greater than 0" if positive else "0 or more"
        raise FaultSpecError(f"The fault '{item}' needs a value {need}, not '{text}'.")
    return value


def parse_faults(text: str) -> FaultPlan:
    """A FaultPlan from ``name:value,name:value…`` (the ``faults=`` option of a sim:// URL)."""
    values: dict[str, object] = {}
    resets: list[float] = []
    spans: dict[str, list[tuple[float, float]]] = {name: [] for name in _SPANS}
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        name, sep, value = item.partition(":")
        name = name.strip()
        value = value.strip()
        if name not in FAULT_NAMES:
            raise FaultSpecError(
                f"There is no simulator fault '{name}'; the faults are {', '.join(FAULT_NAMES)}."
            )
        if not sep or not value:
            raise FaultSpecError(f"The fault '{name}' needs a value, written as {name}:VALUE.")
        if name in _RATES or name in ("eio_burst", "unplug"):
            key = _RATES.get(name, "eio_burst_s" if name == "eio_burst" else "unplug_s")
            if key in values:
                raise FaultSpecError(f"The fault '{name}' is given twice; give it once.")
            values[key] = _number(item, value, positive=name == "eio_burst")
        elif name == "reset":
            resets.append(_number(item, value))
        else:
            start, slash, length = value.partition("/")
            if not slash:
                raise FaultSpecError(
                    f"The fault '{item}' needs a start and a length in seconds, "
                    f"written as {name}:START/LENGTH, for example {name}:5/0.5."
                )
            spans[name].append((_number(item, start), _number(item, length, positive=True)))
    return FaultPlan(
        **values,
        resets_s=tuple(sorted(resets)),
        stalls=tuple(sorted(spans["stall"])),
        eio_windows=tuple(sorted(spans["eio_at"])),
    )


@dataclass(frozen=True)
class FaultCounts:
    """How many of each fault the simulated device has injected so far.

    Decoder counters they account for exactly (tiltlog.wire.decoder.LinkStats), with the rules in
    this module's docstring: ``crc_failures = bit_errors + dropped_bytes``;
    ``seq_gaps = bit_errors + dropped_bytes + stalls_with_loss``;
    ``frames_lost = bit_errors + dropped_bytes + stall_frames``;
    ``bytes_discarded = garbage_bytes + damaged_bytes``;
    ``lines_discarded = garbage_runs + bit_errors + dropped_bytes``;
    ``text_lines = text_lines`` (tracebacks included); ``resets = resets``.
    I2C errors are not link faults: ``eio`` failed reads show in STATUS.i2c_errors/dropped.
    """

    bit_errors: int = 0
    dropped_bytes: int = 0
    damaged_bytes: int = 0  # bytes of the damaged frames as delivered (32 or 31 each)
    garbage_runs: int = 0
    garbage_bytes: int = 0
    text_lines: int = 0  # every inserted line, tracebacks' lines included
    tracebacks: int = 0
    resets: int = 0
    stalls: int = 0  # stalls begun
    stalls_with_loss: int = 0  # stalls during which the board lost at least one frame
    stall_frames: int = 0  # frames the board could not send during stalls (all carry a seq)
    stall_samples: int = 0  # of which SAMPLE frames (they show in STATUS.dropped)
    unplugged: bool = False
    eio: int = 0  # I2C transfers failed with EIO (the bus's own count)

    def as_dict(self) -> dict[str, int | bool]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


# Bytes that can never be read as REPL text by the decoder, and are neither a sync byte nor
# a line separator (which would end the discarded run early).
_GARBAGE_BYTES = bytes(
    [
        0x00,
        0x01,
        0x02,
        0x05,
        0x06,
        0x07,
        0x0E,
        0x0F,
        0x10,
        0x11,
        0x12,
        0x13,
        0x14,
        0x15,
        0x16,
        0x17,
        0x18,
        0x19,
        0x1A,
        0x1C,
        0x1D,
        0x1E,
        0x1F,
        0x7F,
    ]
)
_TEXT_LINES = (
    b"free memory: %d bytes\r\n",
    b"I2C scan: [104]\r\n",
    b"gc.collect() took %d us\r\n",
)
_TRACEBACK = (
    b"Traceback (most recent call last):\r\n"
    b'  File "main.py", line 455, in <module>\r\n'
    b'  File "mpu6050.py", line 118, in read_raw\r\n'
    b"OSError: [Errno 5] EIO\r\n"
)
_TRACEBACK_LINES = _TRACEBACK.count(b"\n")
_SYNC = bp.SYNC
_SAMPLE = bp.SAMPLE
_SFS = bp.SAMPLE_FRAME_SIZE
_FIRST_DAMAGE = bp.HEADER_SIZE  # damage the payload or the CRC, never sync or header


class Counter:
    """The mutable tallies behind FaultCounts (the device and the injector add to it)."""

    def __init__(self) -> None:
        for f in fields(FaultCounts):
            setattr(self, f.name, f.default)

    def snapshot(self, **extra) -> FaultCounts:
        values = {f.name: getattr(self, f.name) for f in fields(FaultCounts)}
        values.update(extra)
        return FaultCounts(**values)


class LinkInjector:
    """Applies the plan's per-frame link faults to the frames the firmware writes.

    ``deliver(frame, out, now_s)`` appends the frame to ``out`` as the host will receive it.
    ``next_s`` is the earliest time the injector has anything to do: before it, the device may
    append frames itself (its fast path) after telling the injector nothing; whenever the
    injector needs to watch the next frame (after damage or a loss), ``next_s`` is 0.
    """

    def __init__(self, plan: FaultPlan, counter: Counter, *, seed: int) -> None:
        self._rates = plan.link_rates
        self._counter = counter
        # One generator per fault, so switching one fault on does not move the others.
        self._rng = {name: random.Random(f"tiltlog-sim:{seed}:{name}") for name in self._rates}
        self._due = {name: self._rng[name].expovariate(rate) for name, rate in self._rates.items()}
        self.seq_ok = True  # the last frame with a seq arrived intact (and none lost since)
        self.tail_ok = True  # the last bytes delivered end a valid frame or a whole line
        self.next_s = self._earliest()

    def _earliest(self) -> float:
        if not (self.seq_ok and self.tail_ok):
            return 0.0
        return min(self._due.values(), default=math.inf)

    def lost(self) -> None:
        """The board could not send a frame (a stall): its seq gap is still to be seen."""
        self.seq_ok = False
        self.next_s = 0.0

    def deliver(self, frame, out: bytearray, now_s: float) -> None:
        action = None
        if self.seq_ok and self.tail_ok:
            for name, due in self._due.items():
                if now_s >= due:
                    damaged = name in ("bitflip", "drop")
                    if damaged and not (len(frame) == _SFS and frame[3] == _SAMPLE):
                        continue
                    action = name
                    break
        if action is None:
            out += frame
        elif action in ("bitflip", "drop"):
            bad = self._damage(action, bytes(frame))
            if bad is None:  # this frame cannot carry it countably: try the next SAMPLE
                out += frame
                action = None
            else:
                out += bad
                c = self._counter
                if action == "bitflip":
                    c.bit_errors += 1
                else:
                    c.dropped_bytes += 1
                c.damaged_bytes += len(bad)
                self._reschedule(action, now_s)
                self.seq_ok = False  # the next frame with a seq must arrive to show the gap
                self.next_s = 0.0
                return
        else:
            out += self._insertion(action)
            out += frame
            self._reschedule(action, now_s)
        # An intact frame with a seq: any pending gap is now visible to the host.
        self.seq_ok = True
        self.tail_ok = True
        self.next_s = self._earliest()

    def _reschedule(self, name: str, now_s: float) -> None:
        self._due[name] = now_s + self._rng[name].expovariate(self._rates[name])

    def _damage(self, action: str, frame: bytes) -> bytes | None:
        rng = self._rng[action]
        pos = rng.randrange(_FIRST_DAMAGE, len(frame))
        if action == "bitflip":
            bad = bytearray(frame)
            bad[pos] ^= 1 << rng.randrange(8)
            bad = bytes(bad)
        else:
            bad = frame[:pos] + frame[pos + 1 :]
        if bad.find(_SYNC, 1) >= 0 or b"\n" in bad:
            return None
        return bad

    def _insertion(self, action: str) -> bytes:
        rng = self._rng[action]
        c = self._counter
        if action == "garbage":
            run = bytes(rng.choice(_GARBAGE_BYTES) for _ in range(rng.randint(1, 16)))
            c.garbage_runs += 1
            c.garbage_bytes += len(run)
            return run
        if action == "text":
            template = rng.choice(_TEXT_LINES)
            c.text_lines += 1
            return template % rng.randrange(100000) if b"%d" in template else template
        c.tracebacks += 1
        c.text_lines += _TRACEBACK_LINES
        return _TRACEBACK
