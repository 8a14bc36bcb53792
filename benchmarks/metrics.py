"""Metrics for a block of configurations at once, beside today's per-series path.

Every subject is timed interleaved with its baseline, the same number of repeats, minimum and
median both printed (benchmarks/harness.py), in ns per sample·row. The baseline is the metrics'
single-series code as it was before the row kernels (copied below, so the comparison stays
the same whatever tiltlog becomes), called once per row as the replay did.

The block is k filter-like rows (a slow wander, 0.2° noise, 0.2 % spikes of ±5°) of an hour at
1 kHz (3.6 M samples) and of 30 s at 100 Hz. Workloads:
  noise    noise_stats_rows over each row's own settled window (Tukey IQR std, std, ptp, mean)
  truth    against_truth_rows on a static truth (lag NaN), and on a moving truth; for the
           first block of a sweep (the truth's detrend computed) and a later one (kept)
  windows  settled_window for each row's configuration (the filter's start-up, per boot)
The budget (issue 13): ~3 ns per sample·row for all of it on a static file, on one core.

    .venv/bin/python benchmarks/metrics.py [--rows 8] [--repeats 5] [--skip-moving]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a source checkout
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
from harness import compare, print_comparison  # noqa: E402

from tiltlog.errors import DataError  # noqa: E402
from tiltlog.estimation.angles import unwrap_deg, wrapped_difference  # noqa: E402
from tiltlog.kalman import KalmanConfig, kalman_filter  # noqa: E402
from tiltlog.metrics import noise  # noqa: E402
from tiltlog.metrics import truth as truth_module  # noqa: E402
from tiltlog.metrics.noise import (  # noqa: E402
    _decay_samples,
    _steady_gain_fn,
    noise_stats_rows,
    settled_window,
)
from tiltlog.metrics.truth import against_truth_rows  # noqa: E402

# ---- the baseline: today's single-series functions (commit ee8f231), verbatim but for names


def tukey_inliers(values: np.ndarray, *, k: float = 1.5) -> np.ndarray:
    q1, q3 = np.percentile(values, [25.0, 75.0])
    spread = q3 - q1
    return (values >= q1 - k * spread) & (values <= q3 + k * spread)


def noise_stats(
    angle: np.ndarray, *, start_index: int = 0, scored: np.ndarray | None = None
) -> dict:
    """Noise of ``angle[start_index:]``, or of the samples ``scored`` marks (a boolean mask, see
    settled_mask), in degrees (unwrapped, so a hold at ±180° is one level)."""
    values = unwrap_deg(np.asarray(angle, dtype=float))
    if scored is not None:
        start_index = int(np.argmax(scored)) if scored.any() else len(values)
        values = values[scored]
    else:
        values = values[start_index:]
    if values.size < 4:
        raise DataError(
            f"Noise needs at least 4 samples after the start index, but only {values.size} remain."
        )
    inliers = values[tukey_inliers(values)]
    return dict(
        std_iqr=float(np.std(inliers, ddof=1)),
        std=float(np.std(values, ddof=1)),
        peak_to_peak=float(np.ptp(values)),
        mean=float(np.mean(values)),
        n_used=int(inliers.size),
        n_outliers=int(values.size - inliers.size),
        start_index=int(start_index),
    )


def kalman_convergence(
    dt: np.ndarray | float,
    config: KalmanConfig | None = None,
    *,
    n_samples: int | None = None,
    tolerance: float = 0.01,
) -> dict:
    """Where the Kalman filter's start-up transient ends (see the module docstring)."""
    config = KalmanConfig() if config is None else config
    steps = np.asarray(dt, dtype=float)
    if steps.ndim == 0:
        if n_samples is None:
            raise DataError("A scalar dt needs n_samples to say how long the recording is.")
        steps = np.full(n_samples, float(steps))
    zeros = np.zeros(steps.size)
    gain = kalman_filter(zeros, zeros, steps, config, keep_history=True).gain[0]
    step = float(np.median(steps[1:])) if steps.size > 1 else 0.01
    # against the steady filter's gain (not the last sample's): the same start-up however long
    # the recording is
    steady = _steady_gain_fn()(
        step, config.q_angle * step, config.q_bias * step, float(config.r_measure)
    )[0]
    unsettled = np.nonzero(np.abs(gain[1:] - steady) > tolerance * steady)[0]
    gain_settled = int(unsettled[-1] + 2) if unsettled.size else 1
    decay = _decay_samples(step, config, tolerance)
    return dict(
        index=min(gain_settled + decay, steps.size),
        gain_settled_index=gain_settled,
        decay_samples=decay,
        steady_gain=steady,
    )


