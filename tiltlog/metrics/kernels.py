"""The summaries every per-estimate metric is made of, for many rows (configurations) at once.

A summary of a row over a set of samples is what noise and hold accuracy report: the count, mean,
sample std (n − 1), peak-to-peak, and the mean, std and count of the values inside the Tukey
fences, all of the row *unwrapped* (np.unwrap, period 360) and then taken at the set's samples.
A set is a union of half-open index ranges, so a noise window (everything after the filter's
start-up) or a hold (the samples between two times) never needs a mask per row.

Two backends, one result to the last bit. ``numpy`` is the metrics' original arithmetic
(np.unwrap, np.percentile type 7, np.mean, np.std(ddof=1), np.ptp), one row at a time: it is the
definition, and what small inputs use, since loading numba costs ~0.3 s. ``numba``
(tiltlog.metrics.compiled) does the same in compiled loops, the rows shared among the cores by
threads (the loops release the GIL), reproducing numpy's own algorithms:
its pairwise float sum (blocks of ≤ 128 with 8 accumulators, the halves cut at multiples of 8),
np.mod's floored remainder, np.unwrap's running correction, and np.percentile's `_lerp`. Order
statistics are exact whatever finds them; here a strided sample brackets each quartile's rank
and each Tukey fence, so that a long selection takes three passes over memory: one sums, counts
the values below each quartile's bracket and keeps those inside it and those beyond the fences'
brackets (eight at a time, tiltlog.metrics.lanes), after which the quartiles, fences, inlier
count and the outliers themselves are known; one sums the squared deviations and the inliers;
one the inliers' squared deviations. Whatever the sample fails to bracket falls back to a
slower path with the same numbers. np.unwrap is not applied where it would change nothing (no
jump of 180° or more, no -0.0), which the first pass over a row's first selection checks on
the way. tests/metrics/test_kernels.py holds the two backends to equality.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence

import numpy as np

from tiltlog.estimation.angles import unwrap_deg, wrapped_difference

# Below this many sample·rows the numpy backend runs rather than load numba (tiltlog.kalman's
# SMALL_WORK: loading numba and its cached kernels costs more than numpy takes on that much).
SMALL_WORK = 100_000
TUKEY_K = 1.5

# columns of a summary
COUNT, MEAN, STD, PTP, N_INLIERS, INLIER_MEAN, INLIER_STD, Q1, Q3 = range(9)
SUMMARY_SIZE = 9

Ranges = np.ndarray  # (m, 2) int64: half-open [lo, hi) index ranges, sorted, disjoint


def ranges_of_mask(mask: np.ndarray) -> Ranges:
    """The runs of True in a boolean mask, as half-open (lo, hi) ranges."""
    flags = np.asarray(mask, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate(([False], flags, [False])).view(np.int8)))
    return edges.reshape(-1, 2).astype(np.int64)


def ranges_count(ranges: Ranges) -> int:
    return int(np.sum(ranges[:, 1] - ranges[:, 0])) if len(ranges) else 0


def tukey_fences(q1: float, q3: float, k: float = TUKEY_K) -> tuple[float, float]:
    """[Q1 − k·IQR, Q3 + k·IQR], in the order of operations tukey_inliers has always used."""
    spread = q3 - q1
    return q1 - k * spread, q3 + k * spread


def use_numba(work: int) -> bool:
    """Compiled kernels for large work, or whenever numba is loaded anyway (a sweep has)."""
    if work <= SMALL_WORK and "numba" not in sys.modules:
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def summaries(
    values: np.ndarray,
    sets: Sequence[Ranges],
    row_sets: np.ndarray,
    *,
    backend: str = "auto",
) -> np.ndarray:
    """(k, J, SUMMARY_SIZE) float64: row i of ``values`` (k, n) summarised over set
    ``sets[row_sets[i, j]]`` for each j. Counts are exact in float64 (n < 2**53)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    row_sets = np.asarray(row_sets, dtype=np.int64)
    k, n = values.shape
    if backend == "auto":
        backend = "numba" if use_numba(k * n) else "numpy"
    if backend == "numpy":
        return _summaries_numpy(values, sets, row_sets)
    flat, offsets = _flatten(sets)
    out = np.empty((k, row_sets.shape[1], SUMMARY_SIZE))
    kernel = _compiled()["summaries"]
    _on_threads(k, n, lambda slot, first, last: kernel(values, flat, offsets, row_sets,
                                                        slot, out, first, last))  # fmt: skip
    return out


