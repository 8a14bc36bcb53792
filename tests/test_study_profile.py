"""The simulator's `study` profile reproduces each of the study's five experiments' findings.

One demo run (the README's main job: three trials of each experiment on the simulated board,
seeds 1-3, recorded, replayed, scored) and, per experiment, the study's finding checked by the
one definition the demo's closing table uses (tiltlog.outputs.study_findings), each check
against the study's own figure or words. The figures' rules are tested on constructed results
with known answers in tests/outputs/test_study_findings.py; here they meet the simulated
bench.
"""

from __future__ import annotations

import pytest

from tiltlog.cli.demo import run_demo
from tiltlog.experiments import Experiment
from tiltlog.outputs.study_findings import study_checks


@pytest.fixture(scope="module")
def checks(tmp_path_factory):
    result = run_demo(tmp_path_factory.mktemp("study") / "demo", profile="study")
    return study_checks(result.results)


def _judged(checks, experiment: Experiment) -> list:
    judged = [c for c in checks if c.experiment == experiment and c.agrees is not None]
    assert judged, f"no judged finding for {experiment}"
    return judged


def _explain(checks) -> str:
    return "; ".join(f"{c.what}: {c.tiltlog} (study {c.study})" for c in checks if not c.agrees)


@pytest.mark.parametrize("experiment", [Experiment.STATIC, Experiment.LONG])
def test_exp_1_and_2_noise_figures_are_the_studys_within_20_percent_in_its_order(
    checks, experiment
):
    judged = _judged(checks, experiment)
    figures = {c.what for c in judged}
    assert len(figures) >= 4 if experiment == Experiment.STATIC else len(figures) >= 5
    assert all(c.agrees for c in judged), _explain(judged)


def test_exp_3_the_restarted_filter_drifts_further_from_the_angle_as_it_grows(checks):
    judged = _judged(checks, Experiment.ANGLES)
    assert all(c.agrees for c in judged), _explain(judged)
    added = judged[0].figures
    assert added["60"] > added["30"] > added["0"]


def test_exp_4_the_kalman_needs_time_to_recover_after_every_jolt(checks):
    (recovery,) = _judged(checks, Experiment.STEPS)
    assert recovery.agrees, _explain([recovery])
    assert recovery.figures["recovering"] == recovery.figures["steps"] == 9


def test_exp_5_the_acc_angle_is_a_spiky_sine_the_kalman_a_smooth_one_the_normal_axis_blind(
    checks,
):
    judged = _judged(checks, Experiment.WHEEL)
    assert len(judged) == 4
    assert all(c.agrees for c in judged), _explain(judged)