def settled_mask(
    dt: np.ndarray, starts: Sequence[int], configs: Sequence[KalmanConfig | None]
) -> np.ndarray:
    """Samples past the Kalman filter's start-up, for a filter that starts over at each of
    ``starts`` (the first sample of each board boot) with ``configs[k]`` from ``starts[k]``.

    The start-up is kalman_convergence() at the stretch's typical (median) dt: it depends on
    the filter and the recording only, and a lost frame later on (a longer dt that nudges the
    gain) is not mistaken for a start-up. ``None`` is a filter without one (every sample).
    """
    n = len(dt)
    mask = np.ones(n, dtype=bool)
    bounds = [*starts, n]
    for k, config in enumerate(configs):
        lo, hi = bounds[k], bounds[k + 1]
        if config is None or hi <= lo:
            continue
        step = float(np.median(dt[lo + 1 : hi])) if hi - lo > 1 else 0.01
        mask[lo : lo + _convergence_index(step, config, hi - lo)] = False
    return mask


def _convergence_index(step: float, config: KalmanConfig, n: int) -> int:
    return kalman_convergence(step, config, n_samples=n)["index"]


def against_truth(
    t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, *, max_lag_s: float = 1.0
) -> dict:
    times = np.asarray(t, dtype=float)
    est, true = np.asarray(estimate, dtype=float), np.asarray(truth, dtype=float)
    if not (times.shape == est.shape == true.shape) or times.size < 3:
        raise DataError("Truth comparison needs times, estimate and truth of one length.")
    error = wrapped_difference(est, true)
    step = float(np.median(np.diff(times)))
    return dict(
        rmse_deg=float(np.sqrt(np.mean(error**2))),
        max_abs_error_deg=float(np.max(np.abs(error))),
        mean_error_deg=float(np.mean(error)),
        lag_s=_lag_samples(unwrap_deg(est), unwrap_deg(true), int(max_lag_s / step)) * step,
    )


def _lag_samples(estimate: np.ndarray, truth: np.ndarray, max_lag: int) -> float:
    """Lag k maximising Σ estimate[j + k]·truth[j] of the detrended series, sub-sample by a
    parabola through the peak. Detrending first keeps a steady rotation from dominating."""
    x = np.arange(estimate.size)
    a = estimate - np.polyval(np.polyfit(x, estimate, 1), x)
    b = truth - np.polyval(np.polyfit(x, truth, 1), x)
    if np.std(b) < 1e-9 or np.std(a) < 1e-9:
        return float("nan")
    size = 1 << int(np.ceil(np.log2(2 * a.size)))
    correlation = np.fft.irfft(np.fft.rfft(a, size) * np.conj(np.fft.rfft(b, size)), size)
    max_lag = max(1, min(max_lag, a.size - 2))
    lags = np.arange(-max_lag, max_lag + 1)
    values = correlation[lags % size]
    k = int(np.argmax(values))
    if 0 < k < lags.size - 1:
        left, centre, right = values[k - 1], values[k], values[k + 1]
        curvature = left - 2 * centre + right
        offset = 0.5 * (left - right) / curvature if curvature != 0 else 0.0
        return float(lags[k] + offset)
    return float(lags[k])


# ---- the workload


def filter_like(rng, k: int, n: int) -> np.ndarray:
    wander = np.cumsum(rng.normal(0, 0.01, (k, n)), axis=1)
    values = 10.0 + wander + rng.normal(0, 0.2, (k, n))
    spikes = rng.random((k, n)) < 0.002
    return values + np.where(spikes, rng.choice([-5.0, 5.0], (k, n)), 0.0)


def configs(k: int) -> list[KalmanConfig]:
    q = np.geomspace(1e-4, 1e-2, k)
    return [KalmanConfig(q_angle=float(x), q_bias=0.003, r_measure=0.03) for x in q]


