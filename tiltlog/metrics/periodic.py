"""Periodic motion (study Exp 5): frequency, amplitude, fit quality and smoothness.

An oscillating angle (a wheel rocked back and forth) is fitted with offset + A·sin(2πft + φ):
the frequency starts at the zero-padded spectrum's peak and is refined by a golden-section search
on the least-squares residual (for a fixed f the fit is linear). A wheel that keeps turning
(the unwrapped angle advances by more than a turn) is a rotation instead: its frequency is the
turn rate from a straight-line fit over the samples turning at the median rate (not a rest or a
spin-up before it), and the residual is the scatter about that line.

Smoothness is the RMS of the second difference of the angle, in degrees at the recording's own
sample rate: a smooth track has almost none, sample-to-sample noise shows up in full.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg


@dataclass(frozen=True)
class PeriodicFit:
    kind: Literal["oscillation", "rotation"]
    frequency_hz: float
    amplitude_deg: float | None  # sinusoid amplitude; None for a rotation
    offset_deg: float  # mean level (oscillation) or angle at the first sample (rotation)
    phase_rad: float | None
    rms_residual_deg: float  # to the fitted sinusoid (or line)
    smoothness_deg: float  # RMS of the second difference
    # What the fit was made of, for drawing it (tiltlog plot): not results, so not in the JSON
    # (repr=False). The first sample's time (the fit's t = 0), the signed turn rate of a
    # rotation, and the samples the fit and its residual cover (a rotation's steady part).
    t0_s: float = field(default=0.0, repr=False)
    rate_dps: float | None = field(default=None, repr=False)
    fitted: np.ndarray | None = field(default=None, repr=False, compare=False)

    def angle_at(self, t: np.ndarray) -> np.ndarray:
        """The fitted angle (unwrapped, degrees) at device times ``t``."""
        rel = np.asarray(t, dtype=float) - self.t0_s
        if self.kind == "rotation":
            return self.offset_deg + (self.rate_dps or 0.0) * rel
        w = 2 * math.pi * self.frequency_hz
        return self.offset_deg + (self.amplitude_deg or 0.0) * np.sin(
            w * rel + (self.phase_rad or 0.0)
        )


def periodic_fit(t: np.ndarray, angle: np.ndarray) -> PeriodicFit:
    times = np.asarray(t, dtype=float)
    values = unwrap_deg(np.asarray(angle, dtype=float))
    if times.shape != values.shape or times.size < 16:
        raise DataError("A periodic fit needs at least 16 samples with one time each.")
    smoothness = float(np.sqrt(np.mean(np.diff(values, 2) ** 2)))
    rel = times - times[0]
    if abs(values[-1] - values[0]) > 360.0:
        # The turn rate is the wheel's typical (median) rate, and the line is fitted where it
        # turns at that rate: a rest and a spin-up before the rotation would bias a line
        # through everything low (2 s rest + 1 s spin-up of a 20 s recording: 3 % low).
        rate = _local_rate(rel, values)
        typical = float(np.median(rate))
        steady = np.abs(rate - typical) <= 0.1 * abs(typical)
        if np.count_nonzero(steady) < 16:
            steady = np.ones_like(rel, dtype=bool)
        slope, intercept = np.polyfit(rel[steady], values[steady], 1)
        residual = values[steady] - (slope * rel[steady] + intercept)
        return PeriodicFit(kind="rotation", frequency_hz=abs(float(slope)) / 360.0,
                           amplitude_deg=None, offset_deg=float(intercept), phase_rad=None,
                           rms_residual_deg=float(np.sqrt(np.mean(residual**2))),
                           smoothness_deg=smoothness, t0_s=float(times[0]),
                           rate_dps=float(slope), fitted=steady)  # fmt: skip
    frequency = _refine(rel, values, _spectral_peak(rel, values))
    coefficients, residual = _sinusoid_fit(rel, values, frequency)
    c, s, offset = coefficients
    return PeriodicFit(
        kind="oscillation",
        frequency_hz=frequency,
        amplitude_deg=float(math.hypot(c, s)),
        offset_deg=float(offset),
        phase_rad=float(math.atan2(c, s)),  # A·sin(ωt + φ) = A·cos φ·sin ωt + A·sin φ·cos ωt
        rms_residual_deg=residual,
        smoothness_deg=smoothness,
        t0_s=float(times[0]),
        fitted=np.ones(times.size, dtype=bool),
    )


# An oscillation is one when it completes a cycle within the recording, moves by more than the
# accelerometer angle's own noise (about ±0.6° peak at the MPU6050's 0.2° std), and the sinusoid
# explains more of the angle than it leaves over.
MIN_CYCLES = 1.0
MIN_AMPLITUDE_DEG = 1.0
MIN_AMPLITUDE_TO_RESIDUAL = 2.0


def check_periodic_motion(fit: PeriodicFit, t: np.ndarray) -> None:
    """Raises DataError unless ``fit`` (of the accelerometer angle) shows a periodic motion: a
    rotation, or an oscillation with a full cycle whose amplitude stands out of the sensor's
    noise and of the fit's residual."""
    if fit.kind == "rotation":
        return
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    cycles = fit.frequency_hz * duration
    amplitude = fit.amplitude_deg or 0.0
    if (
        cycles < MIN_CYCLES
        or amplitude < MIN_AMPLITUDE_DEG
        or amplitude < MIN_AMPLITUDE_TO_RESIDUAL * fit.rms_residual_deg
    ):
        raise DataError(
            "The periodic metric needs a periodic motion (a wheel turning or rocking), but the "
            f"accelerometer angle shows none (the best sinusoid: {cycles:.2g} cycles of "
            f"{amplitude:.3g}° against a residual of {fit.rms_residual_deg:.3g}°); leave "
            "periodic out with --metrics on this recording."
        )


