"""The compiled kernels against numpy's own algorithms, bit for bit."""

import numpy as np
import pytest

from tests.metrics.same import same
from tiltlog.metrics import kernels

SIZES = [*range(0, 301), *(2**k + d for k in range(8, 18) for d in (-9, -8, -1, 0, 1, 7, 8, 9))]


def test_the_pairwise_sum_is_numpys_on_every_size():
    rng = np.random.default_rng(0)
    plain = kernels._compiled()["plain_sum"]
    for n in SIZES:
        a = rng.standard_normal(n) * 10 ** rng.uniform(-3, 3) + rng.uniform(-100, 100)
        assert same(plain(a, 0, n), float(np.sum(a))), n
        if n:
            assert same(
                plain(a[1:], 0, n - 1),
                float(np.sum(a[1:])),
            )
    assert same(plain(np.array([-0.0] * 9), 0, 9), float(np.sum([-0.0] * 9)))


def series_of_every_kind(rng, n):
    return [
        rng.normal(0, 1, n) * 10 ** rng.uniform(-2, 2),  # noise
        np.round(rng.normal(0, 2, n)),  # ties everywhere
        np.full(n, 3.25),  # constant
        np.mod(170 + np.cumsum(rng.normal(0, 30, n)) + 180, 360) - 180,  # through ±180
        np.where(rng.random(n) < 0.01, 50.0, rng.normal(0, 0.2, n)),  # spikes
    ]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 9, 100, 129, 2047, 2049, 5000, 70000, 200_001])
