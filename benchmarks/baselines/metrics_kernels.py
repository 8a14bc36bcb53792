"""The metrics' compiled kernels as they were at commit f78bd17 (tiltlog/metrics/compiled.py,
verbatim but for this docstring, the constants defined here rather than imported, and the
driver at the end copied from tiltlog/metrics/kernels.py): benchmarks/metrics.py times today's
kernels against these, so the comparison stays the same whatever tiltlog becomes.

Imported only by the benchmark; numba caches its machine code beside this file.
"""

# ruff: noqa: E501

from __future__ import annotations

import math
import threading

import numba
import numpy as np

TUKEY_K = 1.5
COUNT, MEAN, STD, PTP, N_INLIERS, INLIER_MEAN, INLIER_STD, Q1, Q3 = range(9)
SUMMARY_SIZE = 9

jit = numba.njit(cache=True, error_model="numpy", nogil=True)


@jit
def np_mod(a, b):
    # numpy's npy_divmod remainder: C fmod, moved to the divisor's sign, +0 for zero
    mod = np.fmod(a, b)
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = math.copysign(0.0, b)
    return mod


@jit
def mod_360(a):
    # np_mod(a, 360.0) without a call to fmod where it is exact by hand: in [0, 360) fmod is a
    # itself, in [360, 720) it is a − 360 (exact: Sterbenz), in (−360, 0) a itself and numpy
    # then adds 360 (the same addition here)
    if 0.0 < a < 360.0:
        return a
    if a == 0.0:
        return 0.0  # numpy's zero remainder takes the divisor's sign: +0 for -0.0 too
    if 360.0 <= a < 720.0:
        return a - 360.0
    if -360.0 < a < 0.0:
        return a + 360.0
    return np_mod(a, 360.0)


@jit
def leaf(a, lo, n, centre, mode):
    # numpy's pairwise_sum below its block size; mode 1 sums (x − centre)², 2 sums x²
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            x = a[i]
            if mode == 1:
                x = (x - centre) * (x - centre)
            elif mode == 2:
                x = x * x
            res += x
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    if mode == 1:
        r0, r1 = (r0 - centre) * (r0 - centre), (r1 - centre) * (r1 - centre)
        r2, r3 = (r2 - centre) * (r2 - centre), (r3 - centre) * (r3 - centre)
        r4, r5 = (r4 - centre) * (r4 - centre), (r5 - centre) * (r5 - centre)
        r6, r7 = (r6 - centre) * (r6 - centre), (r7 - centre) * (r7 - centre)
    elif mode == 2:
        r0, r1, r2, r3 = r0 * r0, r1 * r1, r2 * r2, r3 * r3
        r4, r5, r6, r7 = r4 * r4, r5 * r5, r6 * r6, r7 * r7
    i = 8
    end = n - (n % 8)
    while i < end:
        b = lo + i
        x0, x1, x2, x3 = a[b], a[b + 1], a[b + 2], a[b + 3]
        x4, x5, x6, x7 = a[b + 4], a[b + 5], a[b + 6], a[b + 7]
        if mode == 1:
            x0, x1 = (x0 - centre) * (x0 - centre), (x1 - centre) * (x1 - centre)
            x2, x3 = (x2 - centre) * (x2 - centre), (x3 - centre) * (x3 - centre)
            x4, x5 = (x4 - centre) * (x4 - centre), (x5 - centre) * (x5 - centre)
            x6, x7 = (x6 - centre) * (x6 - centre), (x7 - centre) * (x7 - centre)
        elif mode == 2:
            x0, x1, x2, x3 = x0 * x0, x1 * x1, x2 * x2, x3 * x3
            x4, x5, x6, x7 = x4 * x4, x5 * x5, x6 * x6, x7 * x7
        r0 += x0
        r1 += x1
        r2 += x2
        r3 += x3
        r4 += x4
        r5 += x5
        r6 += x6
        r7 += x7
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        x = a[lo + i]
        if mode == 1:
            x = (x - centre) * (x - centre)
        elif mode == 2:
            x = x * x
        res += x
        i += 1
    return res