def _spectral_peak(rel: np.ndarray, values: np.ndarray) -> float:
    step = float(np.median(np.diff(rel)))
    uniform = np.interp(np.arange(rel[0], rel[-1], step), rel, values)
    padded = 8 * uniform.size
    spectrum = np.abs(np.fft.rfft(uniform - uniform.mean(), n=padded))
    frequencies = np.fft.rfftfreq(padded, step)
    spectrum[0] = 0.0
    return float(frequencies[int(np.argmax(spectrum))])


def _local_rate(rel: np.ndarray, values: np.ndarray, window_s: float = 0.5) -> np.ndarray:
    """°/s at each sample: the angle's change across a centred window (noise averages out)."""
    step = float(np.median(np.diff(rel)))
    half = max(1, int(round(window_s / step / 2)))
    idx = np.arange(rel.size)
    lo, hi = np.clip(idx - half, 0, rel.size - 1), np.clip(idx + half, 0, rel.size - 1)
    return (values[hi] - values[lo]) / np.maximum(rel[hi] - rel[lo], step)


def _sinusoid_fit(rel, values, frequency) -> tuple[np.ndarray, float]:
    w = 2 * math.pi * frequency
    design = np.column_stack([np.cos(w * rel), np.sin(w * rel), np.ones_like(rel)])
    coefficients, *_ = np.linalg.lstsq(design, values, rcond=None)
    residual = values - design @ coefficients
    return coefficients, float(np.sqrt(np.mean(residual**2)))


def _refine(rel: np.ndarray, values: np.ndarray, coarse: float) -> float:
    """Golden-section search for the frequency with the least residual near the spectral peak."""
    half_width = 1.0 / (rel[-1] - rel[0])  # one spectral bin of the unpadded record
    low, high = max(coarse - half_width, 1e-9), coarse + half_width
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = _sinusoid_fit(rel, values, a)[1], _sinusoid_fit(rel, values, b)[1]
    for _ in range(60):
        if fa < fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = _sinusoid_fit(rel, values, a)[1]
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = _sinusoid_fit(rel, values, b)[1]
    return float((low + high) / 2.0)
