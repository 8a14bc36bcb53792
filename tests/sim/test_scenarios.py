import numpy as np
import pytest

from tiltlog.errors import ScenarioError, TiltlogError
from tiltlog.estimation.angles import wrap_deg
from tiltlog.sim.scenarios import (
    SCENARIO_NAMES,
    SegmentMotion,
    WheelMotion,
    make_scenario,
    scenario_options,
)


def test_every_experiment_has_a_scenario_with_its_number():
    numbers = {name: make_scenario(name).experiment for name in SCENARIO_NAMES if name != "file"}
    assert numbers == {"static": 1, "long": 2, "angles": 3, "steps": 4, "wheel": 5}


def test_static_and_long_defaults_follow_the_study():
    assert make_scenario("static").duration_s == 30
    assert make_scenario("long").duration_s == 120
    truth = make_scenario("static", {"angle": "12.5"}).truth(np.linspace(0, 30, 7))
    assert np.all(truth.angle_deg == 12.5) and np.all(truth.rate_dps == 0)


def test_angles_scenario_exposes_its_holds_and_references():
    s = make_scenario("angles")
    assert s.reference_angles_deg == (0, 30, 45, 60)
    assert [h.angle_deg for h in s.holds] == [0, 30, 45, 60]
    for hold in s.holds:
        inside = np.linspace(hold.start_s, hold.end_s, 50)
        assert np.all(s.truth(inside).angle_deg == pytest.approx(hold.angle_deg))
    assert s.duration_s == pytest.approx(s.holds[-1].end_s)


def test_steps_are_fast_and_their_times_exposed():
    s = make_scenario("steps", {"move": "0.2"})
    assert len(s.step_times_s) == 3
    for t_step, before, after in zip(s.step_times_s, s.holds[:-1], s.holds[1:], strict=True):
        assert t_step == before.end_s
        assert after.start_s - t_step == pytest.approx(0.2)
        mid = s.truth(t_step + 0.1)
        assert mid.angle_deg[0] == pytest.approx((before.angle_deg + after.angle_deg) / 2)
        assert mid.rate_dps[0] == pytest.approx((after.angle_deg - before.angle_deg) / 0.2 * 1.875)


@pytest.mark.parametrize("name", ["angles", "steps", "wheel"])
def test_rate_and_acceleration_are_derivatives_of_the_angle(name):
    s = make_scenario(name, {"mode": "hand"} if name == "wheel" else None)
    t = np.linspace(0, s.duration_s, 200_001)
    truth = s.truth(t)
    dt = t[1] - t[0]
    assert np.allclose(np.gradient(truth.angle_deg, dt)[1:-1], truth.rate_dps[1:-1], atol=0.5)
    # Away from the jumps in α (the wheel's spin-up starts and stops at constant α):
    jump = np.abs(np.diff(truth.accel_dps2, prepend=truth.accel_dps2[0])) > 50.0
    near_jump = np.convolve(jump, np.ones(5), mode="same") > 0
    gradient = np.gradient(truth.rate_dps, dt)
    scale = np.max(np.abs(truth.accel_dps2))
    assert scale > 0
    assert np.allclose(
        gradient[~near_jump][1:-1], truth.accel_dps2[~near_jump][1:-1], atol=1e-3 * scale
    )


def test_motor_wheel_turns_at_the_set_rpm_and_passes_180():
    s = make_scenario("wheel", {"rpm": "30", "radius": "0.1", "rest": "2", "spinup": "1"})
    truth = s.truth(np.array([1.0, 3.5, 10.0]))
    assert list(truth.rate_dps) == pytest.approx([0.0, 180.0, 180.0])
    assert truth.radius_m == 0.1 == s.radius_m
    assert truth.angle_deg[2] - truth.angle_deg[1] == pytest.approx(180.0 * 6.5)
    wrapped = wrap_deg(s.truth(np.linspace(3, 5, 1000)).angle_deg)
    assert np.any(np.diff(wrapped) < -300)
    assert s.holds[0].end_s == 2 and s.step_times_s == (2.0,)


def test_hand_wheel_decays_after_the_push():
    s = make_scenario(
        "wheel", {"mode": "hand", "rpm": "40", "rest": "0", "spinup": "0.5", "decay": "4"}
    )
    truth = s.truth(np.array([0.5, 4.5]))
    assert truth.rate_dps[0] == pytest.approx(240.0)
    assert truth.rate_dps[1] == pytest.approx(240.0 * np.exp(-1.0))
    assert truth.accel_dps2[1] == pytest.approx(-240.0 * np.exp(-1.0) / 4)


