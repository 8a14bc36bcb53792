"""How much a signal looks like a sine wave (the study's Exp 5 finding, paper.md 5.5.2).

The study says the wheel's accelerometer angle "resembles a sine wave" with spikes, and that the
Kalman filter smooths it into "almost a perfect sinusoidal curve". :func:`sinusoid_fit` puts a
number on both: the least-squares sinusoid ``offset + A·sin(2πf·t + φ)`` at the signal's
dominant frequency (the zero-padded spectrum's peak, refined by a golden-section search on the
residual: for a fixed f the fit is linear), the fraction of the signal's variance it explains
(1: a perfect sinusoid, 0: none at all) and the std of what it leaves over (the spikes, noise).
Give ``frequency_hz`` to fit two signals of the same motion at the same frequency.

:func:`swinging_stretch` finds where a wheel rocks rather than turns: the longest stretch in
which its true angle never passes over the top (180° from the heavy side, modulo a turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg

MIN_SAMPLES = 16
#: Zero padding of the spectrum that finds the dominant frequency (bins 8× finer).
PADDING = 8
GOLDEN_STEPS = 60


@dataclass(frozen=True)
class SinusoidFit:
    frequency_hz: float
    amplitude_deg: float
    offset_deg: float
    phase_rad: float  # at the first sample: angle(t) = offset + A·sin(2πf(t - t0) + φ)
    explained: float  # fraction of the variance the sinusoid explains, 1 - var(resid)/var
    residual_std_deg: float
    t0_s: float

    def angle_at(self, t: np.ndarray) -> np.ndarray:
        """The fitted sinusoid (degrees) at times ``t``."""
        rel = np.asarray(t, dtype=float) - self.t0_s
        w = 2 * math.pi * self.frequency_hz
        return self.offset_deg + self.amplitude_deg * np.sin(w * rel + self.phase_rad)


def sinusoid_fit(
    t: np.ndarray, angle: np.ndarray, *, frequency_hz: float | None = None
) -> SinusoidFit:
    """The least-squares sinusoid of ``angle`` (degrees, unwrapped first) over times ``t``."""
    times = np.asarray(t, dtype=float)
    values = np.asarray(angle, dtype=float)
    if times.shape != values.shape or times.ndim != 1 or times.size < MIN_SAMPLES:
        raise DataError(f"A sinusoid fit needs at least {MIN_SAMPLES} samples, each with one time.")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
        raise DataError("A sinusoid fit needs finite times and angles.")
    if np.any(np.diff(times) <= 0):
        raise DataError("A sinusoid fit needs times that increase from sample to sample.")
    values = unwrap_deg(values)
    variance = float(np.var(values))
    if variance == 0.0:
        raise DataError("A sinusoid fit needs a signal that moves; this one is constant.")
    rel = times - times[0]
    if frequency_hz is None:
        frequency = _refine(rel, values, _spectral_peak(rel, values))
    elif math.isfinite(frequency_hz) and frequency_hz > 0:
        frequency = float(frequency_hz)
    else:
        raise DataError(f"A sinusoid's frequency must be positive, not {frequency_hz}.")
    (c, s, offset), residual = _fit_at(rel, values, frequency)
    return SinusoidFit(
        frequency_hz=frequency,
        amplitude_deg=float(math.hypot(c, s)),
        offset_deg=float(offset),
        phase_rad=float(math.atan2(c, s)),  # A·sin(ωt + φ) = A·cos φ·sin ωt + A·sin φ·cos ωt
        explained=float(1.0 - np.var(residual) / variance),
        residual_std_deg=float(np.std(residual)),
        t0_s=float(times[0]),
    )


def roughness_deg(angle: np.ndarray) -> float:
    """RMS of the second difference of ``angle`` (degrees, unwrapped): how spiky a series is
    from sample to sample, whatever its slow motion (a sinusoid sampled at 100 Hz has almost
    none)."""
    values = unwrap_deg(np.asarray(angle, dtype=float))
    if values.size < 3:
        raise DataError("Roughness needs at least three samples.")
    return float(np.sqrt(np.mean(np.diff(values, 2) ** 2)))


def swinging_stretch(
    t: np.ndarray, angle: np.ndarray, *, heavy_deg: float = 0.0
) -> tuple[float, float]:
    """(start, end) times of the longest stretch in which a wheel's continuous ``angle`` never
    passes over its top, ``heavy_deg`` + 180° modulo a turn: where it rocks about its heavy
    side (or rests), not turns."""
    times = np.asarray(t, dtype=float)
    turns = np.floor((np.asarray(angle, dtype=float) - heavy_deg - 180.0) / 360.0)
    if times.size < 2:
        raise DataError("Finding a wheel's swings needs at least two samples.")
    breaks = np.flatnonzero(np.diff(turns) != 0) + 1  # first sample past each top crossing
    edges = np.concatenate(([0], breaks, [times.size]))
    lengths = times[edges[1:] - 1] - times[edges[:-1]]
    k = int(np.argmax(lengths))
    return float(times[edges[k]]), float(times[edges[k + 1] - 1])


def _fit_at(rel: np.ndarray, values: np.ndarray, frequency: float) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * math.pi * frequency
    design = np.column_stack([np.cos(w * rel), np.sin(w * rel), np.ones_like(rel)])
    coefficients, *_ = np.linalg.lstsq(design, values, rcond=None)
    return coefficients, values - design @ coefficients


def _spectral_peak(rel: np.ndarray, values: np.ndarray) -> float:
    step = float(np.median(np.diff(rel)))
    uniform = np.interp(np.arange(0.0, rel[-1], step), rel, values)
    n = PADDING * uniform.size
    spectrum = np.abs(np.fft.rfft(uniform - uniform.mean(), n=n))
    spectrum[0] = 0.0  # the mean is no oscillation
    return float(np.fft.rfftfreq(n, step)[int(np.argmax(spectrum))])


def _refine(rel: np.ndarray, values: np.ndarray, coarse: float) -> float:
    """The frequency with the least residual within one unpadded bin of the spectral peak."""
    half_width = 1.0 / rel[-1]
    low, high = max(coarse - half_width, 1e-9), coarse + half_width
    ratio = (math.sqrt(5.0) - 1.0) / 2.0

    def cost(f: float) -> float:
        return float(np.sum(_fit_at(rel, values, f)[1] ** 2))

    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = cost(a), cost(b)
    for _ in range(GOLDEN_STEPS):
        if fa < fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = cost(a)
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = cost(b)
    return float((low + high) / 2.0)
