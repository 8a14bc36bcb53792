"""The compiled kernels of tiltlog.metrics.kernels (see its docstring): numpy's own algorithms
reproduced in numba, one row at a time. Imported only when a metric needs them: importing numba
costs ~0.3 s. Module-level functions, so numba caches their machine code between processes
(numba's cache follows this file only: after a change to tiltlog.metrics.lanes alone, clear
tiltlog/metrics/__pycache__)."""

from __future__ import annotations

import math

import numba
import numpy as np

from tiltlog.metrics import lanes
from tiltlog.metrics.kernels import (
    COUNT,
    INLIER_MEAN,
    INLIER_STD,
    MEAN,
    N_INLIERS,
    PTP,
    Q1,
    Q3,
    STD,
    TUKEY_K,
)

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
    size, margin = BRACKET_SAMPLE, bracket_margin()
    bounds = sample_brackets(values, n, ranks)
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


# ---- a long selection (more than LONG values) in three passes over memory
#
# order_statistics above reads a long selection four times besides the sums (the bracket pass,
# the inlier count, the two filtered sums) and spends most of its time in a branch per value.
# Here each pass does the most it can with what the passes before it found, and the values are
# gathered eight at a time (tiltlog.metrics.lanes): pass 1 sums, counts the values below each
# quartile's bracket and keeps those inside it, and keeps every value outside a bracket of
# the Tukey fences (with its index) — so once the quartiles are known, the fences, the inlier
# count and the very outliers are known without another pass; pass 2 sums (x − mean)² and the
# inliers (skipping the known outliers); pass 3 sums the inliers' (x − inlier mean)² and finds
# the extremes. Whatever the sample does not bracket (an unlucky sample, an overflow) falls
# back to the code above: the numbers are the same either way, only slower.

LONG = 65536


@jit
def sum_block(a, start, size):
    return lanes.block_sum(a, start, size)


@jit
def square_block(a, start, size, centre):
    return lanes.block_square_sum(a, start, size, centre)


@jit
def walker(n):
    # numpy's pairwise sum of n values (total above) as a walk: walk_next hands out its
    # blocks left to right, doing the recursion's joins on the way, walk_push takes each
    # block's sum, walk_total gives the sum
    s_lo, s_n = np.empty(192, np.int64), np.empty(192, np.int64)
    s_join = np.empty(192, np.bool_)
    s_lo[0], s_n[0], s_join[0] = 0, n, False
    return s_lo, s_n, s_join, np.empty(96), np.array([1, 0], np.int64)


@jit
def walk_next(w):
    # the next block (start, size), or (-1, 0) after the last (a walk is complete only once
    # this has been returned: the last joins are made on the way to it)
    s_lo, s_n, s_join, partial, state = w
    sp, rp = state[0], state[1]
    while sp > 0:
        sp -= 1
        start, size, join = s_lo[sp], s_n[sp], s_join[sp]
        if join:
            rp -= 1
            partial[rp - 1] = partial[rp - 1] + partial[rp]
        elif size <= 128:
            state[0], state[1] = sp, rp
            return start, size
        else:
            half = size // 2
            half -= half % 8
            s_lo[sp], s_n[sp], s_join[sp] = start, size, True
            s_lo[sp + 1], s_n[sp + 1], s_join[sp + 1] = start + half, size - half, False
            s_lo[sp + 2], s_n[sp + 2], s_join[sp + 2] = start, half, False
            sp += 3
    state[0], state[1] = sp, rp
    return -1, 0


@jit
def walk_push(w, value):
    partial, state = w[3], w[4]
    partial[state[1]] = value
    state[1] += 1


@jit
def walk_total(w):
    return 0.0 + w[3][0]


BRACKET_SAMPLE = 16384  # values in the strided sample that brackets the quartiles


@jit
def bracket_margin():
    # ranks either side of a quartile's place in the sample: ~7 standard deviations of a
    # sample quantile's rank
    return 3 * int(math.sqrt(BRACKET_SAMPLE)) + 2


