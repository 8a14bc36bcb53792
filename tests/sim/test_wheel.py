import math

import numpy as np
import pytest

from tiltlog.estimation.angles import wrap_deg
from tiltlog.sim.wheel import (
    UnbalancedWheel,
    UnbalancedWheelMotion,
    integrate,
    push_schedule,
    turns_and_swings,
)


def _wheel(**changes) -> UnbalancedWheel:
    base = dict(period_s=4.0, decay_s=8.0, push_dps=204.0, push_s=0.5,
                push_due_s=push_schedule(0.0, 15.0, 30.0), duration_s=30.0)  # fmt: skip
    return UnbalancedWheel(**{**base, **changes})


def test_small_swings_have_the_pendulum_period():
    # A gentle push (to 1 °/s): the wheel swings by under a degree, a linear pendulum.
    sol = integrate(_wheel(push_dps=1.0, push_s=0.05, decay_s=1e9, push_due_s=(0.0,)))
    after = sol.t_s > 0.1
    t, a = sol.t_s[after], sol.angle_rad[after]
    ups = t[1:][(a[:-1] < 0) & (a[1:] >= 0)]
    assert np.max(np.abs(a)) < math.radians(1)
    assert np.mean(np.diff(ups)) == pytest.approx(4.0, rel=1e-4)


def test_without_friction_the_energy_is_kept_and_rk4_converged():
    wheel = _wheel(decay_s=1e12, push_due_s=(0.0,))
    sol = integrate(wheel)
    w0sq = wheel.omega0_rad_s**2
    energy = 0.5 * sol.rate_rad_s**2 + w0sq * (1 - np.cos(sol.angle_rad))
    after = sol.t_s > 1.0
    assert np.ptp(energy[after]) < 1e-9 * energy[after][0]
    half = integrate(wheel, step_s=0.0005)
    assert np.max(np.abs(half.angle_rad[::2] - sol.angle_rad)) < math.radians(1e-6)


def test_rate_and_acceleration_are_the_angles_derivatives():
    sol = integrate(_wheel())
    dt = sol.t_s[1] - sol.t_s[0]
    smooth = np.abs(np.diff(sol.accel_rad_s2, prepend=0.0)) < 0.1  # away from push edges
    smooth &= np.roll(smooth, 1) & np.roll(smooth, -1)
    smooth[[0, -1]] = False
    assert np.count_nonzero(~smooth) < 0.01 * smooth.size  # (the hand's contact on and off)
    rate = np.gradient(sol.angle_rad, dt)
    assert np.allclose(rate[smooth], sol.rate_rad_s[smooth], atol=1e-5)
    accel = np.gradient(sol.rate_rad_s, dt)
    assert np.allclose(accel[smooth], sol.accel_rad_s2[smooth], atol=1e-4)


def test_the_hand_pushes_at_the_bottom_going_forwards_and_no_faster_than_it_moves():
    wheel = _wheel()
    sol = integrate(wheel)
    assert sol.push_starts_s[0] == 0.0 and len(sol.push_starts_s) == 2
    for start in sol.push_starts_s[1:]:
        i = int(round(start / 0.001))
        assert start >= 15.0
        assert abs(wrap_deg(math.degrees(sol.angle_rad[i]))) < 1.0 and sol.rate_rad_s[i] > 0
    pushing = sol.accel_rad_s2 + wheel.omega0_rad_s**2 * np.sin(sol.angle_rad)
    pushing += sol.rate_rad_s / wheel.decay_s
    hand = pushing > 1.0
    assert np.all(np.degrees(sol.rate_rad_s[hand]) < 204.0 + 1.0)


def test_it_turns_then_rocks_about_its_heavy_side_each_push():
    wheel = _wheel()
    motion = UnbalancedWheelMotion(wheel, rest_s=2.0, radius_m=0.1)
    t = np.arange(0.0, 32.0, 0.001)
    truth = motion(t)
    assert np.all(truth.angle_deg[t < 2.0] == 0) and np.all(truth.rate_dps[t < 2.0] == 0)
    assert truth.radius_m == 0.1
    assert np.max(np.abs(truth.rate_dps)) < 250  # within the firmware's default gyro range
    starts = list(motion.push_starts_s) + [32.0]
    for begin, end in zip(starts, starts[1:]):
        stretch = (t >= begin) & (t < end)
        _, reversals = turns_and_swings(truth.angle_deg[stretch])
        assert np.ptp(truth.angle_deg[stretch]) > 360  # over the top: acc angle wraps at ±180°
        assert reversals >= 2  # and then back and forth
    wrapped = wrap_deg(truth.angle_deg)
    assert np.any(np.diff(wrapped) < -300)
