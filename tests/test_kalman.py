"""The Kalman filter: the library's equations, its fast paths, float32 and angle wrap."""

import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlog.errors import ConfigError, TiltlogError
from tiltlog.estimation.baselines import complementary_filter
from tiltlog.firmware import kalman as firmware_kalman
from tiltlog.kalman import (
    KalmanConfig,
    board_acc_angle,
    board_dt,
    board_gyro_rate,
    board_replica,
    kalman_filter,
    kalman_reference,
)


def tilt_recording(n=3000, seed=1, rate_hz=100.0):
    """A slow tilt with noisy accelerometer, a biased gyro and jittery device dt."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz + rng.uniform(-2e-4, 2e-4, n)
    t = np.cumsum(dt)
    truth = 20.0 * np.sin(2 * np.pi * 0.2 * t)
    rate = np.gradient(truth, t) + 0.4 + rng.normal(0, 0.2, n)
    acc = truth + rng.normal(0, 0.3, n)
    return acc, rate, dt, truth


def filterpy_run(acc, rate, dt, config):
    """The textbook filter with the matrices that reproduce the library (see kalman.py)."""
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.array([[acc[0]], [0.0]])
    kf.P = np.zeros((2, 2))
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[config.r_measure]])
    angles, biases, p00 = [acc[0]], [0.0], 0.0
    for i in range(1, len(acc)):
        step = dt[i]
        kf.predict(
            u=np.array([[rate[i]]]),
            F=np.array([[1.0, -step], [0.0, 1.0]]),
            B=np.array([[step], [0.0]]),
            Q=np.diag([config.q_angle * step, config.q_bias * step]),
        )
        kf.update(np.array([[acc[i]]]))
        angles.append(kf.x[0, 0])
        biases.append(kf.x[1, 0])
        p00 = kf.P[0, 0]
    return np.array(angles), np.array(biases), p00


@pytest.mark.parametrize("backend", ["numba", "numpy", "python"])
def test_matches_filterpy_with_equivalent_matrices(backend):
    acc, rate, dt, _ = tilt_recording()
    config = KalmanConfig(q_angle=0.002, q_bias=0.004, r_measure=0.05)
    angle, bias, p00 = filterpy_run(acc, rate, dt, config)
    run = kalman_filter(acc, rate, dt, config, keep_history=True, backend=backend)
    np.testing.assert_allclose(run.angle[0], angle, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.bias[0], bias, rtol=0, atol=1e-9)
    assert run.final_p00[0] == pytest.approx(p00, abs=1e-12)
    assert abs(run.final_bias[0] - 0.4) < 0.15  # the gyro's 0.4 °/s offset is learned


def test_default_parameters_are_the_arduino_librarys():
    assert KalmanConfig() == KalmanConfig(q_angle=0.001, q_bias=0.003, r_measure=0.03)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_fast_paths_reproduce_the_scalar_loop_bit_for_bit(precision):
    acc, rate, dt, _ = tilt_recording(n=800)
    config = KalmanConfig(q_angle=0.01, r_measure=0.1)
    angle, bias = kalman_reference(acc, rate, dt, config, precision=precision)
    for backend in ("numba", "numpy", "python"):
        run = kalman_filter(acc, rate, dt, config, precision=precision, keep_history=True,
                            backend=backend)  # fmt: skip
        assert run.backend == backend
        np.testing.assert_array_equal(run.angle[0], angle)
        np.testing.assert_array_equal(run.bias[0], bias)


def test_sweep_equals_single_runs():
    acc, rate, dt, _ = tilt_recording(n=1500)
    configs = [
        KalmanConfig(q_angle=qa, q_bias=qb, r_measure=r)
        for qa in (0.0005, 0.001, 0.01)
        for qb in (0.001, 0.003)
        for r in (0.01, 0.03, 0.3)
    ]
    for precision in ("float64", "float32"):
        sweep = kalman_filter(acc, rate, dt, configs, precision=precision, keep_history=True)
        assert sweep.angle.shape == (len(configs), len(acc))
        for row, config in enumerate(configs):
            single = kalman_filter(acc, rate, dt, config, precision=precision, keep_history=True)
            np.testing.assert_array_equal(sweep.angle[row], single.angle[0])
            np.testing.assert_array_equal(sweep.gain[row], single.gain[0])
        # different parameters really give different answers
        assert np.ptp(sweep.angle[:, -1]) > 1e-3


def test_float32_differs_from_float64_by_a_small_documented_amount():
    # Two minutes at 100 Hz, the study's long experiment.
    acc, rate, dt, _ = tilt_recording(n=12000, seed=4)
    f64 = kalman_filter(acc, rate, dt).angle[0]
    f32 = kalman_filter(acc, rate, dt, precision="float32").angle[0]
    board_values = board_replica(acc, rate, dt, KalmanConfig(), precision="float32")
    assert board_values.dtype == np.float32  # the state itself, exactly the board's values
    np.testing.assert_array_equal(f32, board_values)  # in range: the wrapped output is the state
    difference = np.abs(f64 - f32)
    assert 0 < difference.max() < 2e-3  # degrees: float32 rounding, far below the 0.06° noise
    assert np.sqrt(np.mean(difference**2)) < 5e-4


def firmware_filter_run(acc, rate, dt, config, f=np.float32):
    """The board's own Kalman class (firmware/kalman.py) fed numpy float32 scalars, so each of
    its operations rounds to float32 exactly as MicroPython's float32 does on the RP2040 (or,
    with f=float, as the simulator's CPython runs it)."""
    board = firmware_kalman.Kalman(f(config.q_angle), f(config.q_bias), f(config.r_measure))
    board.reset(f(acc[0]))
    angles = [board.angle]
    for i in range(1, len(acc)):
        angles.append(board.update(f(acc[i]), f(rate[i]), f(dt[i])))
    assert all(type(value) is f for value in angles)  # nothing widened to float64
    return np.array(angles, dtype=np.float32 if f is np.float32 else np.float64)


