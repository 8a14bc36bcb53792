"""A virtual clock that stands in for MicroPython's ``time`` module.

The firmware calls ``time.ticks_us()``, ``time.ticks_diff()`` and ``time.sleep_us()``; handing it a
:class:`VirtualClock` instead runs its loop in virtual time: sleeping advances time instantly, and
every clock call also costs a little time, so a busy-wait on a deadline still terminates.
"""

from __future__ import annotations

#: The RP2040 port's ticks period (MICROPY_PY_TIME_TICKS_PERIOD): ticks live in [0, 2**30).
TICKS_PERIOD = 1 << 30
_TICKS_MAX = TICKS_PERIOD - 1
_TICKS_HALF = TICKS_PERIOD // 2


def ticks_add(ticks: int, delta: int) -> int:
    """Offset a ticks value by ``delta``, wrapping as MicroPython does (extmod/modtime.c)."""
    # MicroPython refuses deltas that ticks_diff could not give back, so do we.
    if not -_TICKS_HALF < delta < _TICKS_HALF:
        raise OverflowError("ticks interval overflow")
    return (ticks + delta) & _TICKS_MAX


def ticks_diff(ticks1: int, ticks2: int) -> int:
    """Signed ``ticks1 - ticks2`` in [-2**29, 2**29), MicroPython's wrap-aware formula."""
    return ((ticks1 - ticks2 + _TICKS_HALF) & _TICKS_MAX) - _TICKS_HALF


class VirtualClock:
    """Virtual time with MicroPython's ``time`` API (ticks_*, sleep_*) on top.

    ``call_cost_ns`` is the time one ``ticks_*`` call takes (a few µs on an RP2040 running
    MicroPython); it is what makes ``while ticks_diff(deadline, ticks_us()) > 0: pass`` end.
    ``start_us`` offsets the ticks counter (not virtual time) so a test can begin just before a
    wrap. Virtual time itself starts at 0 at power-on and only ever moves forward.
    """

    TICKS_PERIOD = TICKS_PERIOD
    ticks_add = staticmethod(ticks_add)
    ticks_diff = staticmethod(ticks_diff)

    def __init__(self, *, call_cost_ns: int = 2_000, start_us: int = 0) -> None:
        if call_cost_ns < 0:
            raise ValueError("The clock's per-call cost cannot be negative.")
        self.call_cost_ns = int(call_cost_ns)
        self._start_us = int(start_us) % TICKS_PERIOD
        self._now_ns = 0

    # -- virtual time, for the simulator and tests -------------------------------------------

    def now_ns(self) -> int:
        """Virtual nanoseconds since power-on (never wraps)."""
        return self._now_ns

    def now_s(self) -> float:
        """Virtual seconds since power-on, the time base of scenario ground truth."""
        return self._now_ns * 1e-9

    def advance_ns(self, ns: int) -> None:
        """Let ``ns`` nanoseconds pass (an I2C transfer, a computation)."""
        if ns > 0:
            self._now_ns += int(ns)

    # -- MicroPython's time API ----------------------------------------------------------------

    def ticks_us(self) -> int:
        self._now_ns += self.call_cost_ns
        return (self._start_us + self._now_ns // 1_000) & _TICKS_MAX

    def ticks_ms(self) -> int:
        self._now_ns += self.call_cost_ns
        return ((self._start_us + self._now_ns // 1_000) // 1_000) & _TICKS_MAX

    def ticks_cpu(self) -> int:
        # The RP2040 port's ticks_cpu counts microseconds too.
        return self.ticks_us()

    def sleep_us(self, us: int) -> None:
        self.advance_ns(int(us) * 1_000)

    def sleep_ms(self, ms: int) -> None:
        self.advance_ns(int(ms) * 1_000_000)

    def sleep(self, seconds: float) -> None:
        self.advance_ns(round(seconds * 1e9))
