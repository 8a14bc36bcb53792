"""The compiled sweep's fast rows, blocks and threads change no bit of any output."""

import numpy as np
import pytest

from tiltlog import kalman
from tiltlog.errors import ConfigError
from tiltlog.kalman import KalmanConfig, board_replica, kalman_filter, kalman_reference

FIELDS = ("angle", "bias", "gain", "final_bias", "final_p00")


def configs(count=37):
    """An uneven count (not a multiple of the 8-configuration split) of different filters."""
    grid = np.geomspace(0.1, 10.0, count)
    return [KalmanConfig(q_angle=0.002 * g, q_bias=0.003 / g, r_measure=0.03 * g) for g in grid]


def recordings():
    """Inputs that take every path of the compiled loop, and switch between them often."""
    rng = np.random.default_rng(11)
    n = 1500
    dt = 0.01 + rng.uniform(-2e-4, 2e-4, n)
    tilt = 20.0 * np.sin(np.linspace(0, 12, n)) + rng.normal(0, 0.3, n)  # never wraps
    walk = (np.cumsum(rng.normal(0, 4, n)) + 180) % 360 - 180  # passes ±180° often
    upside_down = (180.0 + rng.normal(0, 0.5, n) + 180) % 360 - 180  # on the seam all along
    out_of_range = tilt.copy()
    out_of_range[0] = 1000.0  # a first angle turns away: folded back one turn a step
    steps = dt.copy()
    steps[700] = 5.0  # one step of more than a turn at 300 °/s
    return {
        "tilt": (tilt, rng.normal(0, 5, n), dt),
        "wheel": (walk, rng.normal(0, 400, n), dt),
        "upside down": (upside_down, rng.normal(0, 1, n), dt),
        "first angle out of range": (out_of_range, rng.normal(0, 5, n), dt),
        "long step": (tilt, np.full(n, 300.0), steps),
    }


def same(a, b):
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None and y is None) or (x.dtype == y.dtype and np.array_equal(x, y)), field


@pytest.mark.parametrize("name", list(recordings()))
@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize(
    "options",
    [
        {},
        {"unwrap_output": True},
        {"keep_history": True},
        {"wrap_innovation": False},
    ],
    ids=["wrapped", "unwrapped", "history", "no wrap"],
)
def test_any_thread_count_and_block_size_is_the_scalar_filter_bit_for_bit(
    name, precision, options, monkeypatch
):
    acc, rate, dt = recordings()[name]
    sweep = configs()
    scalar = kalman_filter(acc, rate, dt, sweep, precision=precision, backend="python",
                           **options)  # fmt: skip
    for threads in (1, 2, 3):
        run = kalman_filter(acc, rate, dt, sweep, precision=precision, backend="numba",
                            threads=threads, **options)  # fmt: skip
        same(run, scalar)
    monkeypatch.setattr(kalman, "_BLOCK", 8)  # several blocks a thread, and a short last one
    run = kalman_filter(acc, rate, dt, sweep, precision=precision, backend="numba", threads=2,
                        **options)  # fmt: skip
    same(run, scalar)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_threaded_sweep_equals_kalman_reference(precision):
    acc, rate, dt = recordings()["wheel"]
    sweep = configs(19)
    run = kalman_filter(acc, rate, dt, sweep, precision=precision, unwrap_output=True,
                        keep_bias=True, backend="numba", threads=2)  # fmt: skip
    for row, config in enumerate(sweep):
        angle, bias = kalman_reference(acc, rate, dt, config, precision=precision)
        np.testing.assert_array_equal(run.angle[row], angle)
        np.testing.assert_array_equal(run.bias[row], np.array(bias, dtype=run.bias.dtype))


def test_board_replica_is_unchanged_by_the_fast_rows():
    for acc, rate, dt in recordings().values():
        config = KalmanConfig(q_angle=0.004, r_measure=0.02)
        for precision in ("float32", "float64"):
            fast = board_replica(acc, rate, dt, config, precision=precision, backend="numba")
            slow = board_replica(acc, rate, dt, config, precision=precision, backend="python")
            np.testing.assert_array_equal(fast, slow)


@pytest.mark.parametrize("backend", ["numba", "numpy", "python"])
def test_keep_bias_keeps_the_bias_alone(backend):
    acc, rate, dt = recordings()["wheel"]
    sweep = configs(5)
    both = kalman_filter(acc, rate, dt, sweep, keep_history=True, backend=backend)
    bias_only = kalman_filter(acc, rate, dt, sweep, keep_bias=True, backend=backend)
    assert bias_only.gain is None
    np.testing.assert_array_equal(bias_only.bias, both.bias)
    np.testing.assert_array_equal(bias_only.angle, both.angle)
    assert np.all(both.bias[:, 0] == 0) and np.all(both.gain[:, 0] == 0)