def run(label: str, seconds: float, rate_hz: float, k: int, repeats: int, moving: bool) -> None:
    n = int(seconds * rate_hz)
    rng = np.random.default_rng(0)
    block = filter_like(rng, k, n)
    t = np.arange(n) / rate_hz
    dt = np.full(n, 1.0 / rate_hz)
    dt[1:] += rng.uniform(-1e-3, 1e-3, n - 1) / rate_hz
    starts = [0]
    cfgs = configs(k)
    units = n * k
    print(f"\n{label}: {k} rows × {n} samples ({units / 1e6:.1f} M sample·rows)")

    def base_windows():
        return [settled_mask(dt, starts, [c]) for c in cfgs]

    def new_windows():
        noise._convergence_index.cache_clear()  # as cold as the baseline, which has no cache
        noise._last_steps = None
        return [settled_window(dt, starts, [c]) for c in cfgs]

    masks, windows = base_windows(), new_windows()
    assert all(np.array_equal(m, w.mask()) for m, w in zip(masks, windows))
    print(" windows (each configuration's start-up)")
    print_comparison(compare("today: settled_mask per config", base_windows,
                             "settled_window", new_windows, repeats=repeats),
                     unit_count=units, unit="sample·row")  # fmt: skip

    def base_noise():
        return [noise_stats(row, scored=m) for row, m in zip(block, masks)]

    def new_noise():
        return noise_stats_rows(block, windows)

    check([tuple(d.values()) for d in base_noise()], [astuple(s) for s in new_noise()])
    print(" noise (Tukey IQR std, std, ptp, mean) over each row's window")
    print_comparison(compare("today: noise_stats per row", base_noise,
                             "noise_stats_rows", new_noise, repeats=repeats),
                     unit_count=units, unit="sample·row")  # fmt: skip
    truths = [("static", np.full(n, 12.0))]
    if moving:
        truths.append(("moving", 10.0 + 20.0 * np.sin(2 * np.pi * 0.05 * t)))
    for name, truth in truths:

        def base_truth(truth=truth):
            return [against_truth(t, row, truth) for row in block]

        def new_truth(truth=truth):
            truth_module._last_truth = None  # the first block: the truth's side computed too
            return against_truth_rows(t, block, truth)

        def later_block(truth=truth):
            return against_truth_rows(t, block, truth)  # the truth's side kept from before

        check([tuple(d.values()) for d in base_truth()], [astuple(c) for c in new_truth()])
        print(f" truth ({name})")
        print_comparison(compare("today: against_truth per row", base_truth,
                                 "against_truth_rows", new_truth, repeats=repeats),
                         unit_count=units, unit="sample·row")  # fmt: skip
        print(f" truth ({name}), a later block of the same sweep")
        print_comparison(compare("today: against_truth per row", base_truth,
                                 "against_truth_rows", later_block, repeats=repeats),
                         unit_count=units, unit="sample·row")  # fmt: skip

    def base_all():
        windows = base_windows()
        return base_noise(), base_truth(truths[0][1]), windows

    def new_all():
        windows = new_windows()
        truth_module._last_truth = None
        return noise_stats_rows(block, windows), against_truth_rows(t, block, truths[0][1])

    print(" all of it on a static file (windows + noise + truth)")
    print_comparison(compare("today: per row", base_all, "rows", new_all, repeats=repeats),
                     unit_count=units, unit="sample·row")  # fmt: skip


def astuple(record) -> tuple:
    return tuple(record.__dict__.values())


def check(expected: Sequence[tuple], got: Sequence[tuple]) -> None:
    """The subject's figures are the baseline's, to the last bit (NaN equal to NaN)."""
    a, b = np.array(expected, dtype=float), np.array(got, dtype=float)
    if not np.array_equal(a, b, equal_nan=True):
        raise SystemExit(f"the figures differ:\n{a}\n{b}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-moving", action="store_true", help="no moving truth (slow)")
    args = parser.parse_args()
    import numba

    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads")
    run("30 s at 100 Hz", 30.0, 100.0, args.rows, args.repeats, not args.skip_moving)
    run("1 h at 1 kHz", 3600.0, 1000.0, args.rows, args.repeats, not args.skip_moving)


if __name__ == "__main__":
    main()
