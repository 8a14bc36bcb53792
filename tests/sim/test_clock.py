import pytest
from hypothesis import given
from hypothesis import strategies as st

from tiltlog.sim.clock import TICKS_PERIOD, VirtualClock, ticks_add, ticks_diff

HALF = TICKS_PERIOD // 2
ticks = st.integers(0, TICKS_PERIOD - 1)


def reference_ticks_diff(a: int, b: int) -> int:
    """MicroPython's extmod/modtime.c formula, as the brief states it."""
    return ((a - b + HALF) & (TICKS_PERIOD - 1)) - HALF


def test_period_is_the_rp2040s():
    assert TICKS_PERIOD == 2**30


@given(ticks, ticks)
def test_ticks_diff_matches_micropython_formula(a, b):
    assert ticks_diff(a, b) == reference_ticks_diff(a, b)
    assert -HALF <= ticks_diff(a, b) < HALF


@given(ticks, st.integers(-HALF + 1, HALF - 1))
def test_ticks_add_then_diff_gives_delta_back(t, delta):
    later = ticks_add(t, delta)
    assert 0 <= later < TICKS_PERIOD
    assert ticks_diff(later, t) == delta
    assert ticks_diff(t, later) == -delta


@pytest.mark.parametrize("delta", [HALF, -HALF, 3 * HALF])
def test_ticks_add_refuses_what_ticks_diff_cannot_return(delta):
    with pytest.raises(OverflowError):
        ticks_add(0, delta)


def test_ticks_us_wraps_and_diff_stays_small_across_the_wrap():
    clock = VirtualClock(call_cost_ns=0, start_us=TICKS_PERIOD - 500)
    before = clock.ticks_us()
    assert before == TICKS_PERIOD - 500
    clock.sleep_us(1_500)
    after = clock.ticks_us()
    assert after == 1_000  # wrapped
    assert clock.ticks_diff(after, before) == 1_500
    assert clock.now_ns() == 1_500_000  # virtual time itself never wraps


def test_sleep_advances_virtual_time_exactly():
    clock = VirtualClock(call_cost_ns=0)
    clock.sleep_ms(250)
    clock.sleep_us(30)
    clock.sleep(0.5)
    assert clock.now_ns() == 750_030_000
    assert clock.ticks_ms() == 750
    assert clock.now_s() == pytest.approx(0.75003)


def test_busy_wait_on_a_deadline_terminates_through_the_call_cost():
    clock = VirtualClock(call_cost_ns=3_000)
    deadline = ticks_add(clock.ticks_us(), 1_000)
    calls = 0
    while ticks_diff(deadline, clock.ticks_us()) > 0:
        calls += 1
    assert 300 <= calls <= 340
    assert ticks_diff(clock.ticks_us(), deadline) >= 0


def test_ticks_ms_wraps_at_the_same_period():
    clock = VirtualClock(call_cost_ns=0)
    clock.advance_ns(TICKS_PERIOD * 1_000_000 + 7_000_000)
    assert clock.ticks_ms() == 7


def test_negative_call_cost_is_refused():
    with pytest.raises(ValueError):
        VirtualClock(call_cost_ns=-1)
