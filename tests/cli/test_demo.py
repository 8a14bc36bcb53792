"""`tiltlog demo`, the README's main job, as a user runs it: its table, its files, and its
figures checked against the study's metric computed independently from the CSV it leaves.

One run per profile: the default (``study``) as a user first sees it, and ``--profile
datasheet --verbose`` with every table replay makes."""

from __future__ import annotations

import errno
import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.helpers.cli import TILTLOG, assert_one_sentence_error, run
from tests.helpers.realclients import check_mcap
from tests.helpers.recordings import wait_for
from tiltlog.experiments import Experiment
from tiltlog.outputs import foxglove_layout


def _demo(tmp_path_factory, *options: str) -> tuple[Path, str]:
    folder = tmp_path_factory.mktemp("demo") / "out"
    done = run("demo", "--folder", str(folder), "--trials", "1", *options, timeout=600)
    assert done.returncode == 0, done.stderr
    return folder, done.stdout


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> tuple[Path, str]:
    return _demo(tmp_path_factory)


@pytest.fixture(scope="module")
def datasheet_demo(tmp_path_factory) -> tuple[Path, str]:
    return _demo(tmp_path_factory, "--profile", "datasheet", "--verbose")


def _row(stdout: str, label: str) -> list[float]:
    line = next(line for line in stdout.splitlines() if line.strip().startswith(label))
    return [float(x) for x in line[len(line) - 24 :].split()]


