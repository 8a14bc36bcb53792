"""The hand of the study's Exp 4: it carries the board from one 3D-printed support to the next.

A hand does not only turn the board. While it rotates it between supports it also carries it
(a linear acceleration of the board as a whole, which the accelerometer adds to gravity), and
the board lands on the next support with a jolt: the contact stops what speed it still has in
a few tens of milliseconds, at a few g. Neither moves the true angle, so the gyro does not see
them; the accelerometer angle does, and the Kalman filter, which takes every innovation partly
as gyro bias, then needs time to recover (paper.md 6.4.2: "at every sudden jolt the Kalman's
line needs time to recover").

Everything here is pure: functions of time arrays, and :class:`HandMotion`, which adds the
hand's linear acceleration (``MotionTruth.linear_h_g``/``linear_v_g``, in g in the world frame)
to a rotation's truth. With no carry and no jolt it returns the rotation's truth untouched.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from tiltlog.sim.sensor_model import STANDARD_GRAVITY, MotionTruth

#: How many first-lobe lengths a jolt rings before it is cut off: e^-6, 0.25 % of its peak.
JOLT_SPAN_LOBES = 6.0
# The jolt's ring, e^(-u/w)·sin(πu/w), peaks where tan(πu/w) = π: at this fraction of a lobe,
# with this height; dividing by the height makes ``peak_g`` the transient's true peak.
_JOLT_PEAK_AT = math.atan(math.pi) / math.pi
_JOLT_PEAK = math.exp(-_JOLT_PEAK_AT) * math.sin(math.atan(math.pi))


@dataclass(frozen=True)
class Move:
    """One move from a support to the next: when it starts, how long it takes."""

    start_s: float
    length_s: float


def _progress(t: np.ndarray, move: Move) -> tuple[np.ndarray, np.ndarray]:
    """The move's progress s in [0, 1] at each time, and where the move is under way."""
    s = (t - move.start_s) / move.length_s
    return np.clip(s, 0.0, 1.0), (s > 0.0) & (s < 1.0)


def carry_acceleration(t_s: np.ndarray, move: Move, distance_m: float) -> np.ndarray:
    """Horizontal acceleration (m/s²) of a minimum-jerk carry over ``distance_m`` during the
    move: at rest at both ends, peak 5.77·d/T² (10/√3) a fifth of the way in and out."""
    s, during = _progress(np.asarray(t_s, dtype=float), move)
    accel = distance_m / move.length_s**2 * 60.0 * s * (1 - s) * (1 - 2 * s)
    return np.where(during, accel, 0.0)


def landing_jolt(t_s: np.ndarray, at_s: float, peak_g: float, lobe_s: float) -> np.ndarray:
    """The support's push on the board as it lands at ``at_s`` (g, along the board's normal): a
    ring ``e^(-u/w)·sin(πu/w)``, w = ``lobe_s``, scaled so its peak is ``peak_g``.

    The first lobe (the impact) pushes the board away from the support, the next pulls it back
    as the contact rebounds; each lobe is e times smaller. Its net impulse, peak·g·w·π/(π²+1)
    (0.18 m/s for 2 g over 20 ms), is the speed the board still had when it met the support.
    """
    u = np.asarray(t_s, dtype=float) - at_s
    ringing = (u > 0.0) & (u < JOLT_SPAN_LOBES * lobe_s)
    x = np.where(ringing, u / lobe_s, 0.0)
    ring = np.exp(-x) * np.sin(math.pi * x) / _JOLT_PEAK
    return np.where(ringing, peak_g * ring, 0.0)


def jolt_impulse_mps(peak_g: float, lobe_s: float) -> float:
    """The net change of speed (m/s) a jolt brings, the integral of :func:`landing_jolt`
    (to its cut-off, which leaves out 0.25 %)."""
    return peak_g / _JOLT_PEAK * STANDARD_GRAVITY * lobe_s * math.pi / (math.pi**2 + 1.0)


@dataclass(frozen=True)
class HandMotion:
    """A rotation (holds joined by moves) as a hand makes it: during each move the board is
    carried ``carry_m`` sideways (in the tilt plane, towards +h, the edge a positive tilt
    raises; negative: the other way); at each move's end it lands with a jolt of ``jolt_g``
    whose first lobe lasts ``jolt_s``.

    No lift: a vertical acceleration only scales gravity's reading, (1 + a_v)·(sin θ, cos θ),
    and leaves the accelerometer angle as it is until it reaches -1 g (the board in free fall).

    The jolt acts along the board's normal (the support pushes it off its face), so in the
    world frame it is ``(-sin θ, cos θ)`` times its size at the board's angle θ. Lengths in
    metres, times in seconds; the linear acceleration is added to the rotation's truth in g.
    """

    rotation: Callable[[np.ndarray], MotionTruth]
    moves: Sequence[Move]
    carry_m: float = 0.0
    jolt_g: float = 0.0
    jolt_s: float = 0.02

    @property
    def moves_the_board(self) -> bool:
        return bool(self.moves) and (self.carry_m != 0 or self.jolt_g > 0)

    def linear_g(self, t_s: np.ndarray, angle_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The hand's linear acceleration (horizontal, up) in g at times ``t_s``, the board at
        ``angle_deg``."""
        t = np.asarray(t_s, dtype=float)
        horizontal = np.zeros_like(t)
        normal = np.zeros_like(t)
        for move in self.moves:
            if self.carry_m != 0:
                horizontal += carry_acceleration(t, move, self.carry_m) / STANDARD_GRAVITY
            if self.jolt_g > 0:
                normal += landing_jolt(t, move.start_s + move.length_s, self.jolt_g, self.jolt_s)
        theta = np.radians(angle_deg)
        return horizontal - normal * np.sin(theta), normal * np.cos(theta)

    def __call__(self, t_s: np.ndarray) -> MotionTruth:
        truth = self.rotation(t_s)
        if not self.moves_the_board:
            return truth
        horizontal, up = self.linear_g(t_s, truth.angle_deg)
        return truth._replace(
            linear_h_g=np.asarray(truth.linear_h_g) + horizontal,
            linear_v_g=np.asarray(truth.linear_v_g) + up,
        )
