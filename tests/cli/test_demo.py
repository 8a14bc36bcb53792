"""`tiltlog demo`, the README's main job, as a user runs it: its table, its files, and its
figures checked against the study's metric computed independently from the CSV it leaves."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.realclients import check_mcap
from tiltlog.experiments import Experiment


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> tuple[Path, str]:
    folder = tmp_path_factory.mktemp("demo") / "out"
    done = run("demo", "--folder", str(folder), "--trials", "1", timeout=600)
    assert done.returncode == 0, done.stderr
    return folder, done.stdout


def _row(stdout: str, label: str) -> list[float]:
    line = next(line for line in stdout.splitlines() if line.strip().startswith(label))
    return [float(x) for x in line[len(line) - 24 :].split()]


def test_it_prints_every_experiment_and_the_studys_figures_beside_its_own(demo):
    _, stdout = demo
    for experiment in Experiment.study():
        assert f"{experiment.title}: 1 trial" in stdout
    for experiment in (Experiment.STATIC, Experiment.LONG):
        study = experiment.study_noise_deg
        short = experiment.title.replace("Experiment", "Exp").replace(" —", "")
        assert _row(stdout, f"{short} (study)") == [study["acc"], study["gyro"], study["kalman"]]
        ours = _row(stdout, f"{short} (tiltlog)")
        assert all(0 < v < 1 for v in ours)


def test_it_leaves_the_recordings_a_csv_and_a_replayed_mcap_foxglove_opens(demo):
    folder, stdout = demo
    names = {p.name for p in folder.iterdir()}
    assert {f"{e.value}-trial1.mcap" for e in Experiment.study()} <= names
    assert {"static-trial1.csv", "wheel-trial1-replay.mcap"} <= names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left behind
    report = check_mcap(folder / "wheel-trial1-replay.mcap")
    topics = {c["topic"] for c in report["channels"]}
    assert "/replay/kalman" in topics and "/tilt" in topics
    assert f"are in {folder}/." in stdout


def test_its_acc_noise_is_the_studys_metric_computed_from_its_own_csv(demo):
    """Exp 1's acc figure, recomputed here from the CSV: the sample std (R's sd) of the
    accelerometer angle after the Kalman start-up, Tukey outliers (1.5 IQR, R's quantile type 7)
    left out."""
    folder, stdout = demo
    table = pd.read_csv(folder / "static-trial1.csv")
    facts = json.loads(run("replay", str(folder / "static-trial1.mcap"), "--json").stdout)
    settled_s = facts["trials"][0]["noise_from_s"]["acc"]  # the board filter's start-up
    acc = table.loc[table["time_s"] >= settled_s - 1e-9, "angle_acc_deg"]
    q1, q3 = acc.quantile(0.25), acc.quantile(0.75)
    fence = 1.5 * (q3 - q1)
    kept = acc[(acc >= q1 - fence) & (acc <= q3 + fence)]
    assert len(kept) < len(acc)  # there were outliers to leave out
    expected = float(np.std(kept.to_numpy(), ddof=1))
    printed = _row(stdout, "Exp 1 static, short (tiltlog)")[0]
    assert printed == pytest.approx(expected, abs=0.0005)
    # the Exp 1 table says the same, after its window's start ("from s")
    assert re.search(rf"angle_acc\s+{settled_s:.1f}\s+{expected:.3f}\s", stdout)


def test_a_second_run_does_not_overwrite_the_folder_without_force(demo):
    folder, _ = demo
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    assert_one_sentence_error(run("demo", "--folder", str(folder)), "already holds files")
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before