@jit
def total(a, lo, n, centre, low, high, mode, filtered):
    # np.add.reduce: the identity 0 plus numpy's recursive pairwise sum, here with an
    # explicit stack (left half, right half, then their sum: the recursion's order).
    # Filtered, the sum is over the first n values of a[lo:] inside [low, high], as
    # if they had been copied out first: each block is gathered when its turn comes.
    block = np.empty(128 if filtered else 0)
    cursor = lo
    s_lo = np.empty(192, np.int64)
    s_n = np.empty(192, np.int64)
    s_join = np.empty(192, np.bool_)
    partial = np.empty(96)
    sp, rp = 1, 0
    s_lo[0], s_n[0], s_join[0] = lo, n, False
    while sp > 0:
        sp -= 1
        start, size, join = s_lo[sp], s_n[sp], s_join[sp]
        if join:
            rp -= 1
            partial[rp - 1] = partial[rp - 1] + partial[rp]
        elif size <= 128:
            if filtered:
                got = 0
                while got < size:  # stored always, kept when inside: no branch
                    x = a[cursor]
                    cursor += 1
                    block[got] = x
                    got += (x >= low) & (x <= high)
                partial[rp] = leaf(block, 0, size, centre, mode)
            else:
                partial[rp] = leaf(a, start, size, centre, mode)
            rp += 1
        else:
            half = size // 2
            half -= half % 8
            s_lo[sp], s_n[sp], s_join[sp] = start, size, True
            s_lo[sp + 1], s_n[sp + 1], s_join[sp + 1] = start + half, size - half, False
            s_lo[sp + 2], s_n[sp + 2], s_join[sp + 2] = start, half, False
            sp += 3
    return 0.0 + partial[0]


@jit
def plain_sum(a, lo, n):
    return total(a, lo, n, 0.0, 0.0, 0.0, 0, False)


@jit
def deviation_sum(a, lo, n, centre):
    return total(a, lo, n, centre, 0.0, 0.0, 1, False)


@jit
def square_sum(a, lo, n):
    return total(a, lo, n, 0.0, 0.0, 0.0, 2, False)


@jit
def inlier_sum(a, lo, count, low, high):
    return total(a, lo, count, 0.0, low, high, 0, True)


@jit
def inlier_deviation_sum(a, lo, count, centre, low, high):
    return total(a, lo, count, centre, low, high, 1, True)


@jit
def unwrap_into(x, out):
    # np.unwrap(period=360): a correction that runs from the first jump of 180° or more
    n = x.shape[0]
    if n == 0:
        return
    out[0] = x[0]
    correction = 0.0
    for i in range(1, n):
        dd = x[i] - x[i - 1]
        if not (abs(dd) < 180.0):
            ddmod = np_mod(dd - -180.0, 360.0) + -180.0
            if ddmod == -180.0 and dd > 0.0:
                ddmod = 180.0
            correction += ddmod - dd
        out[i] = x[i] + correction


@jit
def lerp(a, b, t):
    # numpy's _lerp, with its t ≥ 0.5 branch
    diff = b - a
    if t >= 0.5:
        return b - diff * (1.0 - t)
    return a + diff * t


@jit
def quartile_ranks(n):
    # np.percentile type 7 at 25 and 75 %: (previous, next, gamma) of each
    ranks = np.empty(4, np.int64)
    gammas = np.empty(2)
    for j in range(2):
        virtual = (n - 1) * (0.25 if j == 0 else 0.75)
        previous = math.floor(virtual)
        nxt = previous + 1.0
        if virtual >= n - 1:
            previous = -1.0
            nxt = -1.0
        gammas[j] = virtual - previous
        p, q = int(previous), int(nxt)
        ranks[2 * j] = p + n if p < 0 else p
        ranks[2 * j + 1] = q + n if q < 0 else q
    return ranks, gammas


@jit
def histogram_bins(a, lo, n, low, scale, ranks, bins):
    # a monotone map of values onto `bins` bins from `low` at `scale` bins per unit: the
    # bin holding each (ascending) rank, the count of values in the bins below it, and
    # the counts
    counts = np.zeros(bins, np.int64)
    for i in range(lo, lo + n):
        b = int((a[i] - low) * scale)
        counts[min(b, bins - 1)] += 1
    found = np.empty(len(ranks), np.int64)
    below = np.empty(len(ranks), np.int64)
    seen, b = 0, 0
    for j in range(len(ranks)):
        while seen + counts[b] <= ranks[j]:
            seen += counts[b]
            b += 1
        found[j], below[j] = b, seen
    return found, below, counts


@jit
def keep_bins(values, low, scale, bins, first, last, size):
    kept = np.empty(size)
    count = 0
    for x in values:
        b = min(int((x - low) * scale), bins - 1)
        if first <= b and b <= last:
            kept[count] = x
            count += 1
    return kept


@jit
def narrow(values, targets):
    # sorted(values)[targets] (targets ascending and close together): while there are many
    # values, keep only those in the histogram bins that hold the targets
    while values.shape[0] > 2048:
        low, high = values.min(), values.max()
        scale = 4096 / (high - low) if high > low else 0.0
        if not (0.0 < scale < np.inf):
            break
        found, below, counts = histogram_bins(values, 0, values.shape[0], low, scale,
                                              targets, 4096)  # fmt: skip
        size = counts[found[0] : found[-1] + 1].sum()
        if size == values.shape[0]:
            break  # one bin holds them all: nothing to gain
        values = keep_bins(values, low, scale, 4096, found[0], found[-1], size)
        targets = targets - below[0]
    ordered = np.sort(values)
    out = np.empty(len(targets))
    for j in range(len(targets)):
        out[j] = ordered[targets[j]]
    return out


