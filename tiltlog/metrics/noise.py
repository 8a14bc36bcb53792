"""Noise of an angle series once the filter has settled (study Exp 1 and 2).

The study takes the standard deviation after "the Kalman filter adjusted to the true value",
excluding Tukey outliers (outside Q1 − 1.5·IQR, Q3 + 1.5·IQR). Here the start of the settled part
is not eyeballed but derived from the filter itself (:func:`kalman_convergence`):

1. the gain K0 depends only on dt and the noise parameters, not on the data, so it is computed
   exactly; it has settled once it stays within 1 % of the steady filter's gain;
2. from then on an initial error decays like the slowest closed-loop mode of the steady filter,
   ``A = (I − K H) F``; the transient is gone once that mode has shrunk to 1 %.

The converged index is the sum of the two. For the defaults at 100 Hz that is about 2 s + 3 s.

With a constant dt (settled_mask's median step) the gain needs no filter run over the whole
recording: the covariance recursion reaches a fixed point, bit for bit, after a few thousand
steps, and from there on every gain is the same. A sweep asks this of hundreds of
configurations over millions of samples: settled_windows() computes all their start-ups in one
compiled loop (the same steps, bit for bit, as the plain-Python ones).

The figures themselves come from :mod:`tiltlog.metrics.kernels`, for one series or for the
rows of a block at once (:func:`noise_stats_rows`), with the same numbers either way.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tiltlog.errors import DataError
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics import kernels


@dataclass(frozen=True)
class NoiseStats:
    std_iqr: float  # sample std (n − 1, as R's sd) of the settled part without Tukey outliers
    std: float  # sample std of the settled part, outliers included
    peak_to_peak: float  # of the settled part, outliers included
    mean: float
    n_used: int  # samples inside the Tukey fences
    n_outliers: int
    start_index: int  # first sample counted


@dataclass(frozen=True)
class Convergence:
    index: int  # first sample after the filter's start-up transient (gain + error decay)
    gain_settled_index: int
    decay_samples: int  # samples for the slowest closed-loop mode to fall to 1 %
    steady_gain: float  # K0 of the steady filter (Riccati recursion at the median dt)


@dataclass(frozen=True)
class Window:
    """Which samples a noise figure counts: all n except the half-open ranges in `skipped`."""

    n: int
    skipped: tuple[tuple[int, int], ...] = ()

    def mask(self) -> np.ndarray:
        mask = np.ones(self.n, dtype=bool)
        for lo, hi in self.skipped:
            mask[lo:hi] = False
        return mask

    def kept(self) -> np.ndarray:
        """The counted samples as sorted, disjoint half-open (lo, hi) ranges, (m, 2) int64."""
        edges, at = [], 0
        for lo, hi in sorted((max(0, lo), min(self.n, hi)) for lo, hi in self.skipped):
            if hi <= lo:
                continue
            if lo > at:
                edges.append((at, lo))
            at = max(at, hi)
        if at < self.n:
            edges.append((at, self.n))
        return np.array(edges, dtype=np.int64).reshape(-1, 2)

    @property
    def first(self) -> int:
        """The first counted index (n if none)."""
        kept = self.kept()
        return int(kept[0, 0]) if len(kept) else self.n

    @property
    def count(self) -> int:
        return kernels.ranges_count(self.kept())

    @classmethod
    def everything(cls, n: int) -> Window:
        return cls(n)

    @classmethod
    def from_mask(cls, mask: np.ndarray) -> Window:
        """The window a boolean mask marks (its False runs are the skipped ranges)."""
        flags = np.asarray(mask, dtype=bool)
        skipped = kernels.ranges_of_mask(~flags)
        return cls(flags.size, tuple((int(lo), int(hi)) for lo, hi in skipped))


def tukey_inliers(values: np.ndarray, *, k: float = kernels.TUKEY_K) -> np.ndarray:
    """Mask of values inside [Q1 − k·IQR, Q3 + k·IQR] (quartiles as R's default, type 7)."""
    q1, q3 = np.percentile(values, [25.0, 75.0])
    low, high = kernels.tukey_fences(q1, q3, k)
    return (values >= low) & (values <= high)


def noise_stats(
    angle: np.ndarray,
    *,
    start_index: int = 0,
    scored: np.ndarray | Window | None = None,
) -> NoiseStats:
    """Noise of ``angle[start_index:]``, or of the samples ``scored`` marks (a boolean mask, see
    settled_mask, or a Window), in degrees (unwrapped, so a hold at ±180° is one level)."""
    values = np.asarray(angle, dtype=float)
    if scored is None:
        scored = Window(values.size, ((0, int(start_index)),) if start_index else ())
    return noise_stats_rows(values.reshape(1, -1), [scored])[0]


def noise_stats_rows(
    values: np.ndarray, windows: Sequence[Window | np.ndarray | None]
) -> list[NoiseStats]:
    """noise_stats of each row of ``values`` (k, n) over its own window (None: every sample),
    all rows at once; rows that share a window object share its preparation."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or len(windows) != values.shape[0]:
        raise DataError("Noise of rows needs a 2-D array and one window per row.")
    n = values.shape[1]
    sets: list[np.ndarray] = []
    firsts: list[int] = []
    known: dict[int, int] = {}
    row_sets = np.empty((values.shape[0], 1), dtype=np.int64)
    for i, window in enumerate(windows):
        key = id(window)
        if key not in known:
            if window is None:
                window = Window.everything(n)
            elif not isinstance(window, Window):
                window = Window.from_mask(window)
            if window.n != n:
                raise DataError(
                    f"The noise window covers {window.n} samples but the series has {n}."
                )
            kept = window.kept()
            count = kernels.ranges_count(kept)
            if count < 4:
                raise DataError(
                    f"Noise needs at least 4 samples after the start index, but only {count} "
                    "remain."
                )
            known[key] = len(sets)
            sets.append(kept)
            firsts.append(int(kept[0, 0]))
        row_sets[i, 0] = known[key]
    table = kernels.summaries(values, sets, row_sets)[:, 0]
    results = []
    for i, row in enumerate(table):
        count, used = int(row[kernels.COUNT]), int(row[kernels.N_INLIERS])
        results.append(
            NoiseStats(
                std_iqr=float(row[kernels.INLIER_STD]),
                std=float(row[kernels.STD]),
                peak_to_peak=float(row[kernels.PTP]),
                mean=float(row[kernels.MEAN]),
                n_used=used,
                n_outliers=count - used,
                start_index=firsts[row_sets[i, 0]],
            )
        )
    return results


def kalman_convergence(
    dt: np.ndarray | float,
    config: KalmanConfig | None = None,
    *,
    n_samples: int | None = None,
    tolerance: float = 0.01,
) -> Convergence:
    """Where the Kalman filter's start-up transient ends (see the module docstring)."""
    config = KalmanConfig() if config is None else config
    steps = np.asarray(dt, dtype=float)
    if steps.ndim == 0:
        if n_samples is None:
            raise DataError("A scalar dt needs n_samples to say how long the recording is.")
        n, step = int(n_samples), float(steps)
        constant = True
    else:
        n = steps.size
        step = float(np.median(steps[1:])) if steps.size > 1 else 0.01
        constant = bool(n > 1 and np.all(steps[1:] == steps[1]))
    # against the steady filter's gain (not the last sample's): the same start-up however long
    # the recording is
    steady = _steady_gain_fn()(
        step, config.q_angle * step, config.q_bias * step, float(config.r_measure)
    )[0]
    if constant and n > 1:
        gain_settled = _constant_step_settled(float(steps.flat[-1]), config, n, tolerance, steady)
    else:
        zeros = np.zeros(n)
        gain = kalman_filter(zeros, zeros, steps, config, keep_history=True).gain[0]
        unsettled = np.nonzero(np.abs(gain[1:] - steady) > tolerance * steady)[0]
        gain_settled = int(unsettled[-1] + 2) if unsettled.size else 1
    decay = _decay_samples(step, config, tolerance)
    return Convergence(
        index=min(gain_settled + decay, n),
        gain_settled_index=gain_settled,
        decay_samples=decay,
        steady_gain=steady,
    )


def _constant_step_settled(
    step: float, config: KalmanConfig, n: int, tolerance: float, steady: float
) -> int:
    """gain_settled_index for n samples of one dt, as the filter's own gain history gives it:
    the covariance recursion (tiltlog.kalman's arithmetic, zero data) runs only until its state
    repeats exactly, since every later gain is then the last one."""
    last_unsettled, fixed_gain = _gain_walk()(
        step, float(config.q_angle), float(config.q_bias), float(config.r_measure), n,
        tolerance * steady, steady,
    )  # fmt: skip
    if fixed_gain == fixed_gain and abs(fixed_gain - steady) > tolerance * steady:
        last_unsettled = n - 1  # the gain never comes within the tolerance
    return last_unsettled + 1 if last_unsettled > 0 else 1


def _gain_walk_py(step, qa, qb, r, n, limit, steady):
    """(last sample i ≥ 1 whose gain K0 differs from steady by more than limit, 0 if none;
    the gain from the fixed point on, NaN if the state never repeated within n samples).
    The same operations, in the same order, as tiltlog.kalman's loop on zero data."""
    p00 = p01 = p10 = p11 = 0.0
    last = 0
    for i in range(1, n):
        q00 = p00 + step * (step * p11 - p01 - p10 + qa)
        q01 = p01 - step * p11
        q10 = p10 - step * p11
        q11 = p11 + qb * step
        s = q00 + r
        k0 = q00 / s
        k1 = q10 / s
        if abs(k0 - steady) > limit:
            last = i
        n00 = q00 - k0 * q00
        n01 = q01 - k0 * q01
        n10 = q10 - k1 * q00
        n11 = q11 - k1 * q01
        if n00 == p00 and n01 == p01 and n10 == p10 and n11 == p11:
            return last, k0
        p00, p01, p10, p11 = n00, n01, n10, n11
    return last, math.nan


_compiled_gain_walk = None


def _gain_walk():
    """numba-compiled once numba is loaded anyway (a sweep asks for hundreds of
    configurations), plain Python otherwise (a few thousand steps)."""
    global _compiled_gain_walk
    if "numba" not in sys.modules:
        return _gain_walk_py
    if _compiled_gain_walk is None:
        try:
            from tiltlog.numba_start import import_numba

            numba = import_numba()
        except ImportError:
            return _gain_walk_py
        _compiled_gain_walk = numba.njit(cache=True, error_model="numpy")(_gain_walk_py)
    return _compiled_gain_walk


def settled_window(
    dt: np.ndarray, starts: Sequence[int], configs: Sequence[KalmanConfig | None]
) -> Window:
    """Samples past the Kalman filter's start-up, for a filter that starts over at each of
    ``starts`` (the first sample of each board boot) with ``configs[k]`` from ``starts[k]``.

    The start-up is kalman_convergence() at the stretch's typical (median) dt: it depends on
    the filter and the recording only, and a lost frame later on (a longer dt that nudges the
    gain) is not mistaken for a start-up. ``None`` is a filter without one (every sample).
    """
    n = len(dt)
    bounds = [*starts, n]
    steps = _boot_steps(dt, tuple(int(s) for s in starts))
    skipped = []
    for k, config in enumerate(configs):
        lo, hi = bounds[k], bounds[k + 1]
        if config is None or hi <= lo:
            continue
        end = min(lo + _convergence_indices(steps[k], (config,), hi - lo)[0], n)
        if end > lo:
            skipped.append((int(lo), int(end)))
    return Window(n, tuple(skipped))


def settled_windows(
    dt: np.ndarray, starts: Sequence[int], configs: Sequence[KalmanConfig]
) -> list[Window]:
    """settled_window(dt, starts, [config] * len(starts)) of each configuration, the same
    windows, with the start-ups of all the configurations computed together (a sweep's)."""
    n = len(dt)
    starts = tuple(int(s) for s in starts)
    bounds = [*starts, n]
    steps = _boot_steps(dt, starts)
    per_boot = []
    for k in range(len(starts)):
        lo, hi = bounds[k], bounds[k + 1]
        per_boot.append(_convergence_indices(steps[k], configs, hi - lo) if hi > lo else None)
    windows = []
    for c in range(len(configs)):
        skipped = []
        for k, indices in enumerate(per_boot):
            if indices is None:
                continue
            lo = bounds[k]
            end = min(lo + indices[c], n)
            if end > lo:
                skipped.append((lo, end))
        windows.append(Window(n, tuple(skipped)))
    return windows


def settled_mask(
    dt: np.ndarray, starts: Sequence[int], configs: Sequence[KalmanConfig | None]
) -> np.ndarray:
    """settled_window() as a boolean mask."""
    return settled_window(dt, starts, configs).mask()


_last_steps: tuple[object, tuple[int, ...], list[float]] | None = None


def _boot_steps(dt: np.ndarray, starts: tuple[int, ...]) -> list[float]:
    """The median dt of each boot's stretch (0.01 for a stretch of one sample). Kept for the
    last dt array asked about: a sweep asks for every configuration's window of the same
    recording, and a median of millions of samples costs tens of milliseconds."""
    global _last_steps
    if _last_steps is not None and _last_steps[0] is dt and _last_steps[1] == starts:
        return _last_steps[2]
    steps = np.asarray(dt, dtype=float)
    bounds = [*starts, len(steps)]
    medians = []
    for k in range(len(starts)):
        lo, hi = bounds[k], bounds[k + 1]
        medians.append(float(np.median(steps[lo + 1 : hi])) if hi - lo > 1 else 0.01)
    _last_steps = (dt, starts, medians)
    return medians


# (step, config, n) -> convergence index: a sweep asks again for the configurations it has
# already scored (tune's refinement, several files of one experiment)
_INDICES: dict[tuple[float, KalmanConfig, int], int] = {}
_MAX_INDICES = 100_000
# From this many configurations at once the start-ups are computed by one compiled loop: each
# costs tens of milliseconds in Python (thousands of Riccati steps), loading numba ~1 s.
COMPILE_FROM = 16


def _convergence_indices(step: float, configs: Sequence[KalmanConfig], n: int) -> list[int]:
    """kalman_convergence(step, c, n_samples=n).index of each configuration ``c``."""
    missing = list(dict.fromkeys(c for c in configs if (step, c, n) not in _INDICES))
    if missing:
        if len(_INDICES) + len(missing) > _MAX_INDICES:
            _INDICES.clear()
        batch = None
        if n > 1 and (len(missing) >= COMPILE_FROM or "numba" in sys.modules):
            batch = _compiled_batch()
        if batch is None:
            found = [kalman_convergence(step, c, n_samples=n).index for c in missing]
        else:
            found = _batch_indices(batch, step, missing, n)
        _INDICES.update(((step, c, n), index) for c, index in zip(missing, found))
    return [_INDICES[(step, c, n)] for c in configs]


def _convergence_index(step: float, config: KalmanConfig, n: int) -> int:
    return _convergence_indices(step, (config,), n)[0]


_convergence_index.cache_clear = _INDICES.clear  # type: ignore[attr-defined]


def _batch_indices(batch, step: float, configs: list[KalmanConfig], n: int,
                   tolerance: float = 0.01) -> list[int]:  # fmt: skip
    """kalman_convergence's index for a constant step and n > 1 samples, of every
    configuration in one compiled call (the steady gains and the gain walks), then the decay
    of each steady closed loop as _decay_samples computes it."""
    params = np.array([(c.q_angle, c.q_bias, c.r_measure) for c in configs], dtype=np.float64)
    gains = np.empty((len(configs), 2))
    settled = np.empty(len(configs), dtype=np.int64)
    batch(float(step), params, int(n), float(tolerance), gains, settled)
    out = []
    for config, (k0, k1), gain_settled in zip(configs, gains.tolist(), settled.tolist()):
        decay = _decay_samples(step, config, tolerance, gains=(k0, k1))
        out.append(min(gain_settled + decay, n))
    return out


def _convergence_batch_py(step, params, n, tolerance, gains, settled):
    """For each configuration (q_angle, q_bias, r_measure) a row of params: its steady gains
    (K0, K1) into gains and kalman_convergence's gain_settled_index into settled — the same
    calls, in the same order, as kalman_convergence makes for a constant step."""
    for c in range(params.shape[0]):
        qa, qb, r = params[c, 0], params[c, 1], params[c, 2]
        k0, k1 = _steady_kernel(step, qa * step, qb * step, r)
        gains[c, 0] = k0
        gains[c, 1] = k1
        limit = tolerance * k0
        last, fixed_gain = _walk_kernel(step, qa, qb, r, n, limit, k0)
        if fixed_gain == fixed_gain and abs(fixed_gain - k0) > limit:
            last = n - 1  # the gain never comes within the tolerance
        settled[c] = last + 1 if last > 0 else 1


# the compiled functions _convergence_batch_py calls: globals (not closure variables), which
# numba's cache resolves; set to numba's versions before it is first compiled
_steady_kernel = None
_walk_kernel = None
_compiled_convergence_batch = None


def _compiled_batch():
    """_convergence_batch_py compiled (None without numba)."""
    global _compiled_convergence_batch, _steady_kernel, _walk_kernel
    if _compiled_convergence_batch is None:
        try:
            from tiltlog.numba_start import import_numba

            numba = import_numba()
        except ImportError:
            return None
        _steady_kernel = _steady_gain_fn()
        _walk_kernel = _gain_walk()
        _compiled_convergence_batch = numba.njit(cache=True, error_model="numpy")(
            _convergence_batch_py
        )
    return _compiled_convergence_batch


def _steady_gain(step, qa, qb, r):
    """(K0, K1) of the steady filter: iterate its own covariance update (Riccati recursion)."""
    p00 = p01 = p10 = p11 = 0.0
    k0 = k1 = 0.0
    for _ in range(100_000):  # converges in a few thousand steps
        # predict: F P Fᵀ + Q with F = [[1, -dt], [0, 1]], Q = diag(qa, qb) (already · dt)
        a00 = p00 - step * (p01 + p10) + step * step * p11 + qa
        a01 = p01 - step * p11
        a10 = p10 - step * p11
        a11 = p11 + qb
        k0 = a00 / (a00 + r)
        k1 = a10 / (a00 + r)
        n00 = a00 - k0 * a00
        n01 = a01 - k0 * a01
        n10 = a10 - k1 * a00
        n11 = a11 - k1 * a01
        done = (
            abs(n00 - p00) <= 1e-12 * abs(n00)
            and abs(n01 - p01) <= 1e-12 * abs(n01)
            and abs(n10 - p10) <= 1e-12 * abs(n10)
            and abs(n11 - p11) <= 1e-12 * abs(n11)
        )
        p00, p01, p10, p11 = n00, n01, n10, n11
        if done:
            break
    return k0, k1


_compiled_steady_gain = None


def _steady_gain_fn():
    """numba-compiled once numba is loaded anyway (a tune runs this for hundreds of
    configurations after a sweep); plain Python for one replay, where loading numba just for
    this would cost more than the ~10 ms loop."""
    global _compiled_steady_gain
    if "numba" not in sys.modules:
        return _steady_gain
    if _compiled_steady_gain is None:
        try:
            from tiltlog.numba_start import import_numba

            numba = import_numba()
        except ImportError:
            return _steady_gain
        _compiled_steady_gain = numba.njit(cache=True)(_steady_gain)
    return _compiled_steady_gain


def _decay_samples(
    step: float, config: KalmanConfig, tolerance: float, *, gains: tuple[float, float] | None = None
) -> int:
    """Samples for the slowest mode of the steady closed loop (I − K H) F to reach tolerance;
    ``gains``: the steady (K0, K1) when already known."""
    if gains is None:
        gains = _steady_gain_fn()(
            float(step), config.q_angle * step, config.q_bias * step, float(config.r_measure)
        )
    k0, k1 = gains
    transition = np.array([[1.0, -step], [0.0, 1.0]])
    closed_loop = (np.eye(2) - np.outer([k0, k1], [1.0, 0.0])) @ transition
    radius = float(np.max(np.abs(np.linalg.eigvals(closed_loop))))
    return int(math.ceil(math.log(tolerance) / math.log(radius))) if 0 < radius < 1 else 0
