"""Replay against the simulator's ground truth, one recording per experiment of the study.

Every recording here comes from simulate_to_file: the firmware's own loop on the emulated
MPU6050, through sim://, the decoder and the recorder, with TRUTH frames beside the samples.
The figures asserted are the study's (Exp 1-5) and what the sensor model was built with.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers.realclients import check_mcap
from tests.helpers.recordings import record_bytes
from tests.helpers.streams import board_stream
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.errors import ReplayError
from tiltlog.firmware import config as fwconfig
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics.noise import kalman_convergence
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.outputs.report import format_results
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.replay import ReplayOptions, prepare, replay_recording
from tiltlog.sim.lowpass import lowpass_coefficient
from tiltlog.sim.sensor_model import FIRMWARE_DEFAULT_CONFIG, SensorParams

RPM = 30.0
SCENARIOS = {  # name -> (scenario, options); shorter than the study where the scenario allows
    "static": ("static", {"duration": "20"}),
    "static2": ("static", {"duration": "20", "seed": "2"}),
    "long": ("long", {"duration": "120"}),
    "angles": ("angles", {"hold": "5", "move": "1"}),
    "steps": ("steps", {"hold": "4", "move": "0.3"}),  # 0.3 s: the gyro stays within ±250 °/s
    "wheel": ("wheel", {"duration": "20", "rpm": f"{RPM:g}"}),
    # the study's Exp 5 failure: the firmware integrates the y gyro, the wheel turns about x
    "wheel_y": ("wheel", {"duration": "12", "rpm": f"{RPM:g}", "gyro_axis": "1"}),
    # the same on fixed angles: the gyro angle's holds end up −29.5, −44.5, −59.4° off
    "angles_y": ("angles", {"gyro_axis": "1"}),  # the defaults: 10 s holds, 3 s moves
}


class Recordings:
    """Each scenario simulated once per test module, on first use."""

    def __init__(self, folder) -> None:
        self.folder = folder
        self.paths: dict = {}
        self.inputs: dict = {}
        self.results: dict = {}

    def path(self, name: str):
        if name not in self.paths:
            scenario, options = SCENARIOS[name]
            path = self.folder / f"{name}.mcap"
            simulate_to_file(scenario, path, options={"seed": "1", **options})
            self.paths[name] = path
        return self.paths[name]

    def prepared(self, name: str):
        if name not in self.inputs:
            self.inputs[name] = prepare(open_recording(self.path(name)))
        return self.inputs[name]

    def result(self, name: str):
        if name not in self.results:
            self.results[name] = replay_recording(self.prepared(name))
        return self.results[name]


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return Recordings(tmp_path_factory.mktemp("sim"))


# ---- Exp 1 and 2: static ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["static", "long"])
def test_static_noise_is_the_studys_and_the_kalman_removes_most_of_it(sim, name):
    result = sim.result(name)
    noise = result.metrics["noise"]
    # the study measured 0.192° (Exp 1) and 0.172° (Exp 2); the model was calibrated to them
    assert 0.15 <= noise["acc"].std_iqr <= 0.22, noise["acc"]
    assert noise["kalman"].std_iqr < 0.25 * noise["acc"].std_iqr, noise["kalman"]
    assert noise["kalman"].std_iqr < 0.075  # below the study's own Kalman figure
    truth = result.metrics["truth"]
    # the error against truth is the accelerometer's offset and the chip's misalignment
    # (SensorParams: 1.5 mg on y, 0.1° about x: about 0.19°), which no filter can remove
    assert truth["kalman"].rmse_deg < 0.3
    assert abs(truth["kalman"].mean_error_deg) < 0.3
    assert truth["kalman"].rmse_deg < truth["acc"].rmse_deg  # the noise is gone, the offset not
    assert result.experiment == name


def _residual_bias_sigma(params: SensorParams, duration_s: float) -> float:
    """Std of the gyro's mean residual bias after the firmware's calibration, from the model:
    the calibration's error (white noise through the DLPF, averaged over its reads) and the
    random walk's mean over the recording."""
    rate = FIRMWARE_DEFAULT_CONFIG.internal_rate_hz
    a = lowpass_coefficient(FIRMWARE_DEFAULT_CONFIG.gyro_bandwidth_hz, rate)
    per_read = params.gyro_noise_density_dps * math.sqrt(rate / 2.0) * math.sqrt(a / (2.0 - a))
    reads = fwconfig.SETTINGS["calib_samples"]
    rho = (1.0 - a) ** (fwconfig.SETTINGS["calib_interval_us"] * rate // 1_000_000)
    calibration = per_read / math.sqrt(reads * (1.0 - rho) / (1.0 + rho))
    walk = params.gyro_bias_walk_dps_per_sqrt_s * math.sqrt(duration_s / 3.0)
    return math.hypot(calibration, walk)


def test_gyro_drift_is_the_residual_bias_the_model_predicts(sim):
    inputs = sim.prepared("long")
    result = sim.result("long")
    drift = result.metrics["drift"]
    params = SensorParams()
    duration = drift.duration_s
    assert duration == pytest.approx(120, abs=0.1)
    # what the gyro reads while the truth says still: the bias left after calibration
    residual = float(np.mean(inputs.gyro_rate))
    slope_dps = drift.slope_deg_per_min / 60.0
    assert slope_dps == pytest.approx(residual, rel=0.1, abs=5e-4)  # drift is that bias
    assert math.copysign(1, slope_dps) == math.copysign(1, residual)
    # its size: the warm-up through the tempco (deterministic) plus calibration error and walk
    t = result.t
    heating = params.self_heating_c * np.mean(1 - np.exp(-t / params.self_heating_tau_s))
    tempco = params.gyro_offset_tempco_dps_per_c * heating
    sigma = _residual_bias_sigma(params, duration)
    assert abs(slope_dps - tempco) < 4 * sigma, (slope_dps, tempco, sigma)
    assert abs(drift.slope_deg_per_min) > 0.01  # a 2-minute run shows it (study: Exp 2)
    # the Kalman filter sees the same bias: its estimate averaged after convergence
    run = kalman_filter(inputs.acc_angle, inputs.gyro_rate, inputs.dt, KalmanConfig(),
                        keep_history=True)  # fmt: skip
    start = kalman_convergence(inputs.dt, KalmanConfig()).index
    assert float(np.mean(run.bias[0][start:])) == pytest.approx(slope_dps, abs=2e-3)
    # and the drift is why the gyro angle is worse against truth than the Kalman's
    truth = result.metrics["truth"]
    assert truth["gyro"].max_abs_error_deg > truth["kalman"].max_abs_error_deg - 0.05


# ---- Exp 3: fixed angles ---------------------------------------------------------------------


def test_each_hold_is_accurate_against_the_scenarios_reference_angle(sim):
    inputs = sim.prepared("angles")
    result = sim.result("angles")
    references = [h.reference_deg for h in inputs.holds]
    assert references == [0.0, 30.0, 45.0, 60.0]  # the scenario's angles, from the recording
    assert inputs.references == (0.0, 30.0, 45.0, 60.0)  # the session's reference angles
    accuracy = result.metrics["accuracy"]
    for estimate in ("acc", "kalman", "board"):
        holds = accuracy[estimate]
        assert [h.hold.reference_deg for h in holds] == references
        for h in holds:
            assert abs(h.error_deg) < 0.3, (estimate, h)
            assert h.n > 300  # five seconds at 100 Hz, minus outliers
    # the Kalman's holds are quieter than the accelerometer's
    assert all(k.std_deg < a.std_deg for k, a in zip(accuracy["kalman"], accuracy["acc"]))
    text = format_results([result])
    assert "Accuracy" in text and "60" in text


def test_accuracy_without_reference_angles_says_how_to_give_them(tmp_path):
    data, _ = board_stream(600, truth=False, angle_deg=12.0)
    path = tmp_path / "noref.mcap"
    record_bytes(path, data, session=Session(experiment="static"))
    with pytest.raises(ReplayError, match="has no reference angles for the accuracy metric"):
        replay_recording(prepare(open_recording(path)), ReplayOptions(metrics=("accuracy",)))


# ---- Exp 4: steps ----------------------------------------------------------------------------


def test_steps_rise_settle_and_the_kalman_tracks_the_truth_closely(sim):
    result = sim.result("steps")
    assert not result.warnings, result.warnings  # no saturation at this speed
    steps = result.metrics["steps"]
    for estimate in ("acc", "kalman"):
        responses = steps[estimate]
        assert len(responses) == 3  # 0→30, 30→45, 45→60
        for s in responses:
            # a 0.3 s minimum-jerk move: 10-90 % in about 0.13 s, plus the DLPF's few ms
            assert s.rise_time_s is not None and 0.08 < s.rise_time_s < 0.3, (estimate, s)
            assert s.lag_s is not None and abs(s.lag_s) < 0.01, (estimate, s)
    # the Kalman follows the gyro through a move and settles into ±0.5° within a second; the
    # acc angle (0.18° noise, peaks past ±0.5°) leaves the band again and again while holding
    for s in steps["kalman"]:
        assert s.settling_time_s is not None and 0.1 < s.settling_time_s < 1.0, s
    mean_settle = {e: np.mean([s.settling_time_s or np.inf for s in steps[e]])
                   for e in ("acc", "kalman")}  # fmt: skip
    assert mean_settle["kalman"] < mean_settle["acc"]
    # Lag at the 50 % point against the truth: the accelerometer angle is behind by the DLPF's
    # delay (3.6 ms at 44 Hz) and the sample's age in the registers, less what interpolating
    # between 10 ms samples makes of it: how much depends on where the move falls between two
    # samples (the motion starts when the board's boot ends). The Kalman follows the gyro,
    # which is integrated with the rate at the END of each 10 ms interval (half a period
    # early), cancelling that delay: it is within a millisecond or so of the truth.
    for s in steps["acc"]:
        assert 0.0 < s.lag_s < 0.008, s
    for s in steps["kalman"]:
        assert abs(s.lag_s) < 0.0015, s
    truth = result.metrics["truth"]
    assert 0 < truth["acc"].lag_s < 0.008
    assert abs(truth["kalman"].lag_s) < 0.001 and truth["kalman"].lag_s < truth["acc"].lag_s
    assert truth["kalman"].rmse_deg < truth["acc"].rmse_deg


# ---- Exp 5: the wheel ------------------------------------------------------------------------


def test_wheel_frequency_centripetal_error_and_axis(sim):
    result = sim.result("wheel")
    for estimate in ("acc", "gyro", "kalman"):
        fit = result.metrics["periodic"][estimate]
        assert fit.kind == "rotation"
        assert fit.frequency_hz == pytest.approx(RPM / 60.0, rel=0.01), (estimate, fit)
    # the accelerometer feels ω²r (0.1 g at 30 rpm, r = 0.1 m): far worse than at rest
    static_rmse = sim.result("static").metrics["truth"]["acc"].rmse_deg
    wheel_rmse = result.metrics["truth"]["acc"].rmse_deg
    assert wheel_rmse > 5 * static_rmse, (wheel_rmse, static_rmse)
    axis = result.metrics["axis"]
    assert (axis.status, axis.configured_axis, axis.best_axis) == ("ok", "x", "x")
    assert not result.warnings


def test_a_board_integrating_the_wrong_gyro_axis_is_warned_about(sim):
    inputs = sim.prepared("wheel_y")
    assert inputs.device.gyro_axis == 1  # what the board's HELLO says it integrates
    result = sim.result("wheel_y")
    axis = result.metrics["axis"]
    assert (axis.status, axis.configured_axis, axis.best_axis) == ("mismatch", "y", "x")
    assert any("+x does" in w for w in result.warnings), result.warnings
    assert "WARNING: The configured gyro axis +y does not match" in format_results([result])
    # the study's observation: the gyro angle "could not recognise" the rotation
    assert result.metrics["periodic"]["gyro"].kind == "oscillation"


@pytest.mark.parametrize("name", ["angles", "steps"])
def test_the_axis_check_runs_by_default_wherever_the_board_moves(sim, name):
    """Judged on the moves, not averaged over the holds (it said "inconclusive" on angles)."""
    axis = sim.result(name).metrics["axis"]
    assert (axis.status, axis.best_axis, axis.best_sign) == ("ok", "x", 1), axis.message


def test_the_wrong_gyro_axis_is_found_on_fixed_angles_too(sim):
    result = sim.result("angles_y")
    errors = [h.error_deg for h in result.metrics["accuracy"]["gyro"]]
    assert errors[1:] == pytest.approx([-30, -45, -60], abs=2)  # the gyro saw nothing
    axis = result.metrics["axis"]
    assert (axis.status, axis.configured_axis, axis.best_axis) == ("mismatch", "y", "x")
    assert any("+x does" in w for w in result.warnings)


# ---- the board's own filter ------------------------------------------------------------------


@pytest.mark.parametrize("name", ["static", "steps", "wheel"])
def test_host_replay_reproduces_the_simulated_boards_angles_bit_for_bit(sim, name):
    match = sim.result(name).board_match
    assert match is not None and match.frames_lost == 0
    assert match.compared == sim.result(name).n_samples
    # the simulated firmware runs on CPython, whose floats are float64
    assert match.precision == "float64"
    assert match.identical / match.compared >= 0.999, match.sentence()
    assert match.max_abs_diff_deg < 1e-4


# ---- board resets: each boot with its own calibration --------------------------------------


def _rmse(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2)))