@pytest.mark.parametrize("backend", ["numba", "numpy", "python"])
def test_float32_mode_is_the_firmware_filter_bit_for_bit(backend):
    acc, rate, dt, _ = tilt_recording(n=3000, seed=9)
    wheel_acc, wheel_rate, wheel_dt, truth = rotating_wheel(n=3000, rate_dps=-230.0)
    config = KalmanConfig(q_angle=0.002, q_bias=0.004, r_measure=0.05)
    for a, r, d in ((acc, rate, dt), (wheel_acc, wheel_rate + 0.3, wheel_dt)):
        board = firmware_filter_run(a, r, d, config)
        host = board_replica(a, r, d, config, precision="float32", backend=backend)
        assert host.dtype == np.float32
        np.testing.assert_array_equal(host, board)
        wrapped = kalman_filter(a, r, d, config, precision="float32", backend=backend).angle[0]
        np.testing.assert_array_equal(wrapped[1:], board[1:])  # the state is in range: as is
    # The wheel went round many times, and the board's state stayed within one turn.
    assert np.all((board >= -180.0) & (board < 180.0)) and np.ptp(truth) > 3 * 360.0
    # The continuous output is that state plus whole turns, and follows the wheel.
    unwrapped = kalman_filter(a, r, d, config, precision="float32", unwrap_output=True,
                              backend=backend).angle[0]  # fmt: skip
    assert unwrapped.dtype == np.float64
    turns = (unwrapped - board) / 360.0
    np.testing.assert_array_equal(turns, np.round(turns))
    error = np.abs(unwrapped - truth)  # the gyro's 0.3 °/s offset is learned in a few seconds
    assert np.all(np.diff(unwrapped) < 0) and error.max() < 0.2 and error[-1000:].max() < 1e-3


def test_board_replica_in_float64_is_the_firmware_on_cpython_as_its_frame_packs_it():
    # The simulator runs firmware/kalman.py on CPython (float64) and sends struct "<f".
    acc, rate, dt, _ = rotating_wheel(n=2000, rate_dps=310.0)
    rate = rate - 0.7
    config = KalmanConfig(q_angle=0.004, q_bias=0.002, r_measure=0.02)
    board = firmware_kalman.Kalman(config.q_angle, config.q_bias, config.r_measure)
    board.reset(float(acc[0]))
    sent = [board.angle] + [board.update(float(acc[i]), float(rate[i]), float(dt[i]))
                            for i in range(1, len(acc))]  # fmt: skip
    frames = np.frombuffer(struct.pack(f"<{len(sent)}f", *sent), dtype="<f4")
    for backend in ("numba", "numpy", "python"):
        replica = board_replica(acc, rate, dt, config, precision="float64", backend=backend)
        np.testing.assert_array_equal(replica, frames)
    assert max(sent) >= 179.0 and min(sent) < -179.0  # it folded many times


