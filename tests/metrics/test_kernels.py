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