@pytest.mark.parametrize("reset_s", [2.0, 4.1])
def test_each_boot_is_converted_filtered_and_reproduced_with_its_own_calibration(tmp_path, reset_s):
    """A reset during the first hold (2.0 s) and one during the first move (4.1 s: the board
    calibrates while it turns, as in the README's faulty.mcap). Before, every boot was converted
    with the last boot's gyro bias: boot 0's gyro angle was 353× worse than the clean file's at
    4.1 s, its Kalman 21×, and the board reproduction was 0.3 % bit-identical on boot 0."""
    options = {"seed": "1", "hold": "4", "move": "0.3"}
    clean, reset = tmp_path / "clean.mcap", tmp_path / "reset.mcap"
    simulate_to_file("steps", clean, options=options)
    simulate_to_file("steps", reset, options={**options, "faults": f"reset:{reset_s:g}"})
    c = replay_recording(prepare(open_recording(clean)))
    inputs = prepare(open_recording(reset))
    r = replay_recording(inputs)
    assert [s.boot for s in inputs.spans] == [0, 1]
    biases = [s.device.gyro_bias_x for s in inputs.spans]
    assert biases[0] != biases[1]  # each boot calibrated itself
    restart = inputs.spans[1].lo
    # the board's filter, re-run per boot with that boot's parameters, bit for bit on each
    match = r.board_match
    assert [(b, n == same) for b, n, same in match.per_boot] == [(0, True), (1, True)]
    truth_c = prepare(open_recording(clean)).truth
    for name in ("acc", "gyro", "board", "kalman"):
        # boot 0 lies on the same device clock as the clean file: the same error
        before = _rmse(r.estimates[name][:restart] - inputs.truth[:restart])
        assert before <= 1.1 * _rmse(c.estimates[name][:restart] - truth_c[:restart]), name
    # every filter starts over at the reset from that sample's accelerometer angle, as the
    # board's does
    assert r.estimates["gyro"][restart] == inputs.acc_angle[restart]
    assert r.estimates["kalman"][restart] == inputs.acc_angle[restart]
    jumped = [w for w in r.warnings if "gyro calibration differs" in w]
    if reset_s == 2.0:
        assert not jumped
        # after the reset: the same scenario time lies at the end of both files
        tail = len(inputs.t) - restart
        for name in ("acc", "board", "kalman"):
            after = _rmse(r.estimates[name][restart:] - inputs.truth[restart:])
            assert after <= 1.1 * _rmse(c.estimates[name][-tail:] - truth_c[-tail:]), name
        # the gyro angle restarts at one accelerometer sample: its offset is that sample's
        # noise (the acc angle's std), on top of the clean file's error over the same stretch
        after = _rmse(r.estimates["gyro"][restart:] - inputs.truth[restart:])
        acc_noise = float(np.std(inputs.acc_angle[:restart] - inputs.truth[:restart]))
        assert after <= 1.1 * _rmse(c.estimates["gyro"][-tail:] - truth_c[-tail:]) + 3 * acc_noise
    else:  # calibrated while turning: boot 1 is off on the board too, and replay says so
        assert (
            len(jumped) == 1 and "Boot 1" in jumped[0] and "moving while it calibrated" in jumped[0]
        )


# ---- outputs and tuning ----------------------------------------------------------------------


def test_replayed_simulation_opens_in_foxglove_reader(sim, tmp_path):
    out = tmp_path / "wheel-replay.mcap"
    options = ReplayOptions(configs=(KalmanConfig(), KalmanConfig(q_angle=0.01)),
                            filters=("kalman", "complementary"))  # fmt: skip
    run_replay(ReplayRequest(files=(sim.path("wheel"),), options=options, mcap_out=out),
               show_progress=False)  # fmt: skip
    check_mcap(out)
    counts = open_recording(out).topic_counts
    n = sim.result("wheel").n_samples
    assert counts["/replay/kalman_00"] == counts["/replay/kalman_01"] == n
    assert counts["/replay/complementary"] == n
    original = open_recording(sim.path("wheel")).topic_counts
    assert all(counts[topic] == count for topic, count in original.items())  # copied whole