@pytest.mark.parametrize("backend", ["numba", "numpy", "python"])
def test_reused_buffers_are_written_whole_and_returned_as_views(backend):
    acc, rate, dt = recordings()["wheel"]
    sweep = configs(9)
    n = len(acc)
    angles, biases = np.full((n, 9), np.nan), np.full((n, 9), np.nan)
    fresh = kalman_filter(acc, rate, dt, sweep, keep_bias=True, backend=backend)
    for _ in range(2):  # the second call overwrites the first's values, every one
        run = kalman_filter(acc, rate, dt, sweep, out=angles, bias_out=biases, backend=backend)
        assert np.shares_memory(run.angle, angles) and np.shares_memory(run.bias, biases)
        np.testing.assert_array_equal(run.angle, fresh.angle)
        np.testing.assert_array_equal(run.bias, fresh.bias)
    with pytest.raises(ConfigError, match="bias output buffer must be"):
        kalman_filter(acc, rate, dt, sweep, bias_out=np.empty((n, 9), dtype=np.float32))
    with pytest.raises(ConfigError, match="output buffer must be"):
        kalman_filter(acc, rate, dt, sweep, out=np.empty((n, 18))[:, ::2])  # neither layout


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_a_bad_thread_count_is_a_config_error(threads):
    with pytest.raises(ConfigError, match="thread count"):
        kalman_filter(np.zeros(3), np.zeros(3), 0.01, threads=threads)


@pytest.mark.parametrize("n_cfg", [1, 7, 8, 9, 37, 100, 600])
@pytest.mark.parametrize("threads", [1, 2, 3, 64])
def test_config_blocks_cover_every_configuration_once_in_whole_lines(n_cfg, threads):
    groups = kalman._config_blocks(n_cfg, threads)
    assert 1 <= len(groups) <= threads
    blocks = [block for group in groups for block in group]
    assert [lo for lo, _ in blocks] == [0] + [hi for _, hi in blocks[:-1]]  # in order, no gap
    assert blocks[-1][1] == n_cfg
    assert all(0 < hi - lo <= kalman._BLOCK for lo, hi in blocks)
    assert all(group[0][0] % kalman._ALIGN == 0 for group in groups)  # threads split on lines


def test_threads_default_to_every_core_only_for_large_work():
    cores = kalman.usable_cores()
    assert kalman._thread_count(None, kalman.PARALLEL_WORK - 1, 100) == 1
    assert kalman._thread_count(None, kalman.PARALLEL_WORK, 100) == min(cores, 13)
    assert kalman._thread_count(None, kalman.PARALLEL_WORK, 1) == 1  # one configuration
    assert kalman._thread_count(4, 10, 100) == 4  # as asked, even for small work


# Configuration-major outputs: rows (configuration, sample), C-contiguous, as the replay keeps
# them; a call fills the span [lo, hi) of every row through out=rows.T[lo:hi].
SPANS = [(0, 1500), (0, 700), (300, 1500), (611, 612)]
OPTIONS = [
    {},
    {"unwrap_output": True},
    {"keep_history": True},
    {"keep_bias": True},
    {"wrap_innovation": False},
]
OPTION_IDS = ["wrapped", "unwrapped", "history", "bias", "no wrap"]


