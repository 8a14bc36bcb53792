import numpy as np
import pytest

from tiltlog.errors import ScenarioError, TiltlogError
from tiltlog.estimation.angles import wrap_deg
from tiltlog.sim.scenarios import (
    SCENARIO_NAMES,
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
        ("wheel", {"mode": "pedal"}, "Option 'mode' must be 'motor' or 'hand', not 'pedal'."),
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