@jit
def with_extremes(at, values):
    out = np.empty(6)
    out[:4] = at
    out[4], out[5] = extremes(values, 0, values.shape[0])
    return out


@jit
def order_statistics(a, lo, n, ranks):
    # sorted(a[lo:lo + n])[ranks], the ranks being the two quartiles' neighbours, without
    # sorting it all: a strided sample's order statistics bracket each quartile (a margin
    # of six standard deviations of a sample quantile's rank), one pass counts the values
    # below each bracket and keeps those inside, and only those are narrowed and sorted
    values = a[lo : lo + n]
    if n <= 65536:
        return with_extremes(narrow(values.copy(), ranks), values)
    size = 16384
    sample = np.empty(size)
    for j in range(size):
        sample[j] = values[(j * n) // size]
    margin = 3 * int(math.sqrt(size)) + 2
    bounds = np.empty(4)
    for q in range(2):
        first = (ranks[2 * q] * size) // n - margin
        last = (ranks[2 * q + 1] * size) // n + margin + 1
        wanted = np.array([max(first, 0), min(last, size - 1)])
        pair = narrow(sample.copy(), wanted)
        bounds[2 * q] = pair[0] if first >= 0 else -np.inf
        bounds[2 * q + 1] = pair[1] if last < size else np.inf
    low1, high1, low3, high3 = bounds[0], bounds[1], bounds[2], bounds[3]
    capacity = 4 * (2 * margin + 2) * (n // size + 1)
    kept1, kept3 = np.empty(capacity), np.empty(capacity)
    below1 = below3 = c1 = c3 = 0
    smallest = largest = values[0]
    for x in values:  # one branch per bracket, rarely taken: the tests are bitwise
        smallest = min(smallest, x)
        largest = max(largest, x)
        below1 += x < low1
        below3 += x < low3
        if (x >= low1) & (x <= high1):
            if c1 < capacity:
                kept1[c1] = x
            c1 += 1
        if (x >= low3) & (x <= high3):
            if c3 < capacity:
                kept3[c3] = x
            c3 += 1
    if (c1 > capacity or c3 > capacity
            or not (below1 <= ranks[0] and ranks[1] < below1 + c1)
            or not (below3 <= ranks[2] and ranks[3] < below3 + c3)):  # fmt: skip
        return with_extremes(narrow(values.copy(), ranks), values)  # an unlucky sample
    out = np.empty(6)
    out[0:2] = narrow(kept1[:c1], ranks[0:2] - below1)
    out[2:4] = narrow(kept3[:c3], ranks[2:4] - below3)
    out[4], out[5] = smallest, largest
    return out


@numba.njit(cache=True, error_model="numpy", nogil=True, fastmath={"nnan", "nsz"})
def extremes(a, lo, n):
    # min and max for a series without NaN (the caller checks): exact, so the fast-math
    # flags only let the loop vectorise
    high = low = a[lo]
    for i in range(lo, lo + n):
        x = a[i]
        high = max(high, x)
        low = min(low, x)
    return low, high


@jit
def has_nan(a, lo, n):
    for i in range(lo, lo + n):
        if a[i] != a[i]:
            return True
    return False


@jit
def count_inside(a, lo, n, low, high):
    count = 0
    for i in range(lo, lo + n):
        x = a[i]
        count += (x >= low) & (x <= high)
    return count


@jit
def summary(a, lo, n, out):
    out[COUNT] = n
    if n == 0:
        out[MEAN:] = np.nan
        out[N_INLIERS] = 0.0
        return
    mean = plain_sum(a, lo, n) / n
    out[MEAN] = mean
    out[STD] = math.sqrt(deviation_sum(a, lo, n, mean) / max(n - 1, 0))
    if mean != mean and has_nan(a, lo, n):  # a NaN makes every figure NaN, as in numpy
        out[PTP:] = np.nan
        out[N_INLIERS] = 0.0
        return
    ranks, gammas = quartile_ranks(n)
    at = order_statistics(a, lo, n, ranks)  # and the min and max, in the same pass
    out[PTP] = at[5] - at[4]
    q1 = lerp(at[0], at[1], gammas[0])
    q3 = lerp(at[2], at[3], gammas[1])
    out[Q1], out[Q3] = q1, q3
    spread = q3 - q1
    fence_low, fence_high = q1 - TUKEY_K * spread, q3 + TUKEY_K * spread
    count = count_inside(a, lo, n, fence_low, fence_high)
    out[N_INLIERS] = count
    if count == 0:
        out[INLIER_MEAN] = out[INLIER_STD] = np.nan
        return
    inlier_mean = inlier_sum(a, lo, count, fence_low, fence_high) / count
    out[INLIER_MEAN] = inlier_mean
    deviations = inlier_deviation_sum(a, lo, count, inlier_mean, fence_low, fence_high)
    out[INLIER_STD] = math.sqrt(deviations / max(count - 1, 0))


@jit
def unwrap_changes(x):
    # whether np.unwrap changes anything: a jump of 180° or more (or a NaN), or a -0.0
    # after the first sample (x + 0.0 turns it into +0.0)
    changes = False
    for i in range(1, x.shape[0]):
        dd = x[i] - x[i - 1]
        changes |= (not (abs(dd) < 180.0)) | (x[i] == 0.0)
    return changes


@jit
def summarise_row(row, flat, offsets, sets, workspace, out):
    # the row unwrapped (into the workspace only when that changes it), then each set
    source = row
    if unwrap_changes(row):
        unwrap_into(row, workspace[0])
        source = workspace[0]
    for j in range(sets.shape[0]):
        s = sets[j]
        if s < 0:
            out[j, :] = np.nan
            continue
        first, last = offsets[s], offsets[s + 1]
        if last - first == 1:
            lo, hi = flat[first, 0], flat[first, 1]
            summary(source, lo, hi - lo, out[j])
            continue
        at = 0
        gathered = workspace[1]
        for r in range(first, last):
            for m in range(flat[r, 0], flat[r, 1]):
                gathered[at] = source[m]
                at += 1
        summary(gathered, 0, at, out[j])


@jit
def summaries_kernel(values, flat, offsets, row_sets, workspace, out, first, last):
    for i in range(first, last):
        summarise_row(values[i], flat, offsets, row_sets[i], workspace, out[i])


@jit
def row_means_kernel(values, lo, hi, out):
    for i in range(values.shape[0]):
        out[i] = plain_sum(values[i], lo, hi - lo) / (hi - lo)


@jit
def unwrap_rows_kernel(values, out, first, last):
    for i in range(first, last):
        unwrap_into(values[i], out[i])


@jit
def error_stats(values, truth, error, out, first, last):
    n = values.shape[1]
    for i in range(first, last):
        largest = 0.0
        nan = False
        for m in range(n):
            e = mod_360((values[i, m] - truth[m]) + 180.0) - 180.0
            error[m] = e
            size = abs(e)
            if size > largest:
                largest = size
            if e != e:
                nan = True
        out[i, 0] = math.sqrt(square_sum(error, 0, n) / n)
        out[i, 1] = np.nan if nan else (largest if n else np.nan)
        out[i, 2] = plain_sum(error, 0, n) / n


# ---- the driver (tiltlog/metrics/kernels.py at f78bd17: summaries, wrapped_error_stats and the
# threads that share the rows, always the numba backend)

PARALLEL_WORK = 2_000_000


def summaries(values, sets, row_sets):
    values = np.ascontiguousarray(values, dtype=np.float64)
    row_sets = np.asarray(row_sets, dtype=np.int64)
    k, n = values.shape
    flat, offsets = _flatten(sets)
    out = np.empty((k, row_sets.shape[1], SUMMARY_SIZE))
    _on_threads(
        k,
        n,
        lambda slot, first, last: summaries_kernel(
            values, flat, offsets, row_sets, slot, out, first, last
        ),
    )
    return out


def wrapped_error_stats(values, truth):
    values = np.ascontiguousarray(values, dtype=np.float64)
    truth = np.ascontiguousarray(truth, dtype=np.float64)
    out = np.empty((values.shape[0], 3))
    _on_threads(
        *values.shape,
        lambda slot, first, last: error_stats(values, truth, slot[0], out, first, last),
    )
    return out


def _flatten(sets):
    offsets = np.zeros(len(sets) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(r) for r in sets])
    flat = np.concatenate(
        [np.asarray(r, np.int64).reshape(-1, 2) for r in sets] or [np.empty((0, 2), np.int64)]
    )
    return np.ascontiguousarray(flat, dtype=np.int64), offsets


_workspaces: dict = {}


def _on_threads(k, n, call):
    from tiltlog.kalman import usable_cores

    threads = max(1, min(k, usable_cores())) if k * n >= PARALLEL_WORK else 1
    key = (threads, n)
    if key not in _workspaces:
        _workspaces.clear()
        _workspaces[key] = np.empty((threads, 2, n))
    slots = _workspaces[key]
    cuts = [k * j // threads for j in range(threads + 1)]
    if threads == 1:
        call(slots[0], 0, k)
        return
    errors = []

    def work(j):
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