def test_board_inputs_round_like_the_board():
    a_num = np.array([0, 8192, -16384, 100], dtype=np.int16)
    a_den = np.array([16384, 8192, 0, -16384], dtype=np.int16)
    angle = board_acc_angle(a_num, a_den)
    assert angle.dtype == np.float32
    np.testing.assert_allclose(angle, [0.0, 45.0, -90.0, 179.650_33], atol=1e-4)
    rate = board_gyro_rate(np.array([131, -131, 0]), bias_counts=0.5, lsb_per_dps=131.0, sign=-1)
    assert rate.dtype == np.float32
    expected = (np.float32(-1) * (np.float32([131, -131, 0]) - np.float32(0.5))) / np.float32(131)
    np.testing.assert_array_equal(rate, expected)
    assert board_dt(np.array([10_000, 9_987])).tolist() == pytest.approx([0.01, 0.009987])


def rotating_wheel(n=2000, rate_dps=90.0, dt=0.01):
    t = np.arange(n) * dt
    truth_unwrapped = -170.0 + rate_dps * t  # passes +180 about every 4 s
    acc = np.mod(truth_unwrapped + 180.0, 360.0) - 180.0
    return acc, np.full(n, rate_dps), np.full(n, dt), truth_unwrapped


def test_rotation_through_180_gives_no_glitch():
    acc, rate, dt, truth = rotating_wheel()
    wrapped = kalman_filter(acc, rate, dt).angle[0]
    assert np.all((wrapped >= -180.0) & (wrapped < 180.0))
    error = np.mod(wrapped - truth + 180.0, 360.0) - 180.0
    assert np.abs(error).max() < 1e-6
    unwrapped = kalman_filter(acc, rate, dt, unwrap_output=True).angle[0]
    np.testing.assert_allclose(unwrapped, truth, atol=1e-6)
    assert np.all(np.diff(unwrapped) > 0)


def test_without_innovation_wrap_the_library_glitches_at_180():
    acc, rate, dt, truth = rotating_wheel()
    raw = kalman_filter(acc, rate, dt, wrap_innovation=False).angle[0]
    error = np.mod(raw - truth + 180.0, 360.0) - 180.0
    assert np.abs(error).max() > 10.0


def test_unwrapped_output_matches_between_backends_and_precisions():
    acc, rate, dt, truth = rotating_wheel(n=600, rate_dps=-250.0)
    a = kalman_filter(acc, rate, dt, unwrap_output=True, backend="numba").angle
    b = kalman_filter(acc, rate, dt, unwrap_output=True, backend="numpy").angle
    np.testing.assert_array_equal(a, b)
    c = kalman_filter(acc, rate, dt, unwrap_output=True, precision="float32").angle
    np.testing.assert_allclose(c[0], truth, atol=1e-3)


@pytest.mark.parametrize("field", ["q_angle", "q_bias", "r_measure"])
@pytest.mark.parametrize("value", [0.0, -0.1, float("nan"), float("inf")])
def test_non_positive_noise_is_a_config_error(field, value):
    with pytest.raises(ConfigError, match=field):
        KalmanConfig(**{field: value})


def test_bad_inputs_are_whole_sentence_errors():
    with pytest.raises(TiltlogError, match="one length"):
        kalman_filter(np.zeros(3), np.zeros(4), 0.01)
    with pytest.raises(TiltlogError, match="positive"):
        kalman_filter(np.zeros(3), np.zeros(3), np.array([0.01, 0.0, 0.01]))
    with pytest.raises(ConfigError, match="at least one"):
        kalman_filter(np.zeros(3), np.zeros(3), 0.01, [])


def test_importing_the_module_does_not_import_numba():
    code = "import sys, tiltlog.kalman; print('numba' in sys.modules)"
    repo = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=repo
    )
    assert out.stdout.strip() == "False"


def test_output_buffer_is_written_in_place_and_checked():
    acc, rate, dt, _ = tilt_recording(n=400)
    configs = [KalmanConfig(), KalmanConfig(r_measure=0.3)]
    buffer = np.full((400, 2), np.nan)
    run = kalman_filter(acc, rate, dt, configs, out=buffer)
    assert np.shares_memory(run.angle, buffer) and not np.isnan(buffer).any()
    np.testing.assert_array_equal(run.angle, kalman_filter(acc, rate, dt, configs).angle)
    with pytest.raises(ConfigError, match="buffer must be a writeable float64 array"):
        kalman_filter(acc, rate, dt, configs, out=np.empty((2, 400)))


