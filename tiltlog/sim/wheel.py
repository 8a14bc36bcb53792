"""The study's Exp 5 wheel as it was: unbalanced, and pushed by hand.

The study glued its board and a power bank to a filament-spool holder and turned it by hand;
"the MEGO portable power supply weighs 1 side of the wheel down significantly" (paper.md 6).
Such a wheel is a pendulum as well as a wheel: with its heavy side hanging at angle 0 it obeys

    θ'' = -ω0² sin θ - θ'/τ + push(t),      ω0 = 2π / period

(the unbalance m·g·d over the inertia, as the small-swing pendulum frequency; the bearing's
friction as viscous, time constant τ). A push is the hand's torque: a constant angular
acceleration for a short while, as strong as would bring a balanced wheel at rest to the push
speed. Pushed hard enough the wheel goes over the top and turns, faster at the bottom and slower
at the top; as friction takes its energy it fails to get over and rocks back and forth about
its heavy side, the swings dying away, until the next push. Rocking is what makes the
accelerometer angle "resemble a sine wave" (paper.md 5.5.2); turning is what wraps it at ±180°.

The ODE is integrated once, when the scenario is built, with classic RK4 on a fine grid (pushes
start and stop on grid points, so no step straddles one), and the motion is read off that grid
by linear interpolation: angle, rate and angular acceleration at any times, vectorised.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from tiltlog.sim.sampled import SampledMotion

#: Integration step: the chip's internal rate with the DLPF on (1 kHz); RK4 at 1 ms keeps its
#: error far below a microdegree for the swings and turns here (checked in the tests).
STEP_S = 0.001


@dataclass(frozen=True)
class UnbalancedWheel:
    """The wheel's physics and the hand's schedule (times in s, speeds in °/s)."""

    period_s: float  # small-swing period about the heavy side (the unbalance)
    decay_s: float  # friction: a free wheel's speed falls by e in this time
    push_dps: float  # the hand's speed: it pushes the wheel up to this and no faster
    push_s: float  # how long a push lasts at most (it would bring a free wheel to push_dps)
    push_due_s: Sequence[float]  # when the hand means to push again (see integrate)
    duration_s: float

    @property
    def omega0_rad_s(self) -> float:
        return 2.0 * math.pi / self.period_s

    @property
    def push_rad_s2(self) -> float:
        """The hand's angular acceleration while it pushes."""
        return self.push_rad_s / self.push_s if self.push_s > 0 else 0.0

    @property
    def push_rad_s(self) -> float:
        return math.radians(self.push_dps)


class Solution(NamedTuple):
    """The integrated wheel on its grid (radians, from rest at the heavy side) and when the
    hand actually pushed."""

    t_s: np.ndarray
    angle_rad: np.ndarray  # continuous
    rate_rad_s: np.ndarray
    accel_rad_s2: np.ndarray  # from the ODE at each grid point, the hand's push included
    push_starts_s: tuple[float, ...]


def _acceleration(theta: float, omega: float, w0sq: float, damping: float, push: float) -> float:
    return -w0sq * math.sin(theta) - damping * omega + push


def _wrapped(theta: float) -> float:
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


def integrate(wheel: UnbalancedWheel, step_s: float = STEP_S) -> Solution:
    """RK4 from rest at the heavy side on a grid of ``step_s``.

    The hand pushes as one pushes a swing: once a push is due it waits for the wheel to pass
    its heavy side going forwards (or finds it at rest there, as at the start), then pushes
    for ``push_s``, or until the wheel turns as fast as the hand moves (``push_dps``), when the
    hand loses contact. So every push adds energy, the wheel never turns faster than the hand
    (less friction on the way), and what follows a push (how many turns, how big the swings)
    does not depend on the phase the clock caught it in. The push is held constant over each
    step (it starts and stops on grid points).
    """
    n = int(math.ceil(wheel.duration_s / step_s)) + 1
    t = np.arange(n) * step_s
    w0sq = wheel.omega0_rad_s**2
    damping = 1.0 / wheel.decay_s
    strength = wheel.push_rad_s2
    hand_speed = wheel.push_rad_s
    push_steps = int(round(wheel.push_s / step_s))
    due = sorted(wheel.push_due_s)
    theta, omega, push = np.empty(n), np.empty(n), np.zeros(n)
    th, om, h = 0.0, 0.0, step_s
    previous = 0.0
    pushing_until, starts = -1, []
    for i in range(n):
        theta[i], omega[i] = th, om
        wrapped = _wrapped(th)
        if due and t[i] >= due[0] and i >= pushing_until:
            forwards_past_bottom = previous < 0.0 <= wrapped and om > 0.0
            if forwards_past_bottom or (om == 0.0 and wrapped == 0.0):
                due.pop(0)
                starts.append(float(t[i]))
                pushing_until = i + push_steps
        previous = wrapped
        u = strength if i < pushing_until and om < hand_speed else 0.0
        push[i] = u
        k1t, k1o = om, _acceleration(th, om, w0sq, damping, u)
        k2t = om + 0.5 * h * k1o
        k2o = _acceleration(th + 0.5 * h * k1t, k2t, w0sq, damping, u)
        k3t = om + 0.5 * h * k2o
        k3o = _acceleration(th + 0.5 * h * k2t, k3t, w0sq, damping, u)
        k4t = om + h * k3o
        k4o = _acceleration(th + h * k3t, k4t, w0sq, damping, u)
        th += h / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t)
        om += h / 6.0 * (k1o + 2 * k2o + 2 * k3o + k4o)
    alpha = -w0sq * np.sin(theta) - damping * omega + push
    return Solution(t, theta, omega, alpha, tuple(starts))


class UnbalancedWheelMotion(SampledMotion):
    """The integrated wheel as a scenario motion: at rest (angle 0) before ``rest_s`` and from
    there the ODE's solution; after the end it stays where it got to, at rest."""

    def __init__(self, wheel: UnbalancedWheel, rest_s: float, radius_m: float) -> None:
        solution = integrate(wheel)
        self.wheel = wheel
        #: When the hand pushed, in the scenario's seconds.
        self.push_starts_s = tuple(rest_s + start for start in solution.push_starts_s)
        super().__init__(
            solution.t_s + rest_s,
            np.degrees(solution.angle_rad),
            np.degrees(solution.rate_rad_s),
            np.degrees(solution.accel_rad_s2),
            radius_m,
        )


def push_schedule(first_s: float, every_s: float, until_s: float) -> tuple[float, ...]:
    """When pushes fall due: from ``first_s`` every ``every_s`` while before ``until_s``."""
    count = max(0, math.ceil((until_s - first_s) / every_s))
    return tuple(first_s + k * every_s for k in range(count))


def turns_and_swings(angle_deg: np.ndarray) -> tuple[float, int]:
    """How many full turns a wheel's continuous angle made (net), and how often it reversed
    (rate sign changes): a rough picture of 'turning' against 'rocking', for tests and docs."""
    a = np.asarray(angle_deg, dtype=float)
    d = np.diff(a)
    moving = d[np.abs(d) > 1e-9]
    reversals = int(np.count_nonzero(np.diff(np.sign(moving)) != 0))
    return float((a[-1] - a[0]) / 360.0), reversals