def test_file_scenario_interpolates_a_csv(tmp_path):
    path = tmp_path / "trace.csv"
    path.write_text("time_s,angle_deg\n0,0\n1,10\n2,30\n")
    s = make_scenario("file", {"path": str(path)})
    assert s.duration_s == 2.0 and s.experiment is None
    truth = s.truth(np.array([0.5, 1.5, 5.0]))
    assert list(truth.angle_deg) == pytest.approx([5.0, 20.0, 30.0])
    assert truth.rate_dps[2] == 0.0


@pytest.mark.parametrize(
    ("text", "fragment"),
    [("0,0\n", "at least two rows"), ("0,1\n0,2\n", "must increase"), ("0,1\nx,2\n", "Line 2")],
)
def test_file_scenario_refuses_bad_files(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=fragment):
        make_scenario("file", {"path": str(path)})


def test_missing_file_is_one_sentence(tmp_path):
    with pytest.raises(ScenarioError, match=r"Cannot read the angle file .*\.$"):
        make_scenario("file", {"path": str(tmp_path / "nope.csv")})


@pytest.mark.parametrize(
    ("name", "options", "message"),
    [
        ("wheel", {"rpmm": "3"}, "The wheel scenario has no option 'rpmm'; its options are "),
        ("wheel", {"rpm": "fast"}, "Option 'rpm' must be a number, not 'fast'."),
        ("wheel", {"radius": "-1"}, "Option 'radius' must be at least 0, not '-1'."),
        (
            "wheel",
            {"mode": "pedal"},
            "Option 'mode' must be 'motor', 'hand' or 'unbalanced', not 'pedal'.",
        ),
        ("static", {"duration": "0"}, "Option 'duration' must be greater than 0, not '0'."),
        ("static", {"seed": "1.5"}, "Option 'seed' must be a whole number, not '1.5'."),
        ("angles", {"angles": ","}, "Option 'angles' must list at least one angle"),
        ("file", {}, "The file scenario needs the option 'path'."),
        ("spin", {}, "There is no simulator scenario 'spin'; the scenarios are static, "),
    ],
)
def test_bad_options_are_plain_sentences(name, options, message):
    with pytest.raises(ScenarioError) as err:
        make_scenario(name, options)
    assert str(err.value).startswith(message)
    assert str(err.value).endswith(".")
    assert isinstance(err.value, TiltlogError)


def test_options_come_from_url_strings_and_are_recorded():
    s = make_scenario("wheel", {"rpm": "30", "radius": "0.1", "seed": "3", "noise": "0.5"})
    assert s.seed == 3 and s.noise_scale == 0.5
    assert s.options["rpm"] == 30.0 and s.options["mode"] == "motor"
    assert scenario_options("wheel")["rpm"] == "30"
    assert scenario_options("file")["path"] is None


# -- the hand (Exp 4) and the unbalanced wheel (Exp 5) ---------------------------------------


def test_default_steps_and_wheel_are_the_motions_they_were():
    # Defaults (profile datasheet): the very classes and numbers of before, no hand in them.
    steps = make_scenario("steps")
    assert type(steps.motion) is SegmentMotion
    t = np.linspace(-1, steps.duration_s + 1, 20_001)
    expected = SegmentMotion(list(steps.holds))(t)
    truth = steps.truth(t)
    for got, want in zip(truth, expected, strict=True):
        assert np.array_equal(got, want)
    assert truth.linear_h_g == 0.0 and truth.linear_v_g == 0.0
    for mode, decay in (("motor", None), ("hand", 8.0)):
        wheel = make_scenario("wheel", {"mode": mode})
        assert wheel.motion == WheelMotion(2.0, 1.0, 180.0, 0.1, decay)


def test_the_study_hand_carries_and_jolts_without_moving_the_angle():
    plain = make_scenario("steps")
    study = make_scenario("steps", {"profile": "study"})
    assert (study.options["carry"], study.options["jolt"]) == (0.05, 2.0)
    t = np.linspace(0, plain.duration_s, 40_001)
    hand, still = study.truth(t), plain.truth(t)
    assert np.array_equal(hand.angle_deg, still.angle_deg)
    moving = np.abs(np.asarray(hand.linear_h_g)) + np.abs(np.asarray(hand.linear_v_g)) > 0
    for t_step, after in zip(study.step_times_s, study.holds[1:], strict=True):
        # the carry during the move, the landing's jolt just after it, nothing once it rings out
        assert moving[(t > t_step) & (t < after.start_s)].all()
        assert moving[(t > after.start_s) & (t < after.start_s + 0.05)].any()
        assert not moving[(t > after.start_s + 0.2) & (t < after.end_s)].any()
    without = make_scenario("steps", {"profile": "study", "jolt": "0", "carry": "0"})
    assert type(without.motion) is SegmentMotion  # an option given explicitly wins


