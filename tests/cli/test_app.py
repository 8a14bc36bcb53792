"""The tiltlog command as a user runs it: a real process, exit codes, one-sentence errors."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.recordings import record_bytes
from tests.helpers.streams import board_stream
from tiltlog import __version__
from tiltlog.recording.session import Session

COMMANDS = (
    "record", "ports", "simulate", "info", "replay", "tune", "export", "recover", "plot",
    "layout", "demo", "firmware",
)  # fmt: skip


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "static.mcap"
    data, _ = board_stream(1200, truth=True)
    record_bytes(path, data, session=Session(experiment="static"))
    return path


@pytest.fixture(scope="module")
def hardware(tmp_path_factory) -> Path:
    """A recording as real hardware makes it: no truth, no reference markers."""
    path = tmp_path_factory.mktemp("cli") / "hardware.mcap"
    record_bytes(path, board_stream(300)[0], session=Session(experiment="angles"))
    return path


def test_help_lists_every_command():
    done = run("--help")
    assert done.returncode == 0
    listed = set(re.findall(r"^\s{2}(\w+)\s", done.stdout, flags=re.M))
    assert set(COMMANDS) <= listed, done.stdout


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "ports"])
def test_every_subcommand_has_help(command):
    done = run(command, "--help")
    assert done.returncode == 0, done.stderr
    assert "Usage:" in done.stdout


def test_version_and_the_script_and_module_forms_agree():
    done = run("--version")
    assert done.returncode == 0 and done.stdout.strip() == f"tiltlog {__version__}"
    script = Path(sys.executable).with_name("tiltlog")
    by_script = subprocess.run([str(script), "--version"], capture_output=True, text=True)
    assert by_script.stdout == done.stdout


def test_usage_errors_exit_2():
    done = run("replay")  # FILE... missing
    assert done.returncode == 2 and "Usage:" in done.stderr
    assert run("record", "--experiment", "spinning", "--port", "x").returncode == 2


def test_info_text_and_json(recording):
    done = run("info", str(recording))
    assert done.returncode == 0, done.stderr
    assert "samples   1200 over 11.990 s" in done.stdout and "/imu/frames" in done.stdout
    facts = json.loads(run("info", str(recording), "--json").stdout)
    assert facts["samples"] == 1200 and facts["complete"] is True
    assert facts["achieved_rate_hz"] == pytest.approx(100.0, rel=1e-6)


def test_replay_prints_the_study_table(recording):
    done = run("replay", str(recording), "--q", "0.001,0.002")
    assert done.returncode == 0, done.stderr
    assert "Experiment 1" in done.stdout and "study" in done.stdout


def _missing(tmp: Path, rec: Path) -> list[str]:
    return ["info", str(tmp / "missing.mcap")]


def _text_file(tmp: Path, rec: Path) -> list[str]:
    (tmp / "notes.mcap").write_text("not an mcap")
    return ["replay", str(tmp / "notes.mcap")]


def _cut_in_the_magic(tmp: Path, rec: Path) -> list[str]:
    (tmp / "cut.mcap").write_bytes(rec.read_bytes()[:5])
    return ["info", str(tmp / "cut.mcap")]


def _onto_a_symlink_to_the_input(tmp: Path, rec: Path) -> list[str]:
    (tmp / "link.mcap").symlink_to(rec)
    return ["replay", str(rec), "-o", str(tmp / "link.mcap"), "--force"]


# (command line built from a temporary folder and the recording, fragments of the sentence)
BAD_INPUT = {
    "missing file": (_missing, "does not exist"),
    "not an MCAP file": (_text_file, "not an MCAP file"),
    "cut inside the magic": (_cut_in_the_magic, "not an MCAP file"),
    "negative --q": (lambda t, r: ["replay", str(r), "--q", "-0.1"], "positive"),
    "bad range": (lambda t, r: ["replay", str(r), "--q", "1e-4:1e-2:x"], "not a number"),
    "unknown filter": (lambda t, r: ["replay", str(r), "--filter", "ekf"], "Unknown filter"),
    "unknown metric": (lambda t, r: ["replay", str(r), "--metrics", "speed"], "Unknown metric"),
    # a static recording (the fixture): nothing to measure a step or a period on, where an
    # empty table and a 27-million-degree amplitude were printed
    "steps on a static file": (
        lambda t, r: ["replay", str(r), "--metrics", "steps"],
        "needs a step",
    ),
    "periodic on a static file": (
        lambda t, r: ["replay", str(r), "--metrics", "periodic"],
        "needs a periodic motion",
    ),
    "--from past the end": (lambda t, r: ["replay", str(r), "--from", "99"], "--from 99 s"),
    "replay onto its input": (
        lambda t, r: ["replay", str(r), "-o", str(r), "--force"],
        "is also an input",
    ),
    "replay onto a symlink to its input": (_onto_a_symlink_to_the_input, "is also an input"),
    "recover onto its input": (
        lambda t, r: ["recover", str(r), "-o", str(r), "--force"],
        "is also an input",
    ),
    "export onto its input": (
        lambda t, r: ["export", str(r), "--csv", str(r), "--force"],
        "is also an input",
    ),
    "export into a missing folder": (
        lambda t, r: ["export", str(r), "--csv", str(t / "no" / "x.csv")],
        "does not exist",
    ),
    "record from a missing port": (
        lambda t, r: ["record", "--port", str(t / "ttyACM9"), "-o", str(t / "r.mcap")],
        "does not exist",
    ),
}


@pytest.mark.parametrize("case", BAD_INPUT)
def test_bad_input_is_one_sentence_and_exit_1(case, recording, tmp_path):
    build, fragment = BAD_INPUT[case]
    before = recording.read_bytes()
    assert_one_sentence_error(run(*build(tmp_path, recording)), fragment)
    assert recording.read_bytes() == before  # no output ever touched an input
    assert not (tmp_path / "r.mcap").exists()  # nothing recorded: no empty file left


@pytest.mark.parametrize(
    ("objective", "fragment"), [("reference", "reference angles"), ("truth", "ground truth")]
)
def test_tune_says_what_a_hardware_recording_lacks(hardware, objective, fragment):
    assert_one_sentence_error(run("tune", str(hardware), "--objective", objective), fragment)


def test_a_truncated_recording_is_recovered_not_refused(recording, tmp_path):
    cut = tmp_path / "crashed.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    done = run("info", str(cut))
    assert done.returncode == 0, done.stderr
    assert "was never finished" in done.stdout and "tiltlog recover" in done.stdout


@pytest.mark.parametrize(
    "command",
    [
        ["replay", "{rec}", "--csv", "{ro}/a.csv"],
        ["replay", "{rec}", "-o", "{ro}/a.mcap"],
        ["export", "{rec}", "--csv", "{ro}/a.csv"],
        ["recover", "{rec}", "-o", "{ro}/a.mcap"],
        ["simulate", "static", "-o", "{ro}/a.mcap"],
    ],
)
def test_a_read_only_folder_is_one_sentence_before_any_work(command, recording, tmp_path):
    """A folder made read-only, and the command run without the capabilities that let root
    ignore file modes (setpriv, as in tests/test_record_process.py): one sentence that says
    what to do, and nothing written."""
    setpriv = shutil.which("setpriv")
    assert setpriv, "setpriv (util-linux) is needed to drop root's file-mode override"
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    args = [a.format(rec=recording, ro=ro) for a in command]
    done = subprocess.run(
        [setpriv, "--bounding-set=-dac_override,-dac_read_search", "--", sys.executable]
        + ["-m", "tiltlog", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=dict(os.environ, COLUMNS="120"),
    )
    assert_one_sentence_error(done, "is read-only for you", "choose a folder you can write to")
    assert list(ro.iterdir()) == []
