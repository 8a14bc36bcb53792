"""`tiltlog plot` as a user runs it: the figure the experiment calls for, written where it
says, --kind, one-sentence errors, and a command line that starts without matplotlib."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.recordings import record_bytes
from tests.helpers.streams import board_stream
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.recording.session import Session

PNG, SVG = b"\x89PNG\r\n\x1a\n", b"<?xml"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A static recording (simulated, 12 s) and a steps one (a board's stream, 3 s)."""
    folder = tmp_path_factory.mktemp("plot")
    simulate_to_file("static", folder / "static.mcap", options={"seed": "1", "duration": "12"})
    record_bytes(folder / "steps.mcap", board_stream(300)[0], session=Session(experiment="steps"))
    return folder


def test_the_kind_follows_the_experiment_and_the_figure_goes_beside_it(folder, tmp_path):
    shutil.copy(folder / "static.mcap", tmp_path / "static.mcap")
    done = run("plot", "static.mcap", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "Wrote the noise figure of static.mcap to static-noise.png"
    assert (tmp_path / "static-noise.png").read_bytes().startswith(PNG)
    again = run("plot", "static.mcap", cwd=tmp_path)  # the figure is there now
    assert_one_sentence_error(again, "static-noise.png already exists", "--force")


def test_kind_overrides_and_the_suffix_chooses_the_format(folder, tmp_path):
    out = tmp_path / "series.svg"
    done = run("plot", str(folder / "steps.mcap"), "--kind", "series", "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"Wrote the series figure of steps.mcap to {out}"
    assert out.read_bytes().startswith(SVG)


def test_a_suffix_tiltlog_cannot_write_is_refused_before_any_work(tmp_path):
    # the recording does not even exist: the output is checked first
    done = run("plot", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "figure.jpg"))
    assert_one_sentence_error(done, "figure.jpg has no figure suffix", ".png, .svg, .pdf")
    assert not (tmp_path / "figure.jpg").exists()


def test_recordings_of_different_experiments_need_a_kind(folder, tmp_path):
    out = tmp_path / "f.png"
    done = run("plot", str(folder / "static.mcap"), str(folder / "steps.mcap"), "-o", str(out))
    assert_one_sentence_error(done, "static.mcap is static, steps.mcap is steps", "--kind")
    assert not out.exists()


def test_an_output_that_is_an_input_is_refused(folder, tmp_path):
    recording = tmp_path / "recording.png"  # a recording under a figure's name
    shutil.copy(folder / "static.mcap", recording)
    before = recording.read_bytes()
    done = run("plot", str(recording), "-o", str(recording), "--force")
    assert_one_sentence_error(done, "is also an input of this command")
    assert recording.read_bytes() == before


def test_the_command_line_starts_without_matplotlib():
    check = 'import tiltlog.cli.app, sys; assert "matplotlib" not in sys.modules'
    subprocess.run([sys.executable, "-c", check], check=True)
    # and `tiltlog plot --help` itself: -X importtime lists every module the process imported
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "tiltlog", "plot", "--help"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 0 and "--kind" in done.stdout
    assert "tiltlog.cli.app" in done.stderr and "matplotlib" not in done.stderr