# At this many sample·rows the rows are shared among the cores (threads: the kernels release
# the GIL); below it a thread's start costs more than it saves.
PARALLEL_WORK = 2_000_000

_workspaces: dict[tuple[int, int], np.ndarray] = {}
WORKSPACE_ROWS = 3


def _on_threads(k: int, n: int, call, *, scratch: bool = True) -> None:
    """call(workspace slot, first row, last row) over rows [0, k), split among the usable cores
    when the work is large, each thread with its own scratch (WORKSPACE_ROWS, n) slot."""
    from tiltlog.kalman import usable_cores

    threads = max(1, min(k, usable_cores())) if k * n >= PARALLEL_WORK else 1
    slots = _workspace(threads, n) if scratch else np.empty((threads, WORKSPACE_ROWS, 0))
    try:
        _split(call, slots, k, threads)
    finally:
        if scratch and _workspaces.get((threads, n)) is slots:
            _workspace_lock.release()


def _split(call, slots: np.ndarray, k: int, threads: int) -> None:
    cuts = [k * j // threads for j in range(threads + 1)]
    if threads == 1:
        call(slots[0], 0, k)
        return
    errors: list[BaseException] = []

    def work(j: int) -> None:
        try:
            call(slots[j], cuts[j], cuts[j + 1])
        except BaseException as err:  # noqa: BLE001 - raised again in the calling thread
            errors.append(err)

    helpers = [threading.Thread(target=work, args=(j,), daemon=True) for j in range(1, threads)]
    for helper in helpers:
        helper.start()
    work(0)
    for helper in helpers:
        helper.join()
    if errors:
        raise errors[0]


def _workspace(slots: int, n: int) -> np.ndarray:
    """(slots, 3, n) scratch for unwrapped and gathered rows and a long summary's kept values
    (tiltlog.metrics.compiled.long_summary), kept for the next call of the same size: a fresh
    30 MB buffer costs its page faults again (tens of ms) every call, though only what a call
    touches is ever resident. A call made while another thread holds it gets a fresh one."""
    key = (max(slots, 1), n)
    if not _workspace_lock.acquire(blocking=False):
        return np.empty((key[0], WORKSPACE_ROWS, n))
    if key not in _workspaces:
        _workspaces.clear()  # one size at a time: a sweep calls with one n
        _workspaces[key] = np.empty((key[0], WORKSPACE_ROWS, n))
    return _workspaces[key]


_workspace_lock = threading.Lock()


def row_means(values: np.ndarray, ranges: Ranges, *, backend: str = "auto") -> np.ndarray:
    """np.mean of each row of ``values`` (k, n) over the samples in ``ranges``, (k,)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    ranges = np.asarray(ranges, dtype=np.int64).reshape(-1, 2)
    if backend == "auto":
        backend = "numba" if use_numba(values.size) else "numpy"
    if backend == "numpy" or len(ranges) != 1:
        return np.array([np.mean(_gather(row, ranges)) for row in values])
    out = np.empty(values.shape[0])
    _compiled()["row_means"](values, int(ranges[0, 0]), int(ranges[0, 1]), out)
    return out


def unwrap_rows(values: np.ndarray, *, backend: str = "auto") -> np.ndarray:
    """np.unwrap(row, period=360) of every row, (k, n) float64."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if backend == "auto":
        backend = "numba" if use_numba(values.size) else "numpy"
    if backend == "numpy":
        return np.array([unwrap_deg(row) for row in values]).reshape(values.shape)
    out = np.empty_like(values)
    kernel = _compiled()["unwrap_rows"]
    _on_threads(*values.shape, lambda slot, first, last: kernel(values, out, first, last),
                scratch=False)  # fmt: skip
    return out


def wrapped_error_stats(
    values: np.ndarray, truth: np.ndarray, *, backend: str = "auto"
) -> np.ndarray:
    """(k, 3): RMSE, max |error| and mean error of each row against ``truth``, the error being
    wrapped_difference(row, truth) (the short way round)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    truth = np.ascontiguousarray(truth, dtype=np.float64)
    if backend == "auto":
        backend = "numba" if use_numba(values.size) else "numpy"
    out = np.empty((values.shape[0], 3))
    if backend == "numpy":
        for i, row in enumerate(values):
            error = wrapped_difference(row, truth)
            out[i] = np.sqrt(np.mean(error**2)), np.max(np.abs(error)), np.mean(error)
        return out
    kernel = _compiled()["error_stats"]
    _on_threads(*values.shape, lambda slot, first, last: kernel(values, truth, slot[0], out,
                                                                 first, last))  # fmt: skip
    return out


def _flatten(sets: Sequence[Ranges]) -> tuple[np.ndarray, np.ndarray]:
    offsets = np.zeros(len(sets) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(r) for r in sets])
    flat = np.concatenate([np.asarray(r, np.int64).reshape(-1, 2) for r in sets] or
                          [np.empty((0, 2), np.int64)])  # fmt: skip
    return np.ascontiguousarray(flat, dtype=np.int64), offsets


def _gather(values: np.ndarray, ranges: Ranges) -> np.ndarray:
    if len(ranges) == 1:
        return values[ranges[0, 0] : ranges[0, 1]]
    return np.concatenate([values[lo:hi] for lo, hi in ranges] or [values[:0]])


def _summary_numpy(values: np.ndarray, out: np.ndarray) -> None:
    """The metrics' original numpy arithmetic (noise_stats, hold_accuracy) on one selection."""
    out[COUNT] = values.size
    if values.size == 0:
        out[MEAN:] = np.nan
        out[N_INLIERS] = 0
        return
    q1, q3 = np.percentile(values, [25.0, 75.0])
    low, high = tukey_fences(q1, q3)
    inliers = values[(values >= low) & (values <= high)]
    with np.errstate(invalid="ignore", divide="ignore"):
        out[MEAN] = np.mean(values)
        out[STD] = np.std(values, ddof=1)
        out[PTP] = np.ptp(values)
        out[N_INLIERS] = inliers.size
        out[INLIER_MEAN] = np.mean(inliers) if inliers.size else np.nan
        out[INLIER_STD] = np.std(inliers, ddof=1) if inliers.size else np.nan
    out[Q1], out[Q3] = q1, q3


def _summaries_numpy(values, sets, row_sets) -> np.ndarray:
    k = values.shape[0]
    out = np.empty((k, row_sets.shape[1], SUMMARY_SIZE))
    for i in range(k):
        unwrapped = unwrap_deg(values[i])
        for j, s in enumerate(row_sets[i]):
            if s < 0:
                out[i, j] = np.nan
                continue
            _summary_numpy(_gather(unwrapped, np.asarray(sets[s]).reshape(-1, 2)), out[i, j])
    return out


# the truth's error statistics in one pass over each row, block by block (error_stats_blocks),
# or as before, the errors written out whole and summed from there (error_stats)
ERRORS_IN_BLOCKS = True

_kernels: dict | None = None


def _compiled() -> dict:
    """The numba kernels, compiled (or loaded from numba's cache) on first use."""
    global _kernels
    if _kernels is None:
        _kernels = _build()
    return _kernels


def _build() -> dict:
    # numba first through tiltlog.numba_start, whichever kernel loads first: its first cache
    # load would otherwise import scipy.linalg (~0.5 s) for nothing
    from tiltlog.numba_start import import_numba

    import_numba()
    from tiltlog.metrics import compiled

    return {
        "summaries": compiled.summaries_kernel,
        "unwrap_rows": compiled.unwrap_rows_kernel,
        "row_means": compiled.row_means_kernel,
        "error_stats": compiled.error_stats_blocks if ERRORS_IN_BLOCKS else compiled.error_stats,
        "error_stats_plain": compiled.error_stats,
        "error_stats_blocks": compiled.error_stats_blocks,
        "plain_sum": compiled.plain_sum,
        "order_statistics": compiled.order_statistics,
        "summary": compiled.summary,
        "quartile_ranks": compiled.quartile_ranks,
        "mod_360": compiled.mod_360,
    }