def test_summaries_are_numpys_on_random_and_edge_series(n):
    rng = np.random.default_rng(n)
    rows = np.array(series_of_every_kind(rng, n))
    sets = [np.array([[0, n]]), np.array([[n // 3, n]]), np.array([[0, n // 4], [n // 2, n]])]
    row_sets = np.array([[0, 1, 2]] * len(rows))
    expected = kernels.summaries(rows, sets, row_sets, backend="numpy")
    assert same(kernels.summaries(rows, sets, row_sets, backend="numba"), expected)


def test_summaries_with_nan_and_zeros_are_numpys():
    rng = np.random.default_rng(1)
    rows = rng.normal(0, 1, (4, 300))
    rows[0, 17] = np.nan
    rows[1, :] = 0.0
    rows[1, ::3] = -0.0
    rows[2, 0] = np.inf
    rows[3, 50:] = -0.0
    sets = [np.array([[0, 300]]), np.array([[1, 300]])]
    row_sets = np.array([[0, 1]] * 4)
    with np.errstate(invalid="ignore"):
        expected = kernels.summaries(rows, sets, row_sets, backend="numpy")
    assert same(kernels.summaries(rows, sets, row_sets, backend="numba"), expected)


def test_unwrap_and_wrapped_errors_are_numpys():
    rng = np.random.default_rng(2)
    n = 5000
    rows = np.array(series_of_every_kind(rng, n))
    rows[0, 10] = np.nan
    assert same(
        kernels.unwrap_rows(rows, backend="numba"), kernels.unwrap_rows(rows, backend="numpy")
    )
    truth = np.mod(np.linspace(0, 2000, n) + 180, 360) - 180
    assert same(
        kernels.wrapped_error_stats(rows, truth, backend="numba"),
        kernels.wrapped_error_stats(rows, truth, backend="numpy"),
    )


def test_ranges_of_a_mask():
    mask = np.array([0, 1, 1, 0, 0, 1, 0, 1], dtype=bool)
    assert kernels.ranges_of_mask(mask).tolist() == [[1, 3], [5, 6], [7, 8]]
    assert kernels.ranges_of_mask(np.zeros(3, bool)).shape == (0, 2)
    assert kernels.ranges_count(kernels.ranges_of_mask(mask)) == 4


def test_the_remainder_is_numpys_around_every_branch():
    a = np.array([0.0, -0.0, 1e-300, -1e-300, 359.99999999999994, 360.0, 360.00000000000006,
                  719.9999999999999, 720.0, -359.99999999999994, -360.0, -360.00000000000006,
                  1e6, -1e6, np.inf, -np.inf, np.nan, 180.0, -180.0])  # fmt: skip
    for x in a:
        assert same(float(kernels._compiled()["mod_360"](x)), float(np.mod(x, 360.0))), x


@pytest.mark.parametrize("n", [65537, 70000, 200_001, 2**21 + 3])
def test_one_long_window_is_numpys(n):
    # one set per row longer than 65536 samples (a noise window): the sampled quartile search
    rng = np.random.default_rng(n)
    rows = np.array(
        [
            *series_of_every_kind(rng, n),
            10.0
            + np.cumsum(rng.normal(0, 0.01, n))
            + rng.normal(0, 0.2, n)
            + np.where(rng.random(n) < 0.002, 5.0, 0.0),  # filter-like, spikes
            np.where(np.arange(n) == n - 7, -0.0, rng.normal(5, 1, n)),  # a -0.0 in the window
            np.where(np.arange(n) == 3, 200.0, rng.normal(5, 1, n)),  # a jump before it
            np.where(np.arange(n) == n // 2, np.nan, rng.normal(5, 1, n)),  # NaN
            np.where(np.arange(n) == n // 3, np.inf, rng.normal(5, 1, n)),  # inf
            rng.normal(0, 1, n) * 100.0,  # a range over 180° without a step of 180°
            np.r_[np.zeros(1), rng.normal(0, 1, n - 1)],  # a zero before the window only
        ]
    )
    for sets in ([np.array([[0, n]])], [np.array([[11, n]])], [np.array([[5, n - 3]])]):
        row_sets = np.zeros((len(rows), 1), np.int64)
        with np.errstate(invalid="ignore"):
            expected = kernels.summaries(rows, sets, row_sets, backend="numpy")
        assert same(kernels.summaries(rows, sets, row_sets, backend="numba"), expected)


def test_the_eight_lane_blocks_are_numpys_blocks():
    # tiltlog.metrics.lanes against compiled.leaf (numpy's pairwise block, one value at a time)
    from tiltlog.metrics import compiled

    rng = np.random.default_rng(3)
    a = rng.normal(0, 1, 400) * 10 ** rng.uniform(-3, 3, 400)
    a[[5, 77]] = -0.0
    for start in range(9):
        for size in range(8, 129):
            assert same(compiled.sum_block(a, start, size), compiled.leaf(a, start, size, 0.0, 0))
            assert same(
                compiled.square_block(a, start, size, 0.3),
                compiled.leaf(a, start, size, 0.3, 1),
            )


def long_rows(rng, n):
    """Rows for the long summary's own paths: each changes what its passes find."""
    i = np.arange(n)
    stride = n // 16384  # the sample's stride: a pattern at that period fools the sample
    noisy = rng.normal(5, 1, n)
    return [
        np.where(i == 2, 250.0, noisy),  # a jump before the first set: unwrapped after all
        np.where(i == n - 2, -250.0, noisy),  # a jump after it
        np.where(i == 1, -0.0, noisy),  # a -0.0 outside it
        np.r_[-0.0, np.zeros(n - 1)],  # zeros, -0.0 first: equal extremes
        np.where(i % stride == 0, 100.0, noisy),  # aliased with the sample
        np.where(rng.random(n) < 0.3, 60.0, noisy),  # a third of the values far out
        np.where(rng.random(n) < 0.02, np.inf, noisy),  # infinities among the outliers
        np.round(noisy * 4) / 4,  # ties at the quartiles
        np.cumsum(rng.normal(0, 0.05, n)),  # a wander: brackets far from the start's values
    ]


@pytest.mark.parametrize("n", [65537, 100_003, 300_000])
def test_a_long_first_set_checks_the_unwrap_itself_and_falls_back_when_unlucky(n):
    rng = np.random.default_rng(n)
    rows = np.array(long_rows(rng, n))
    sets = [
        np.array([[5, n - 5]]),  # long, first: the unwrap checked in its first pass
        np.array([[0, 100], [200, n - 3000]]),  # gathered (long from 100_003 on)
        np.array([[n - 1000, n]]),  # short
        np.array([[0, n]]),  # long again, not first
    ]
    row_sets = np.array([[0, 1, 2, 3]] * len(rows))
    with np.errstate(invalid="ignore"):
        expected = kernels.summaries(rows, sets, row_sets, backend="numpy")
    assert same(kernels.summaries(rows, sets, row_sets, backend="numba"), expected)
    # and each row alone, with its first set the whole row or a missing one (-1)
    for first in (3, -1):
        alone = np.array([[first, 0, 2]] * len(rows))
        with np.errstate(invalid="ignore"):
            expected = kernels.summaries(rows, sets, alone, backend="numpy")
        assert same(kernels.summaries(rows, sets, alone, backend="numba"), expected)


@pytest.mark.parametrize("kernel", ["error_stats_plain", "error_stats_blocks"])
@pytest.mark.parametrize("n", [*range(1, 20), 127, 128, 129, 1000, 4099, 70_001])
def test_wrapped_errors_are_numpys_on_every_size(n, kernel, monkeypatch):
    monkeypatch.setitem(kernels._compiled(), "error_stats", kernels._compiled()[kernel])
    rng = np.random.default_rng(n)
    truth = np.mod(np.linspace(0, 3000, n) + 180, 360) - 180
    rows = np.array([
        truth + rng.normal(0, 1, n),
        truth + 179.9 + rng.normal(0, 0.2, n),  # errors across ±180
        np.where(np.arange(n) == n // 2, np.nan, truth),  # NaN
        np.where(np.arange(n) % 3 == 0, -0.0, 0.0),  # signed zeros against the truth
        truth + 360.0 * rng.integers(-3, 4, n),  # whole turns: no error
    ]).reshape(5, n)  # fmt: skip
    with np.errstate(invalid="ignore"):
        expected = kernels.wrapped_error_stats(rows, truth, backend="numpy")
    assert same(kernels.wrapped_error_stats(rows, truth, backend="numba"), expected)