@pytest.mark.parametrize("name", list(recordings()))
@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("options", OPTIONS, ids=OPTION_IDS)
@pytest.mark.parametrize("count", [1, 5, 37])
def test_config_major_out_is_the_c_order_path_bit_for_bit(name, precision, options, count):
    acc, rate, dt = recordings()[name]
    sweep = configs(count)
    n = len(acc)
    state = np.float32 if precision == "float32" else np.float64
    keeps_bias = options.get("keep_bias") or options.get("keep_history")
    for lo, hi in SPANS:
        span = (acc[lo:hi], rate[lo:hi], dt[lo:hi])
        c_order = kalman_filter(*span, sweep, precision=precision, backend="numba", **options)
        for threads in (1, 2):
            rows = np.full((count, n + 3), np.nan)  # a longer buffer: columns are strided
            bias_rows = np.full((count, n + 3), np.nan, dtype=state)
            extra = {"bias_out": bias_rows.T[lo:hi]} if keeps_bias else {}
            run = kalman_filter(*span, sweep, precision=precision, backend="numba",
                                threads=threads, out=rows.T[lo:hi], **extra,
                                **options)  # fmt: skip
            same(run, c_order)
            assert np.shares_memory(run.angle, rows) and run.angle.strides[-1] == 8
            np.testing.assert_array_equal(rows[:, lo:hi], c_order.angle)
            assert np.isnan(rows[:, :lo]).all() and np.isnan(rows[:, hi:]).all()  # only the span
            if keeps_bias:
                assert np.shares_memory(run.bias, bias_rows)
                np.testing.assert_array_equal(bias_rows[:, lo:hi], c_order.bias)
                assert np.isnan(bias_rows[:, hi:]).all()


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("unwrap", [False, True])
def test_config_major_out_equals_kalman_reference(precision, unwrap, monkeypatch):
    acc, rate, dt = recordings()["wheel"]
    sweep = configs(19)
    lo, hi = 200, 1400
    rows = np.zeros((19, len(acc)))
    bias_rows = np.zeros((19, len(acc)), dtype=np.float32 if precision == "float32" else None)
    monkeypatch.setattr(kalman, "_COLUMN_ROWS_MAX", 64)  # several tiles, a short last one
    kalman_filter(acc[lo:hi], rate[lo:hi], dt[lo:hi], sweep, precision=precision,
                  unwrap_output=unwrap, out=rows.T[lo:hi], bias_out=bias_rows.T[lo:hi],
                  backend="numba", threads=2)  # fmt: skip
    for row, config in enumerate(sweep):
        angle, bias = kalman_reference(acc[lo:hi], rate[lo:hi], dt[lo:hi], config,
                                       precision=precision)  # fmt: skip
        expected = np.array(angle) if unwrap else kalman._fold(np.array(angle))
        np.testing.assert_array_equal(rows[row, lo:hi], expected)
        np.testing.assert_array_equal(bias_rows[row, lo:hi], np.array(bias, dtype=bias_rows.dtype))


@pytest.mark.parametrize("backend", ["numpy", "python"])
def test_config_major_out_works_on_every_backend(backend):
    acc, rate, dt = recordings()["wheel"]
    sweep = configs(6)
    rows, bias_rows = np.zeros((6, 1600)), np.zeros((6, 1600))
    run = kalman_filter(acc, rate, dt, sweep, out=rows.T[50:1550], bias_out=bias_rows.T[50:1550],
                        backend=backend)  # fmt: skip
    fresh = kalman_filter(acc, rate, dt, sweep, keep_bias=True, backend="numba")
    np.testing.assert_array_equal(rows[:, 50:1550], fresh.angle)
    np.testing.assert_array_equal(bias_rows[:, 50:1550], fresh.bias)
    assert np.shares_memory(run.angle, rows)


def test_config_major_bias_alone_makes_the_angles_config_major_too():
    acc, rate, dt = recordings()["tilt"]
    bias_rows = np.zeros((9, len(acc)))
    run = kalman_filter(acc, rate, dt, configs(9), bias_out=bias_rows.T, backend="numba")
    assert run.angle.flags.c_contiguous and np.shares_memory(run.bias, bias_rows)
    np.testing.assert_array_equal(run.bias, kalman_filter(acc, rate, dt, configs(9),
                                                          keep_bias=True).bias)  # fmt: skip


def test_other_layouts_are_one_sentence_config_errors():
    acc, rate, dt = recordings()["tilt"]
    n, sweep = len(acc), configs(9)
    bad = {
        "every other column": np.empty((n, 18))[:, ::2],
        "every other sample": np.empty((9, 2 * n)).T[::2],
        "reversed": np.empty((n, 9))[::-1],
        "overlapping columns": np.lib.stride_tricks.as_strided(np.empty(n + 80), (n, 9), (8, 80)),
    }
    for name, buffer in bad.items():
        with pytest.raises(ConfigError, match="output buffer must be a writeable") as err:
            kalman_filter(acc, rate, dt, sweep, out=buffer)
        assert str(err.value).count(". ") == 0, name
    with pytest.raises(ConfigError, match="bias_out alike"):  # mixed layouts
        kalman_filter(acc, rate, dt, sweep, out=np.empty((9, n)).T, bias_out=np.empty((n, 9)))
    with pytest.raises(ConfigError, match="bias output buffer"):
        kalman_filter(acc, rate, dt, sweep, out=np.empty((n, 9)), bias_out=np.empty((9, n)).T)