def _table_rows(stdout: str) -> dict[tuple[int, str], str]:
    """The closing table's rows: (experiment number, finding) -> its tiltlog column."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("The study beside tiltlog"))
    header = lines[start + 1]
    cut = {name: header.index(name) for name in ("finding", "study", "tiltlog", "agrees")}
    rows, number = {}, None
    for line in lines[start + 3 :]:
        if not line.strip() or " findings agree." in line:
            break
        number = (
            int(line[: cut["finding"]].split()[0]) if line[: cut["finding"]].strip() else number
        )
        finding = line[cut["finding"] : cut["study"]].strip()
        rows[(number, finding)] = line[cut["tiltlog"] : cut["agrees"]].strip()
    return rows


def test_its_first_line_names_the_profile_and_keeps_the_other_one_option_away(demo, datasheet_demo):
    assert demo[1].splitlines()[0] == (
        "Profile study: the study's bench, fitted to the study's table; or --profile datasheet."
    )
    assert datasheet_demo[1].splitlines()[0].startswith("Profile datasheet: the MPU6050 datasheet")
    assert datasheet_demo[1].splitlines()[0].endswith("; or --profile study (the default).")
    assert "(profile study, 1 trial per experiment)" in demo[1]
    assert "(profile datasheet, 1 trial per experiment)" in datasheet_demo[1]


@pytest.mark.parametrize(
    ("profile", "fixture"), [("study", "demo"), ("datasheet", "datasheet_demo")]
)
def test_each_trial_was_simulated_on_the_profile_named_with_its_trial_number(
    profile, fixture, request
):
    folder, _ = request.getfixturevalue(fixture)
    facts = json.loads(run("info", str(folder / "angles-trial1.mcap"), "--json").stdout)
    assert facts["session"]["scenario"] == (
        f"sim://angles?speed=max&seed=1&profile={profile}&trial=1"
    )


def test_its_output_fits_two_screens_and_puts_all_five_experiments_in_one_table(demo):
    _, stdout = demo
    lines = stdout.splitlines()
    assert len(lines) <= 48 and max(len(line) for line in lines) <= 100
    assert "Noise: standard deviation" not in stdout  # the full report is --verbose's
    rows = _table_rows(stdout)
    assert {number for number, _ in rows} == {1, 2, 3, 4, 5}
    for number, finding in [(1, "acc std °"), (2, "gyro std 120 s > 30 s"),
                            (3, "restart adds to error"), (4, "Kalman settling > 0.3 s"),
                            (5, "gyro ±z (⊥ board)")]:  # fmt: skip
        assert (number, finding) in rows
    # Exp 3 both ways: the study's procedure (restarted at each hold) and the continuous filter,
    # and what the restart adds: the first minus the second, angle by angle
    errors = {}
    for finding in ("restart adds to error", "… error, restarted", "… error, not restarted"):
        values = [float(v) for v in rows[(3, finding)].removesuffix(" °").split()]
        assert len(values) == 4 and all(abs(v) < 2 for v in values)  # 0, 30, 45, 60°
        errors[finding] = values
    for added, restarted, continuous in zip(*errors.values()):
        assert added == pytest.approx(restarted - continuous, abs=0.011)  # each rounded to 0.01


def test_verbose_puts_every_table_and_the_noise_figures_before_the_closing_table(datasheet_demo):
    _, stdout = datasheet_demo
    for experiment in Experiment.study():
        assert f"{experiment.title}: 1 trial" in stdout
    closing = stdout.index("The study beside tiltlog")
    assert stdout.index("The study's noise figures") < closing
    rows = _table_rows(stdout)
    for experiment in (Experiment.STATIC, Experiment.LONG):
        study = experiment.study_noise_deg
        short = experiment.title.replace("Experiment", "Exp").replace(" —", "")
        assert _row(stdout, f"{short} (study)") == [study["acc"], study["gyro"], study["kalman"]]
        ours = _row(stdout, f"{short} (tiltlog)")
        assert all(0 < v < 1 for v in ours)
        # the closing table's figures are the same numbers (one definition)
        for value, finding in zip(ours, ("acc std °", "gyro std °", "Kalman std °")):
            assert float(rows[(experiment.number, finding)].split()[0]) == value
    # Exp 3's continuous errors are those of its accuracy table (angle_kalman, the last column)
    lines = stdout.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Accuracy: mean of each hold"))
    table = [line.split() for line in lines[at + 3 : at + 7]]
    assert [row[0] for row in table] == ["0", "30", "45", "60"]
    errors = [float(row[-3]) for row in table]  # "0.181 ± 0.029": the mean error
    assert [float(v) for v in rows[(3, "… error, not restarted")].removesuffix(" °").split()] == (
        pytest.approx(errors, abs=0.0051)  # the closing table rounds to 2 decimals
    )


def test_an_unknown_profile_is_one_sentence(tmp_path):
    done = run("demo", "--folder", str(tmp_path / "out"), "--profile", "bench")
    assert_one_sentence_error(done, "--profile must be datasheet or study, not 'bench'.")
    assert not (tmp_path / "out").exists()


def test_it_leaves_the_recordings_a_csv_and_a_replayed_mcap_foxglove_opens(demo):
    folder, stdout = demo
    names = {p.name for p in folder.iterdir()}
    assert {f"{e.value}-trial1.mcap" for e in Experiment.study()} <= names
    assert {"static-trial1.csv", "wheel-trial1-replay.mcap"} <= names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left behind
    report = check_mcap(folder / "wheel-trial1-replay.mcap")
    topics = {c["topic"] for c in report["channels"]}
    assert "/replay/kalman" in topics and "/tilt" in topics
    assert f"are in\n{folder}/." in stdout  # the folder on a line of its own


def test_it_ends_by_naming_its_figures_and_its_layout(demo):
    folder, stdout = demo
    figures = [f"{e.value}.png" for e in Experiment.study()]
    assert stdout.splitlines()[-3] == "Figures: " + ", ".join(figures) + "."
    assert stdout.splitlines()[-2].startswith("Next: tiltlog info FILE")
    for name in figures:  # each the study's figure of that experiment's kind
        assert (folder / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert "tiltlog-layout.json\n(for Foxglove: Layouts → Import from file…)" in stdout
    # the layout tiltlog layout writes, in the form Foxglove imports
    assert (folder / "tiltlog-layout.json").read_text() == foxglove_layout.layout_json()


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
    printed = float(_table_rows(stdout)[(1, "acc std °")].split()[0])
    assert printed == pytest.approx(expected, abs=0.0005)


def test_verbose_prints_the_same_acc_noise_in_exp_1s_table(datasheet_demo):
    """The Exp 1 table of --verbose, from the CSV as above: after its window's start ("from
    s")."""
    folder, stdout = datasheet_demo
    table = pd.read_csv(folder / "static-trial1.csv")
    facts = json.loads(run("replay", str(folder / "static-trial1.mcap"), "--json").stdout)
    settled_s = facts["trials"][0]["noise_from_s"]["acc"]
    acc = table.loc[table["time_s"] >= settled_s - 1e-9, "angle_acc_deg"]
    q1, q3 = acc.quantile(0.25), acc.quantile(0.75)
    fence = 1.5 * (q3 - q1)
    expected = float(np.std(acc[(acc >= q1 - fence) & (acc <= q3 + fence)].to_numpy(), ddof=1))
    assert re.search(rf"angle_acc\s+{settled_s:.1f}\s+{expected:.3f}\s", stdout)
    assert _row(stdout, "Exp 1 static, short (tiltlog)")[0] == pytest.approx(expected, abs=5e-4)