@jit
def sample_brackets(values, n, ranks):
    # (low1, high1, low3, high3): a strided sample's order statistics around each quartile's
    # rank, a margin of ~7 standard deviations of a sample quantile's rank either side (as
    # order_statistics)
    size, margin = BRACKET_SAMPLE, bracket_margin()
    sample = np.empty(size)
    for j in range(size):
        sample[j] = values[(j * n) // size]
    bounds = np.empty(4)
    for q in range(2):
        first = (ranks[2 * q] * size) // n - margin
        last = (ranks[2 * q + 1] * size) // n + margin + 1
        wanted = np.array([max(first, 0), min(last, size - 1)])
        pair = narrow(sample.copy(), wanted)
        bounds[2 * q] = pair[0] if first >= 0 else -np.inf
        bounds[2 * q + 1] = pair[1] if last < size else np.inf
    return bounds


@jit
def scan_tail(a, lo, hi, bounds, kept1, count1, kept3, count3, far, far_at, far_count, check):
    # scan_block's counts, kept and far values and unwrap changes for a[lo:hi] one by one
    below1 = below3 = bad = 0
    for i in range(lo, hi):
        x = a[i]
        below1 += x < bounds[0]
        below3 += x < bounds[2]
        if (x >= bounds[0]) & (x <= bounds[1]):
            kept1[count1] = x
            count1 += 1
        if (x >= bounds[2]) & (x <= bounds[3]):
            kept3[count3] = x
            count3 += 1
        if (x < bounds[4]) | (x > bounds[5]):
            far[far_count] = x
            far_at[far_count] = i
            far_count += 1
        if check and i >= 1:
            dd = x - a[i - 1]
            bad += (not (abs(dd) < 180.0)) | (x == 0.0)
    return below1, below3, count1, count3, far_count, bad


@jit
def select_between(values, low, high, targets):
    # sorted(values)[targets] for values all inside [low, high] and two targets: one histogram
    # of 4096 bins over the bracket, the values of the bins holding the targets kept, and only
    # those sorted (narrow when the bracket is degenerate or a bin holds too many: ties)
    bins = 4096
    width = high - low
    scale = bins / width if width > 0.0 else 0.0
    if not (0.0 < scale < np.inf):
        return narrow(values.copy(), targets)
    counts = np.zeros(bins + 1, np.int64)
    for i in range(values.shape[0]):
        counts[int((values[i] - low) * scale)] += 1
    counts[bins - 1] += counts[bins]  # high itself, or a rounding up to it
    seen, b = 0, 0
    while seen + counts[b] <= targets[0]:
        seen += counts[b]
        b += 1
    first, below = b, seen
    while seen + counts[b] <= targets[1]:
        seen += counts[b]
        b += 1
    size = 0
    for j in range(first, b + 1):
        size += counts[j]
    kept = np.empty(size)
    m = 0
    for i in range(values.shape[0]):
        x = values[i]
        j = min(int((x - low) * scale), bins - 1)
        if first <= j and j <= b:
            kept[m] = x
            m += 1
    if size > 4096:
        return narrow(kept, targets - below)
    ordered = np.sort(kept)
    out = np.empty(2)
    out[0], out[1] = ordered[targets[0] - below], ordered[targets[1] - below]
    return out


@jit
def inlier_span(a, cursor, size, outliers, k, block):
    # where the next `size` inliers from a[cursor] on are, the outliers being at the
    # (ascending) indices outliers[k:]: (the array and start to read them at, a copy in
    # `block` when outliers fall among them; the cursor after them; the next k)
    end = cursor + size
    first = k
    while k < outliers.shape[0] and outliers[k] < end:
        end += 1
        k += 1
    if k == first:
        return a, cursor, end, k
    got, p = 0, cursor
    for j in range(first, k + 1):
        stop = outliers[j] if j < k else end
        block[got : got + stop - p] = a[p:stop]
        got += stop - p
        p = stop + 1
    return block, 0, end, k


@jit
def long_summary(a, lo, n, out, scratch, check):
    # summary() of a[lo:lo + n] for n > LONG; returns how many unwrap changes pass 1 saw in
    # a[lo:lo + n] (with `check`), or -1 when it fell back to summary_short
    out[COUNT] = n
    ranks, gammas = quartile_ranks(n)
    values = a[lo : lo + n]
    b4 = sample_brackets(values, n, ranks)
    low1, high1, low3, high3 = b4[0], b4[1], b4[2], b4[3]
    bounds = np.empty(6)
    bounds[:4] = b4
    # every fence the quartiles in their brackets can give lies in [below, above] or beyond
    bounds[4] = high1 - TUKEY_K * (low3 - high1)
    bounds[5] = low3 + TUKEY_K * (low3 - high1)
    room = scratch.shape[0] // 4
    kept1, kept3 = scratch[:room], scratch[room : 2 * room]
    far, far_at = scratch[2 * room : 3 * room], scratch[3 * room : 4 * room].view(np.int64)
    # pass 1
    w = walker(n)
    below1 = below3 = count1 = count3 = far_count = bad = 0
    overflow = False
    while True:
        s, z = walk_next(w)
        if z == 0:
            break
        if z < 8 or max(count1, count3, far_count) + z > room:
            overflow = True
            break
        r = lanes.scan_block(a, lo + s, z, bounds, kept1, count1, kept3, count3, far, far_at,
                             far_count, check)  # fmt: skip
        walk_push(w, r[0])
        below1 += r[1]
        below3 += r[2]
        count1, count3, far_count = r[3], r[4], r[5]
        bad += r[6]
        tail = z - z % 8
        if check and lo + s == 0:  # scan_block starts its check at index 1
            for i in range(1, tail):
                dd = a[i] - a[i - 1]
                bad += (not (abs(dd) < 180.0)) | (a[i] == 0.0)
        if tail < z:
            t = scan_tail(a, lo + s + tail, lo + s + z, bounds, kept1, count1, kept3, count3,
                          far, far_at, far_count, check)  # fmt: skip
            below1 += t[0]
            below3 += t[1]
            count1, count3, far_count = t[2], t[3], t[4]
            bad += t[5]
    if overflow:
        summary_short(a, lo, n, out)
        return -1
    mean = walk_total(w) / n
    out[MEAN] = mean
    if mean != mean and has_nan(a, lo, n):  # a NaN makes every figure NaN, as in numpy
        out[STD:] = np.nan
        out[N_INLIERS] = 0.0
        return bad
    if not (below1 <= ranks[0] and ranks[1] < below1 + count1
            and below3 <= ranks[2] and ranks[3] < below3 + count3):  # fmt: skip
        summary_short(a, lo, n, out)  # an unlucky sample
        return -1
    pair1 = select_between(kept1[:count1], low1, high1, ranks[0:2] - below1)
    pair3 = select_between(kept3[:count3], low3, high3, ranks[2:4] - below3)
    q1 = lerp(pair1[0], pair1[1], gammas[0])
    q3 = lerp(pair3[0], pair3[1], gammas[1])
    spread = q3 - q1
    fence_low, fence_high = q1 - TUKEY_K * spread, q3 + TUKEY_K * spread
    if not (fence_low <= bounds[4] and fence_high >= bounds[5]):
        summary_short(a, lo, n, out)  # the far values need not hold every outlier
        return -1
    outliers = np.empty(far_count, np.int64)
    m = 0
    for i in range(far_count):
        x = far[i]
        outliers[m] = far_at[i]
        m += (x < fence_low) | (x > fence_high)
    outliers = outliers[:m]
    count = n - m
    out[Q1], out[Q3] = q1, q3
    out[N_INLIERS] = count
    # pass 2: the deviations of every value and the inliers' sum, side by side
    block = np.empty(128)
    w = walker(n)
    inl = walker(count)
    cs, cz = walk_next(inl)
    cursor, k = lo, 0
    while True:
        s, z = walk_next(w)
        if z == 0:
            break
        walk_push(w, lanes.block_square_sum(a, lo + s, z, mean))
        while cz > 0 and cursor < lo + s + z:
            source, at, cursor, k = inlier_span(a, cursor, cz, outliers, k, block)
            walk_push(inl, lanes.block_sum(source, at, cz))
            cs, cz = walk_next(inl)
    while cz > 0:
        source, at, cursor, k = inlier_span(a, cursor, cz, outliers, k, block)
        walk_push(inl, lanes.block_sum(source, at, cz))
        cs, cz = walk_next(inl)
    out[STD] = math.sqrt(walk_total(w) / max(n - 1, 0))
    inlier_mean = walk_total(inl) / count
    out[INLIER_MEAN] = inlier_mean
    # pass 3: the inliers' deviations, and the extremes (of the inliers and the outliers)
    inl = walker(count)
    cursor, k = lo, 0
    smallest = largest = a[lo]
    for i in range(far_count):
        smallest = min(smallest, far[i])
        largest = max(largest, far[i])
    while True:
        cs, cz = walk_next(inl)
        if cz == 0:
            break
        source, at, cursor, k = inlier_span(a, cursor, cz, outliers, k, block)
        walk_push(inl, lanes.block_square_sum(source, at, cz, inlier_mean))
        low, high = lanes.block_extremes(source, at, cz)
        smallest = min(smallest, low)
        largest = max(largest, high)
    out[INLIER_STD] = math.sqrt(walk_total(inl) / max(count - 1, 0))
    # equal extremes: +0.0 (numpy's ptp) whichever zeros they are
    out[PTP] = largest - smallest if largest != smallest else largest - largest
    return bad


@jit
def summary(a, lo, n, out, scratch):
    if n > LONG:
        long_summary(a, lo, n, out, scratch, False)
    else:
        summary_short(a, lo, n, out)


@jit
def summary_short(a, lo, n, out):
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
def unwrap_changes_in(x, lo, hi):
    # unwrap_changes' count over the indices i in [lo, hi) (i ≥ 1)
    changes = 0
    for i in range(max(lo, 1), hi):
        dd = x[i] - x[i - 1]
        changes += (not (abs(dd) < 180.0)) | (x[i] == 0.0)
    return changes


@jit
def summarise_row(row, flat, offsets, sets, workspace, out):
    # the row unwrapped (into the workspace only when that changes it), then each set. A
    # first set of one long range checks the unwrap in its own first pass (the rest of the
    # row apart), and is done again from the unwrapped row when the check finds a change.
    source = row
    scratch = workspace[2]
    done = 0
    unwrapped = False
    s = sets[0] if sets.shape[0] else -1
    if s >= 0 and offsets[s + 1] - offsets[s] == 1:
        lo, hi = flat[offsets[s], 0], flat[offsets[s], 1]
        if hi - lo > LONG:
            bad = long_summary(row, lo, hi - lo, out[0], scratch, True)
            if bad >= 0:
                bad += unwrap_changes_in(row, 1, lo) + unwrap_changes_in(row, hi, row.shape[0])
                done = 1
                if bad > 0:
                    done = 0
                    unwrap_into(row, workspace[0])
                    source = workspace[0]
                    unwrapped = True
    if done == 0 and not unwrapped and unwrap_changes(row):
        unwrap_into(row, workspace[0])
        source = workspace[0]
    for j in range(done, sets.shape[0]):
        s = sets[j]
        if s < 0:
            out[j, :] = np.nan
            continue
        first, last = offsets[s], offsets[s + 1]
        if last - first == 1:
            lo, hi = flat[first, 0], flat[first, 1]
            summary(source, lo, hi - lo, out[j], scratch)
            continue
        at = 0
        gathered = workspace[1]
        for r in range(first, last):
            for m in range(flat[r, 0], flat[r, 1]):
                gathered[at] = source[m]
                at += 1
        summary(gathered, 0, at, out[j], scratch)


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


@jit
def error_stats_blocks(values, truth, error, out, first, last):
    # RMSE, max |error| and mean error of each row against the truth, the error
    # wrapped_difference(row, truth): each of numpy's pairwise blocks of the error computed
    # into a block of scratch and summed (and squared and summed) there, one pass over the row
    n = values.shape[1]
    block = error[:128]
    for i in range(first, last):
        row = values[i]
        largest = 0.0
        nan = False
        if n < 8:  # below 8 values the lanes do not apply: error_stats, as always
            error_stats(values, truth, error, out, i, i + 1)
            continue
        squares, sums = walker(n), walker(n)
        while True:
            s, z = walk_next(squares)
            if z == 0:
                break
            walk_next(sums)
            estimate, true = row[s : s + z], truth[s : s + z]  # indexed from 0: no wraparound
            for m in range(z):
                e = mod_360((estimate[m] - true[m]) + 180.0) - 180.0
                block[m] = e
                size = abs(e)
                if size > largest:
                    largest = size
                if e != e:
                    nan = True
            walk_push(squares, lanes.block_square_sum(block, 0, z, 0.0))
            walk_push(sums, lanes.block_sum(block, 0, z))
        walk_next(sums)  # its last joins
        out[i, 0] = math.sqrt(walk_total(squares) / n)
        out[i, 1] = np.nan if nan else largest
        out[i, 2] = walk_total(sums) / n