@pytest.mark.parametrize("output", [kalman._WRAPPED, kalman._UNWRAPPED, kalman._STATE])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_one_configuration_loop_is_the_block_loop_bit_for_bit(output, precision, monkeypatch):
    """One configuration runs its own loop (_make_single_loop); the block loop (forced) and the
    scalar filter give the same bits, on every recording and in every output."""
    select = kalman._select_loop
    config = KalmanConfig(q_angle=0.004, r_measure=0.02)
    options = {"precision": precision, "output": output, "wrap_innovation": True,
               "keep_bias": True, "keep_gain": True, "backend": "numba", "out": None,
               "bias_out": None, "threads": 1}  # fmt: skip
    for acc, rate, dt in recordings().values():
        args = (acc, rate, dt, (config,))
        single = kalman._run(*args, **options)
        assert (output, True, True, "single") in kalman._compiled_loops
        scalar = kalman._run(*args, **{**options, "backend": "python"})
        with monkeypatch.context() as patch:
            patch.setattr(kalman, "_select_loop", lambda *a, **k: select(*a, **{**k, "n_cfg": 2}))
            block = kalman._run(*args, **options)
        same(single, block)
        same(single, scalar)


# The settled rows (kalman._steady_row): at constant dt every configuration's covariance
# reaches a fixed point (here by ~13,000 samples), and from then on rows skip the covariance
# and gain lines. These recordings settle, are unsettled by a change of dt, and pass ±180°
# while settled (exact rows from the settled state).
SETTLE = 16_000


def settling():
    rng = np.random.default_rng(5)
    n = SETTLE + 6000
    dt = np.full(n, 0.01)
    tilt = 20.0 * np.sin(np.linspace(0, 40, n)) + rng.normal(0, 0.3, n)
    wheel = tilt.copy()
    wheel[SETTLE : SETTLE + 2000] = (np.linspace(0, 1440, 2000) + 180) % 360 - 180
    changed = dt.copy()
    changed[SETTLE + 3000 :] = 0.02  # unsettles it: the covariance moves again
    return {
        "settled": (tilt, rng.normal(0, 5, n), dt),
        "settled wheel": (wheel, rng.normal(0, 5, n), dt),
        "settled then dt changes": (tilt, rng.normal(0, 5, n), changed),
    }


def test_the_settling_recordings_do_settle():
    """Their covariance is a fixed point before SETTLE (so the settled rows run there)."""
    acc, rate, dt = settling()["settled"]
    sweep = configs()
    for precision in ("float64", "float32"):
        a = kalman_filter(acc[:SETTLE], rate[:SETTLE], dt[:SETTLE], sweep, backend="numpy",
                          precision=precision)  # fmt: skip
        b = kalman_filter(acc[: SETTLE + 1], rate[: SETTLE + 1], dt[: SETTLE + 1], sweep,
                          backend="numpy", precision=precision)  # fmt: skip
        np.testing.assert_array_equal(a.final_p00, b.final_p00)


@pytest.mark.parametrize("name", list(settling()))
@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("options", OPTIONS, ids=OPTION_IDS)
def test_settled_rows_are_the_numpy_path_bit_for_bit(name, precision, options):
    acc, rate, dt = settling()[name]
    sweep = configs()
    n = len(acc)
    state = np.float32 if precision == "float32" else np.float64
    reference = kalman_filter(acc, rate, dt, sweep, precision=precision, backend="numpy",
                              **options)  # fmt: skip
    for threads in (1, 2):
        run = kalman_filter(acc, rate, dt, sweep, precision=precision, backend="numba",
                            threads=threads, **options)  # fmt: skip
        same(run, reference)
    keeps_bias = options.get("keep_bias") or options.get("keep_history")
    rows, bias_rows = np.empty((len(sweep), n)), np.empty((len(sweep), n), dtype=state)
    extra = {"bias_out": bias_rows.T} if keeps_bias else {}
    run = kalman_filter(acc, rate, dt, sweep, precision=precision, backend="numba", threads=1,
                        out=rows.T, **extra, **options)  # fmt: skip
    same(run, reference)


def test_settled_rows_equal_kalman_reference():
    acc, rate, dt = settling()["settled wheel"]
    sweep = configs(5)
    run = kalman_filter(acc, rate, dt, sweep, unwrap_output=True, keep_bias=True,
                        backend="numba", threads=1)  # fmt: skip
    for row, config in enumerate(sweep):
        angle, bias = kalman_reference(acc, rate, dt, config)
        np.testing.assert_array_equal(run.angle[row], angle)
        np.testing.assert_array_equal(run.bias[row], bias)
