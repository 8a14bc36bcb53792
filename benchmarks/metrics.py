"""Metrics for a block of configurations at once, beside today's per-series path.

Every subject is timed interleaved with its baseline, the same number of repeats, minimum and
median both printed (benchmarks/harness.py), in ns per sample·row. The baseline is the metrics'
single-series code as it was before the row kernels (tests/metrics/baseline.py, the copy the
tests hold the row functions to), called once per row as the replay did; the row kernels
themselves are timed against their own state before issue 13's work on them
(benchmarks/baselines/metrics_kernels.py, a copy, so the comparison stays the same whatever
tiltlog becomes).

The block is k filter-like rows (a slow wander, 0.2° noise, 0.2 % spikes of ±5°) of an hour at
1 kHz (3.6 M samples) and of 30 s at 100 Hz. Workloads:
  noise    noise_stats_rows over each row's own settled window (Tukey IQR std, std, ptp, mean)
  truth    against_truth_rows on a static truth (lag NaN), and on a moving truth; for the
           first block of a sweep (the truth's detrend computed) and a later one (kept)
  windows  settled_window for each row's configuration (the filter's start-up, per boot)
  kernels  the summaries and error kernels alone, before and now, on the hour
The budget (issue 13): ~3 ns per sample·row for all of it on a static file, on one core.

    .venv/bin/python benchmarks/metrics.py [--rows 8] [--repeats 5] [--skip-moving]
    .venv/bin/python benchmarks/metrics.py --kernels-only --rows 100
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
from baselines import metrics_kernels as kernels_before  # noqa: E402
from harness import compare, print_comparison  # noqa: E402

from tests.metrics.baseline import against_truth, noise_stats, settled_mask  # noqa: E402
from tiltlog.kalman import KalmanConfig  # noqa: E402
from tiltlog.metrics import kernels, noise  # noqa: E402
from tiltlog.metrics import truth as truth_module  # noqa: E402
from tiltlog.metrics.noise import noise_stats_rows, settled_window  # noqa: E402
from tiltlog.metrics.truth import against_truth_rows  # noqa: E402

# ---- the baselines. The metrics' single-series code as it was before the row kernels is
# tests/metrics/baseline.py (the very copy the tests hold the row functions to); the row
# kernels as they were before issue 13's work on them are benchmarks/baselines/metrics_kernels.py.

# ---- the workload


def filter_like(rng, k: int, n: int) -> np.ndarray:
    """k rows made one at a time (100 rows of an hour are 2.9 GB: no (k, n) temporaries)."""
    values = np.empty((k, n))
    for row in values:
        row[:] = 10.0 + np.cumsum(rng.normal(0, 0.01, n)) + rng.normal(0, 0.2, n)
        spikes = rng.random(n) < 0.002
        row += np.where(spikes, rng.choice([-5.0, 5.0], n), 0.0)
    return values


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

    check([astuple(s) for s in base_noise()], [astuple(s) for s in new_noise()])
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

        check([astuple(c) for c in base_truth()], [astuple(c) for c in new_truth()])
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


def run_kernels(seconds: float, rate_hz: float, k: int, repeats: int) -> None:
    """The row kernels alone, before (benchmarks/baselines/metrics_kernels.py) and now, on the
    same block: the noise summary of each row over its own window, and the truth's error
    statistics against a static truth. Both share the rows among the cores alike."""
    n = int(seconds * rate_hz)
    rng = np.random.default_rng(0)
    block = filter_like(rng, k, n)
    units = n * k
    print(f"\nrow kernels, {seconds:g} s at {rate_hz:g} Hz: {k} rows × {n} samples "
          f"({units / 1e6:.1f} M sample·rows)")  # fmt: skip
    sets = [np.array([[min(n // 2, 1500 + 97 * i), n]]) for i in range(k)]  # each its start-up
    row_sets = np.arange(k).reshape(k, 1)

    def before_summaries():
        return kernels_before.summaries(block, sets, row_sets)

    def summaries():
        return kernels.summaries(block, sets, row_sets, backend="numba")

    check_arrays(before_summaries(), summaries())
    print(" summaries (noise: mean, std, ptp, quartiles, Tukey inliers' mean and std)")
    print_comparison(compare("f78bd17 summaries_kernel", before_summaries,
                             "summaries_kernel", summaries, repeats=repeats),
                     unit_count=units, unit="sample·row")  # fmt: skip
    truth = np.full(n, 12.0)

    def before_errors():
        return kernels_before.wrapped_error_stats(block, truth)

    def errors():
        return kernels.wrapped_error_stats(block, truth, backend="numba")

    check_arrays(before_errors(), errors())
    print(" truth errors (RMSE, max |error|, mean error) against a static truth")
    print_comparison(compare("f78bd17 error_stats", before_errors, "error_stats", errors,
                             repeats=repeats),
                     unit_count=units, unit="sample·row")  # fmt: skip


def check_arrays(expected: np.ndarray, got: np.ndarray) -> None:
    """Bit for bit, NaN equal to NaN (any NaN)."""
    nan = np.isnan(expected)
    if not (np.array_equal(nan, np.isnan(got)) and expected[~nan].tobytes() == got[~nan].tobytes()):
        raise SystemExit("the kernels' figures differ from the baseline's")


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
    parser.add_argument("--kernels-only", action="store_true",
                        help="only the row kernels before and now (no per-row baseline: at 100 "
                        "rows of an hour that alone takes minutes a repeat)")  # fmt: skip
    args = parser.parse_args()
    from tiltlog.kalman import usable_cores

    print(f"{usable_cores()} usable cores")
    run_kernels(3600.0, 1000.0, args.rows, args.repeats)
    if args.kernels_only:
        return
    run("30 s at 100 Hz", 30.0, 100.0, args.rows, args.repeats, not args.skip_moving)
    run("1 h at 1 kHz", 3600.0, 1000.0, args.rows, args.repeats, not args.skip_moving)


if __name__ == "__main__":
    main()
