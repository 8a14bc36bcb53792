"""Unwrapping the board's wrapping ``ticks_us()`` clock into one monotonic ns timeline.

Within a boot, each new t_us advances the clock by ``(t_us - previous) mod ticks_period``
(docs/protocol.md, "Device time"), correct while frames arrive at least once per period.

Across boots (the board reset; tiltlog.wire.decoder decides when) the timeline keeps going forward:
the first frame of boot k > 0 is placed at the previous boot's last time plus that frame's own
t_us (ticks since the new boot began, assuming the board restarted less than one period before
it), at least 1 µs later. So ``time_ns`` never decreases over a whole recording, and the boot
index tells which stretch of it each device time belongs to. Boot 0 starts at its first t_us,
so there ``time_ns // 1000 % ticks_period == t_us``.
"""

from __future__ import annotations

import numpy as np

from tiltlog.firmware import binary_protocol as bp

_NS_PER_US = 1000
_MAX_PERIOD = 1 << 32  # t_us is a u32 on the wire


class DeviceClock:
    """Per-boot unwrap state of the device clock."""

    def __init__(self, ticks_period: int = bp.TICKS_PERIOD_RP2040) -> None:
        self.period = ticks_period
        self.boot = 0
        self.last_t: int | None = None  # raw t_us of this boot's last clocked frame
        self._us = 0  # unwrapped µs of that frame since this boot's origin
        self._base_ns = 0  # time_ns of this boot's origin
        self._last_ns: int | None = None  # the last time_ns handed out, any boot

    def set_period(self, ticks_period: int) -> None:
        """Adopt the board's reported period; a nonsense value is ignored, not trusted."""
        if 1 <= ticks_period <= _MAX_PERIOD:
            self.period = int(ticks_period)

    def new_boot(self) -> None:
        """The board reset: the next clocked frame starts a new unwrap."""
        self.boot += 1
        self.last_t = None

    def is_backwards(self, t: np.ndarray) -> np.ndarray:
        """Per value (int64 array, in order): did the clock step backwards from the one before?

        "Backwards" means ticks_diff < 0, i.e. the forward distance mod the period is over half
        a period; the first value is compared with this boot's last frame, if any.
        """
        back = np.zeros(len(t), dtype=bool)
        if len(t) == 0:
            return back
        prev = np.empty_like(t)
        prev[1:] = t[:-1]
        prev[0] = t[0] if self.last_t is None else self.last_t
        return ((t - prev) % self.period) > self.period // 2

    def steps(self, t: np.ndarray) -> np.ndarray:
        """Unwrapped time_ns (int64) of clocked frames with these t_us (int64), in order."""
        n = len(t)
        out = np.empty(n, dtype=np.int64)
        if n == 0:
            return out
        first = int(t[0])
        if self.last_t is None:
            self._start_boot(first)
        out[0] = self._us + (first - self.last_t) % self.period
        if n > 1:
            delta = t[1:] - t[:-1]
            delta %= self.period
            delta.cumsum(out=out[1:])
            out[1:] += out[0]
        self._us = int(out[-1])
        out *= _NS_PER_US
        out += self._base_ns
        self.last_t = int(t[-1])
        self._last_ns = int(out[-1])
        return out

    def step(self, t_us: int) -> int:
        """Scalar form of steps()."""
        return int(self.steps(np.array([t_us], dtype=np.int64))[0])

    def peek(self, t_us: int) -> int:
        """time_ns of t_us without advancing the clock (TRUTH frames repeat a SAMPLE's t_us).

        Taken the short way round, so a value just before the last one maps just before it.
        """
        if self.last_t is None:
            return (self._last_ns or 0) + max(t_us, 1) * _NS_PER_US
        delta = (t_us - self.last_t) % self.period
        if delta > self.period // 2:
            delta -= self.period
        return self._base_ns + (self._us + delta) * _NS_PER_US

    def _start_boot(self, t_us: int) -> None:
        if self._last_ns is None:
            self._base_ns = 0
            self._us = t_us
        else:
            self._base_ns = self._last_ns + max(t_us, 1) * _NS_PER_US
            self._us = 0
        self.last_t = t_us


def boot_spans(boot: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index of each board boot's run of samples, in order (boot is per sample)."""
    boot = np.asarray(boot)
    if len(boot) == 0:
        return []
    if boot[0] == boot[-1] and (boot == boot[0]).all():
        return [(0, len(boot))]  # one boot (nearly always): the recorder asks every batch
    edges = np.concatenate(([0], np.flatnonzero(np.diff(boot)) + 1, [len(boot)])).tolist()
    return list(zip(edges[:-1], edges[1:]))
