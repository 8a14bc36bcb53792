"""The tiltlog command as a user runs it: a real process, exit codes, one-sentence errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.streams_for_recording import board_stream
from tests.test_recording_writer import record_bytes
from tiltlog.recording.session import Session

@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "static.mcap"
    data, _ = board_stream(1200, truth=True)
    record_bytes(path, data, session=Session(experiment="static"))
    return path


def test_help_lists_every_command():
    done = run("--help")
    assert done.returncode == 0
    for command in (
        "record",
        "ports",
        "simulate",
        "info",
        "replay",
        "tune",
        "export",
        "demo",
        "firmware",
    ):
        assert command in done.stdout


@pytest.mark.parametrize("command", ["record", "replay", "info", "export", "tune", "simulate"])
def test_every_subcommand_has_help(command):
    done = run(command, "--help")
    assert done.returncode == 0, done.stderr
    assert "Usage:" in done.stdout


def test_info_text_and_json(recording):
    done = run("info", str(recording))
    assert done.returncode == 0, done.stderr
    assert "samples   1200 over 11.990 s" in done.stdout and "/imu/frames" in done.stdout
    import json

    facts = json.loads(run("info", str(recording), "--json").stdout)
    assert facts["samples"] == 1200 and facts["complete"] is True
    assert facts["achieved_rate_hz"] == pytest.approx(100.0, rel=1e-6)


def test_replay_prints_the_study_table(recording):
    done = run("replay", str(recording), "--q", "0.001,0.002")
    assert done.returncode == 0, done.stderr
    assert "Experiment 1" in done.stdout and "study" in done.stdout


def test_bad_input_is_one_sentence(recording, tmp_path):
    assert_one_sentence_error(run("info", str(tmp_path / "missing.mcap")), "does not exist")
    text = tmp_path / "notes.mcap"
    text.write_text("not an mcap")
    assert_one_sentence_error(run("replay", str(text)), "not an MCAP file")
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(recording.read_bytes()[:5])
    assert_one_sentence_error(run("info", str(truncated)), "not an MCAP file")
    assert_one_sentence_error(run("replay", str(recording), "--q", "-0.1"), "positive")
    assert_one_sentence_error(run("replay", str(recording), "--q", "1e-4:1e-2:x"), "not a number")
    assert_one_sentence_error(run("replay", str(recording), "--filter", "ekf"), "Unknown filter")
    assert_one_sentence_error(run("replay", str(recording), "--metrics", "speed"), "Unknown metric")
    hardware = tmp_path / "hardware.mcap"  # no truth, no markers
    record_bytes(hardware, board_stream(300)[0], session=Session(experiment="angles"))
    assert_one_sentence_error(
        run("tune", str(hardware), "--objective", "reference"), "reference angles"
    )
    assert_one_sentence_error(run("tune", str(hardware), "--objective", "truth"), "ground truth")
    assert_one_sentence_error(
        run("export", str(recording), "--csv", str(tmp_path / "no" / "x.csv")), "does not exist"
    )
    assert_one_sentence_error(
        run("record", "--port", str(tmp_path / "ttyACM9"), "-o", str(tmp_path / "r.mcap")),
        "does not exist",
    )
    assert not (tmp_path / "r.mcap").exists()  # nothing recorded: no empty file left


def test_a_truncated_recording_is_recovered_not_refused(recording, tmp_path):
    cut = tmp_path / "crashed.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    done = run("info", str(cut))
    assert done.returncode == 0, done.stderr
    assert "was not closed" in done.stdout