def test_a_second_run_does_not_overwrite_the_folder_without_force(demo):
    folder, _ = demo
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    assert_one_sentence_error(run("demo", "--folder", str(folder)), "already holds files")
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


# ---- stopped part-way, and a folder it cannot write ----


def _temporary_of(folder: Path, name: str) -> bool:
    return folder.is_dir() and any(
        p.name.startswith(f".{name}.") and p.name.endswith(".tmp") for p in folder.iterdir()
    )


@pytest.mark.parametrize(
    ("sig", "by", "code"), [(signal.SIGINT, "Ctrl-C", 130), (signal.SIGTERM, "SIGTERM", 143)]
)
def test_a_signal_stops_the_demo_and_no_trial_cut_short_is_counted_or_kept(tmp_path, sig, by, code):
    folder = tmp_path / "out"
    proc = subprocess.Popen(
        [*TILTLOG, "demo", "--folder", str(folder), "--trials", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # the first trial done, the second being recorded
    wait_for(lambda: _temporary_of(folder, "long-trial1.mcap"), "the second trial", timeout=120)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert out == ""  # no table, no comparison with the study
    assert "Traceback" not in err
    (line,) = err.splitlines()
    assert line.startswith(f"tiltlog: Stopped by {by}; the demo's table was not made: ")
    assert "1 of 5 trials were recorded and replayed whole" in line
    assert sorted(p.name for p in folder.iterdir()) == ["static-trial1.mcap"]
    facts = json.loads(run("info", str(folder / "static-trial1.mcap"), "--json").stdout)
    assert facts["complete"] is True and facts["samples"] > 0


def _refuse(monkeypatch, method: str) -> None:
    def refused(self, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, method, refused)


@pytest.mark.parametrize(
    ("method", "fragment"),
    [
        ("mkdir", "The demo cannot make its folder tiltlog-demo (Permission denied)"),
        ("iterdir", "The demo cannot make its folder tiltlog-demo (Permission denied)"),
    ],
)
def test_a_folder_it_cannot_write_is_one_sentence(tmp_path, monkeypatch, capsys, method, fragment):
    """A read-only working directory: root ignores file modes here, so the refusal a user
    would meet is made by hand (Path.mkdir, or reading an existing folder, raise EACCES)."""
    from tiltlog.cli import main

    monkeypatch.chdir(tmp_path)
    if method == "iterdir":
        (tmp_path / "tiltlog-demo").mkdir()
    _refuse(monkeypatch, method)
    monkeypatch.setattr(sys, "argv", ["tiltlog", "demo", "--trials", "1"])
    with pytest.raises(SystemExit) as exited:
        main()
    assert exited.value.code == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.splitlines()
    assert line.startswith("tiltlog: ") and fragment in line and "--folder" in line


def test_files_it_cannot_write_in_its_folder_are_one_sentence_naming_them(
    tmp_path, monkeypatch, capsys
):
    """Files refused in the folder (as on a read-only one): the sentence names the recording,
    not the temporary file it was being written through."""
    from tiltlog.cli import main

    monkeypatch.chdir(tmp_path)
    real_open = Path.open

    def refused(self, mode="r", *args, **kwargs):
        if "w" in mode and self.parent.name == "tiltlog-demo":
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real_open(self, mode, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refused)
    monkeypatch.setattr(sys, "argv", ["tiltlog", "demo", "--trials", "1"])
    with pytest.raises(SystemExit) as exited:
        main()
    assert exited.value.code == 1
    (line,) = capsys.readouterr().err.splitlines()
    target = Path("tiltlog-demo") / "static-trial1.mcap"
    assert line == (
        f"tiltlog: {target} cannot be written: Permission denied; choose a folder you can write to."
    )
    assert list((tmp_path / "tiltlog-demo").iterdir()) == []