@settings(max_examples=25, deadline=None)
@given(
    parameters=st.lists(
        st.tuples(*(st.floats(1e-5, 1.0) for _ in range(3))), min_size=1, max_size=6
    ),
    precision=st.sampled_from(["float64", "float32"]),
)
def test_any_sweep_equals_its_single_runs_and_the_numpy_path(parameters, precision):
    acc, rate, dt, _ = tilt_recording(n=200, seed=7)
    configs = [KalmanConfig(q_angle=a, q_bias=b, r_measure=r) for a, b, r in parameters]
    sweep = kalman_filter(acc, rate, dt, configs, precision=precision)
    fallback = kalman_filter(acc, rate, dt, configs, precision=precision, backend="numpy")
    np.testing.assert_array_equal(sweep.angle, fallback.angle)
    for row, config in enumerate(configs):
        single = kalman_filter(acc, rate, dt, config, precision=precision)
        np.testing.assert_array_equal(sweep.angle[row], single.angle[0])


def test_without_numba_auto_falls_back_to_numpy_with_the_same_answer():
    code = (
        "import sys; sys.modules['numba'] = None\n"  # makes `import numba` raise ImportError
        "import numpy as np\n"
        "from tiltlog.kalman import kalman_filter, numba_available\n"
        "from tiltlog.estimation.baselines import complementary_filter\n"
        "rng = np.random.default_rng(0)\n"
        "acc, rate = rng.normal(0, 1, 300), rng.normal(0, 1, 300)\n"
        "run = kalman_filter(acc, rate, 0.01)\n"
        "comp = complementary_filter(acc, rate, 0.01)\n"
        "print(numba_available(), run.backend)\n"
        "np.save(sys.argv[1], np.stack([run.angle[0], comp]))\n"
    )
    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as folder:
        saved = Path(folder) / "angles.npy"
        out = subprocess.run([sys.executable, "-c", code, str(saved)], capture_output=True,
                             text=True, check=True, cwd=repo)  # fmt: skip
        assert out.stdout.split() == ["False", "numpy"]
        angles = np.load(saved)
    rng = np.random.default_rng(0)
    acc, rate = rng.normal(0, 1, 300), rng.normal(0, 1, 300)
    with_numba = kalman_filter(acc, rate, 0.01, backend="numba")
    np.testing.assert_array_equal(angles[0], with_numba.angle[0])
    np.testing.assert_allclose(angles[1], complementary_filter(acc, rate, 0.01), atol=1e-12)


def _next_to_turns():
    """Innovations a hair either side of odd multiples of 180°, where a floored % is delicate."""
    values = []
    for turns in (1, 2, 3, 7, 40, 333):
        for sign in (1.0, -1.0):
            edge = np.float32(sign * (360.0 * turns - 180.0))
            values += [edge, np.nextafter(edge, np.float32(0)), np.nextafter(edge, np.float32(1e9))]
    return [float(v) for v in values]


@settings(max_examples=300, deadline=None)
@given(
    state=st.one_of(
        st.floats(-1e5, 1e5, width=32),
        st.sampled_from([-540.0, -180.0, 0.0, 180.0, 359.99997, 1e4]),
    ),
    innovation=st.one_of(st.floats(-1e5, 1e5, width=32), st.sampled_from(_next_to_turns())),
    precision=st.sampled_from(["float64", "float32"]),
)
def test_innovation_wrap_is_the_firmwares_floored_modulo_bit_for_bit(state, innovation, precision):
    # sample 0 puts the state at `state`; sample 1 measures state + innovation with no motion
    acc = np.array([state, state + innovation])
    rate, dt = np.zeros(2), np.array([0.01, 0.01])
    config = KalmanConfig(q_angle=0.5, q_bias=0.003, r_measure=0.03)  # a large gain: y shows
    expected, _ = kalman_reference(acc, rate, dt, config, precision=precision)
    for backend in ("numba", "numpy", "python"):
        run = kalman_filter(acc, rate, dt, config, precision=precision, unwrap_output=True,
                            backend=backend)  # fmt: skip
        np.testing.assert_array_equal(run.angle[0], expected)
    # The board's state is the same run folded by whole turns (exactly so in float32, where
    # the unwrapped output is the float32 state plus 360 k in float64).
    f = np.float32 if precision == "float32" else float
    board = firmware_filter_run(acc, rate, dt, config, f).astype(np.float64)
    turns = (np.array(expected) - board) / 360.0
    if f is float:  # float64: the sum state + 360 k rounds, a hair
        np.testing.assert_allclose(turns, np.round(turns), rtol=0, atol=1e-12)
    else:
        np.testing.assert_array_equal(turns, np.round(turns))
    if precision == "float32":
        replica = board_replica(acc, rate, dt, config, precision=precision)
        np.testing.assert_array_equal(replica, board)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("unwrap", [False, True])