def test_the_unbalanced_wheel_is_the_study_profiles_and_turns_and_rocks():
    wheel = make_scenario("wheel", {"profile": "study"})
    assert wheel.options["mode"] == "unbalanced" and wheel.radius_m == 0.1
    t = np.arange(0.0, wheel.duration_s, 0.001)
    truth = wheel.truth(t)
    assert np.all(truth.angle_deg[t < 2.0] == 0)  # the rest before the first push
    wrapped = wrap_deg(truth.angle_deg)
    assert np.any(np.diff(wrapped) < -300)  # turning: the angle passes ±180°
    rate = truth.rate_dps
    reversals = np.count_nonzero(np.diff(np.sign(rate[np.abs(rate) > 1.0])) != 0)
    assert reversals >= 4  # rocking back and forth about the heavy side
    assert np.max(np.abs(rate)) < 250.0  # the firmware's default gyro range holds it
    with pytest.raises(ScenarioError, match="Option 'period' must be greater than 0"):
        make_scenario("wheel", {"mode": "unbalanced", "period": "0"})


# -- the study's findings, end to end (the simulated board, the recorder, replay's metrics) ----


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from tests.helpers.recordings import simulated_on_first_use

    study = {"seed": "1", "profile": "study"}
    return simulated_on_first_use(
        tmp_path_factory.mktemp("hand"),
        {
            "steps": ("steps", study),
            "steps_still": ("steps", {**study, "carry": "0", "jolt": "0"}),
            "wheel": ("wheel", study),
        },
    )


def _replayed(path):
    from tiltlog.estimation.angles import unwrap_deg
    from tiltlog.kalman import kalman_filter
    from tiltlog.recording.reader import open_recording
    from tiltlog.replay import prepare

    inputs = prepare(open_recording(path))
    kalman = kalman_filter(inputs.acc_angle, inputs.gyro_rate, inputs.dt, unwrap_output=True)
    return inputs, kalman.angle[0], unwrap_deg(inputs.truth)


def test_exp4_the_kalman_needs_time_to_recover_after_every_move(recorded):
    from tiltlog.metrics.steps import step_responses

    settling = {}
    for name in ("steps", "steps_still"):
        inputs, kalman, truth = _replayed(recorded(name))
        responses = step_responses(inputs.t, kalman, inputs.holds)
        assert len(responses) == 3
        settling[name] = [r.settling_time_s for r in responses]
        if name == "steps":
            t, error = inputs.t, np.abs(kalman - truth)
            for before in inputs.holds[:-1]:
                landed = (t > before.end_s + 0.2) & (t < before.end_s + 0.5)
                assert np.all(error[landed] > 0.5)  # still off 0.3 s after the landing
    # Settling into ±0.5° takes longer with the hand at each 15° step; the 0→30° step
    # saturates the ±250 °/s gyro (375 °/s), which dominates its recovery either way.
    hand, still = settling["steps"], settling["steps_still"]
    assert all(h > s + 0.3 for h, s in zip(hand[1:], still[1:]))
    assert min(hand) > 0.5 and still[1] < 0.3 and still[0] > 1.0


def test_exp5_acc_angle_resembles_a_sine_and_the_kalman_smooths_it(recorded):
    from tiltlog.metrics.periodic import periodic_fit
    from tiltlog.metrics.sinusoid import sinusoid_fit, swinging_stretch

    inputs, kalman, truth = _replayed(recorded("wheel"))
    t = inputs.t
    periodic_fit(t, inputs.acc_angle)  # the periodic metric takes the turning, rocking wheel
    start, end = swinging_stretch(t, truth)
    assert end - start > 8.0
    # One swing of the rocking wheel, after it came back over the top
    rocking = (t > start) & (t < end)
    period = 1.0 / sinusoid_fit(t[rocking], truth[rocking]).frequency_hz
    swing = (t > start + 0.5) & (t < start + 0.5 + period)
    acc = sinusoid_fit(t[swing], inputs.acc_angle[swing])
    fused = sinusoid_fit(t[swing], kalman[swing], frequency_hz=acc.frequency_hz)
    assert acc.amplitude_deg > 30 and acc.explained > 0.99  # "resembles a sine wave"
    assert fused.explained > acc.explained and fused.residual_std_deg < acc.residual_std_deg
    roughness = [np.sqrt(np.mean(np.diff(x[swing], 2) ** 2)) for x in (inputs.acc_angle, kalman)]
    assert roughness[1] < roughness[0] / 10  # the spikes are the accelerometer's, not the fit's
