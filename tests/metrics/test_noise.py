"""Noise figures of one series and of a block's rows, bit for bit those of the original
single-series code (tests/metrics/baseline.py), and the start-up windows they count."""

import numpy as np
import pytest

from tests.metrics import baseline
from tests.metrics.same import same
from tiltlog.errors import DataError
from tiltlog.kalman import KalmanConfig
from tiltlog.metrics import noise
from tiltlog.metrics.noise import (
    Window,
    kalman_convergence,
    noise_stats,
    noise_stats_rows,
    settled_mask,
    settled_window,
    settled_windows,
)


def filter_like(rng, k, n):
    """Series like a filter's output: a slow wander, noise, and now and then a spike."""
    wander = np.cumsum(rng.normal(0, 0.01, (k, n)), axis=1)
    values = 10.0 + wander + rng.normal(0, 0.2, (k, n))
    spikes = rng.random((k, n)) < 0.002
    return values + np.where(spikes, rng.choice([-5.0, 5.0], (k, n)), 0.0)


@pytest.mark.parametrize("n", [6, 9, 13, 130, 3000, 70_001])
def test_rows_are_the_single_series_figures(backend, n):
    rng = np.random.default_rng(n)
    rows = filter_like(rng, 3, n)
    rows[2] = np.mod(rows[2] * 20 + 170 + 180, 360) - 180  # a hold near ±180 that wraps
    masks = [None, np.arange(n) >= n // 3, (np.arange(n) % 5) != 0]
    expected = [baseline.noise_stats(row, scored=mask) for row, mask in zip(rows, masks)]
    assert same(noise_stats_rows(rows, masks), expected)
    windows = [None, Window(n, ((0, n // 3),)), Window.from_mask(masks[2])]
    assert same(noise_stats_rows(rows, windows), expected)
    for row, mask, window, stats in zip(rows, masks, windows, expected):
        assert same(noise_stats(row, scored=mask), stats)
        assert same(noise_stats(row, scored=window), stats)
    assert same(noise_stats(rows[0], start_index=2), baseline.noise_stats(rows[0], start_index=2))


def test_edge_series_are_the_single_series_figures(backend):
    rng = np.random.default_rng(7)
    cases = [
        np.full(50, 7.5),  # constant: no spread, no outliers
        np.round(rng.normal(0, 1, 400)),  # ties
        np.array([1.0, 1.0, 1.0, 100.0, 1.0, 1.0]),  # one outlier in a short series
        np.mod(np.linspace(0, 1500, 600) + 180, 360) - 180,  # turning through ±180
    ]
    for values in cases:
        assert same(noise_stats(values), baseline.noise_stats(values))
    with_nan = rng.normal(0, 1, 100)
    with_nan[40] = np.nan
    with np.errstate(invalid="ignore"), pytest.warns(RuntimeWarning):
        expected = baseline.noise_stats(with_nan)
    with np.errstate(invalid="ignore"):
        assert same(noise_stats(with_nan), expected)


def test_too_few_samples_is_the_same_error():
    with pytest.raises(DataError, match="at least 4 samples after the start index, but only 3"):
        noise_stats(np.arange(10.0), start_index=7)
    with pytest.raises(DataError, match="covers 5 samples but the series has 10"):
        noise_stats(np.arange(10.0), scored=Window(5))


def test_a_window_and_its_mask():
    window = Window(10, ((0, 3), (6, 8)))
    assert window.mask().tolist() == [False] * 3 + [True] * 3 + [False] * 2 + [True] * 2
    assert (window.first, window.count) == (3, 5)
    assert window.kept().tolist() == [[3, 6], [8, 10]]
    assert Window.from_mask(window.mask()) == window
    assert (Window.everything(4).first, Window.everything(4).count) == (0, 4)
    nothing = Window(3, ((0, 3),))
    assert (nothing.first, nothing.count) == (3, 0)


CONFIGS = [
    KalmanConfig(),
    KalmanConfig(q_angle=1e-4, q_bias=3e-3, r_measure=0.3),
    KalmanConfig(q_angle=1e-2, q_bias=1e-4, r_measure=0.003),
    KalmanConfig(q_angle=1e-5, q_bias=1e-6, r_measure=3.0),
]


@pytest.mark.parametrize("config", CONFIGS)
@pytest.mark.parametrize("n", [2, 10, 500, 20_000, 150_000])
def test_convergence_without_a_full_filter_run_is_the_same(config, n):
    for step in (0.01, 0.001):
        assert kalman_convergence(step, config, n_samples=n) == baseline.kalman_convergence(
            step, config, n_samples=n
        )
    dt = np.full(n, 0.01)
    assert kalman_convergence(dt, config) == baseline.kalman_convergence(dt, config)


def test_convergence_over_a_jittery_dt_is_the_filters():
    rng = np.random.default_rng(3)
    dt = 0.01 + rng.uniform(-2e-4, 2e-4, 3000)
    for config in CONFIGS:
        assert kalman_convergence(dt, config) == baseline.kalman_convergence(dt, config)


def test_settled_window_is_the_settled_mask():
    rng = np.random.default_rng(4)
    dt = 0.001 + rng.uniform(-1e-5, 1e-5, 60_000)
    starts = [0, 20_000, 20_001, 45_000]
    configs = [CONFIGS[1], None, CONFIGS[0], CONFIGS[3]]
    window = settled_window(dt, starts, configs)
    expected = baseline.settled_mask(dt, starts, configs)
    assert np.array_equal(window.mask(), expected)
    assert np.array_equal(settled_mask(dt, starts, configs), expected)
    assert window.first == int(np.argmax(expected)) and window.count == int(expected.sum())


def python_convergence(monkeypatch, step, config, n):
    """kalman_convergence's index with its plain-Python loops, whatever numba has loaded."""
    with monkeypatch.context() as patch:
        patch.setattr(noise, "_steady_gain_fn", lambda: noise._steady_gain)
        patch.setattr(noise, "_gain_walk", lambda: noise._gain_walk_py)
        return kalman_convergence(step, config, n_samples=n).index


def random_configs(rng, count):
    """Configurations over many decades, as a sweep's grid may reach."""
    values = 10.0 ** rng.uniform([-6, -7, -4], [0, 0, 1], (count, 3))
    return [KalmanConfig(q_angle=a, q_bias=b, r_measure=c) for a, b, c in values.tolist()]


EDGE_CONFIGS = [
    KalmanConfig(q_angle=1e-9, q_bias=1e-9, r_measure=100.0),  # steady gain: 100 000 steps
    KalmanConfig(q_angle=1e3, q_bias=1e3, r_measure=1e-6),  # settles at once
    KalmanConfig(q_angle=0.03000000000000001),  # a log grid's default, a config of its own
]


@pytest.mark.parametrize(
    "step, n",
    [*((s, n) for s in (0.001, 0.01, 0.0049, 0.5) for n in (2, 3, 40, 5000, 60_000)),
     (1e-6, 40)],  # (a gain that settles in no step budget: the steady loop's cap)
)  # fmt: skip
def test_the_compiled_batch_is_the_python_convergence(monkeypatch, step, n):
    """The convergence index of each configuration, bit for bit kalman_convergence's
    plain-Python loops: a short recording (n = 2, 3, 40: the gain never repeats), gains that
    never come within the tolerance, a fixed point reached at once."""
    pytest.importorskip("numba")
    configs = [*random_configs(np.random.default_rng(int(step * 1e6) + n), 6), *EDGE_CONFIGS]
    got = noise._batch_indices(noise._compiled_batch(), step, configs, n)
    assert got == [python_convergence(monkeypatch, step, c, n) for c in configs]


def test_settled_windows_are_each_configurations_settled_window(monkeypatch):
    rng = np.random.default_rng(6)
    dt = 0.001 + rng.uniform(-1e-5, 1e-5, 30_000)
    starts = [0, 12_000, 12_001, 20_000]
    configs = [*random_configs(rng, noise.COMPILE_FROM + 4), *CONFIGS]  # compiled: a sweep
    noise._INDICES.clear()
    windows = settled_windows(dt, starts, configs)
    noise._INDICES.clear()
    with monkeypatch.context() as patch:  # one at a time, in Python
        patch.setattr(noise, "COMPILE_FROM", 10**9)
        patch.setattr(noise, "_compiled_batch", lambda: None)
        expected = [settled_window(dt, starts, [c] * len(starts)) for c in configs]
    assert windows == expected
    assert np.array_equal(windows[-4].mask(), baseline.settled_mask(dt, starts, [CONFIGS[0]] * 4))


def test_a_gain_that_repeats_away_from_the_steady_gain_is_the_python_convergence(monkeypatch):
    """The steady loop stops at its cap before it converges, the filter's gain reaches its
    fixed point later (1.23 M steps), more than 1 % away: the gain never settles."""
    pytest.importorskip("numba")
    step, n = 1.343771402710122e-05, 1_300_000
    config = KalmanConfig(q_angle=0.018484386011927947, q_bias=0.012054601232843557,
                          r_measure=31.03484721522613)  # fmt: skip
    k0, _ = noise._steady_gain(step, config.q_angle * step, config.q_bias * step, 31.03484721522613)
    last, fixed = noise._gain_walk()(step, config.q_angle, config.q_bias, config.r_measure, n,
                                     0.01 * k0, k0)  # fmt: skip
    assert fixed == fixed and abs(fixed - k0) > 0.01 * k0  # the case this test is about
    got = noise._batch_indices(noise._compiled_batch(), step, [config], n)
    assert got == [python_convergence(monkeypatch, step, config, n)] == [n]