@pytest.mark.parametrize("history", [False, True])
def test_the_python_loop_equals_the_compiled_one_bit_for_bit(precision, unwrap, history):
    """auto picks the Python loop for small work (no numba load): it must change nothing."""
    rng = np.random.default_rng(3)
    n = 3000
    acc = (np.cumsum(rng.normal(0, 3, n)) + 180) % 360 - 180  # passes ±180° many times
    rate = rng.normal(0, 50, n)
    dt = 0.01 + rng.uniform(0, 1e-4, n)
    configs = (KalmanConfig(), KalmanConfig(q_angle=0.01, r_measure=0.1))
    runs = [
        kalman_filter(
            acc,
            rate,
            dt,
            configs,
            precision=precision,
            unwrap_output=unwrap,
            keep_history=history,
            backend=b,
        )
        for b in ("numba", "python")
    ]
    assert runs[1].backend == "python"
    for field in ("angle", "bias", "gain", "final_bias", "final_p00"):
        a, b = getattr(runs[0], field), getattr(runs[1], field)
        assert (a is None and b is None) or (a.dtype == b.dtype and np.array_equal(a, b)), field


def _unfolded_loop(acc, rate, dt, qa, qb, r, half, full):
    out = np.empty_like(acc)
    angle, bias = acc[0], qa - qa
    p00 = p01 = p10 = p11 = bias
    out[0] = angle
    for i in range(1, acc.shape[0]):
        step = dt[i]
        angle += step * (rate[i] - bias)
        p00 += step * (step * p11 - p01 - p10 + qa)
        p01 -= step * p11
        p10 -= step * p11
        p11 += qb * step
        k0 = p00 / (p00 + r)
        k1 = p10 / (p00 + r)
        y = acc[i] - angle
        while y >= half:  # the short way round, a turn at a time
            y -= full
        while y < -half:
            y += full
        angle += k0 * y
        bias += k1 * y
        p00, p01, p10, p11 = p00 - k0 * p00, p01 - k0 * p01, p10 - k1 * p00, p11 - k1 * p01
        out[i] = angle
    return out


def unfolded_filter(acc, rate, dt, config):
    """The board's filter before the state fold, in the inputs' precision (float32 or float64):
    the library's lines and the innovation wrap, transcribed on their own, the state unbounded.
    Compiled (an hour at 100 Hz is 360,000 steps); every constant has the inputs' type."""
    import numba

    run = numba.njit(cache=True)(_unfolded_loop)
    f = acc.dtype.type
    return run(acc, rate, dt, f(config.q_angle), f(config.q_bias), f(config.r_measure),
               f(180.0), f(360.0))  # fmt: skip


def test_an_hour_of_wheel_in_float32_stays_within_a_hundredth_of_a_degree_of_float64():
    # The study's Exp 5 wheel at 30 rpm (180 °/s), 100 Hz for an hour: 648,000° of rotation.
    # Without the fold the float32 state reaches 6.5e5°, where a float32 step is 0.0625°.
    rng = np.random.default_rng(5)
    n = 360_000
    dt = np.full(n, 0.01, dtype=np.float32)
    t = np.arange(n) * 0.01
    truth = -170.0 + 180.0 * t
    acc = (np.mod(truth + rng.normal(0, 0.3, n) + 180.0, 360.0) - 180.0).astype(np.float32)
    rate = (180.0 + 0.4 + rng.normal(0, 0.1, n)).astype(np.float32)
    config = KalmanConfig()
    # Both precisions get the same (float32) inputs: the difference is the arithmetic alone.
    reference = unfolded_filter(acc.astype(np.float64), rate.astype(np.float64),
                                dt.astype(np.float64), config)  # fmt: skip
    assert reference[-1] > 640_000.0

    board = board_replica(acc, rate, dt, config, precision="float32")
    assert np.all((board >= -180.0) & (board < 180.0))
    wrapped_error = np.abs(np.mod(board - reference + 180.0, 360.0) - 180.0)
    assert wrapped_error.max() <= 0.01
    continuous = kalman_filter(acc, rate, dt, config, precision="float32", unwrap_output=True)
    assert np.abs(continuous.angle[0] - reference).max() <= 0.01

    # The same hour without the fold (the firmware before it) fails the same bound: its last
    # ten minutes sit where float32 steps are 0.03 to 0.06°.
    unfolded = unfolded_filter(acc, rate, dt, config)
    assert np.spacing(np.abs(unfolded[-1])) == np.float32(0.0625)
    assert np.abs(unfolded.astype(np.float64) - reference).max() > 0.02
