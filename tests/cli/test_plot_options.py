"""`tiltlog replay --plot` and `tiltlog tune --plot` as a user runs them: the figure is written
whole in the format its suffix names, and a figure that cannot be drawn or written is one
sentence before any work."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tiltlog.cli.simulate import simulate_to_file

SWEEP = ("--q", "1e-4,1e-3", "--r", "0.01,0.1")


@pytest.fixture(scope="module")
def static(tmp_path_factory):
    path = tmp_path_factory.mktemp("plot") / "static.mcap"
    simulate_to_file("static", path, options={"seed": "1", "duration": "12"})
    return path


def test_replay_writes_the_sweep_figure_and_json_stays_one_document(static, tmp_path):
    out = tmp_path / "sweep.svg"
    done = run("replay", str(static), *SWEEP, "--json", "--plot", str(out))
    assert done.returncode == 0, done.stderr
    assert len(json.loads(done.stdout)["trials"][0]["kalman"]) == 4
    assert out.read_bytes().startswith(b"<?xml")
    assert [p.name for p in tmp_path.iterdir()] == ["sweep.svg"]  # no temporary file left


def test_tune_draws_the_trade_off_even_when_nothing_wins(static, tmp_path):
    out = tmp_path / "tune.png"
    done = run("tune", str(static), "--q", "1e-3,1e-2", "--q-bias", "0.003", "--r", "0.03",
               "--no-refine", "--max-settling", "0.01", "--plot", str(out))  # fmt: skip
    assert_one_sentence_error(done, "No configuration found responds within 0.01 s")
    assert "Trade-off (Pareto front" in done.stdout
    assert done.stdout.rstrip().endswith(f"Wrote {out}")
    assert out.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--plot", "{tmp}/sweep.jpg", *SWEEP), "end it in .png, .svg, .pdf."),
        (("--plot", "{tmp}/one.png"), "each Kalman parameter has a single value; give --q"),
        (("--plot", "{tmp}/x.png", "--csv", "{tmp}/./x.png", "--force", *SWEEP),
         "is given to both --csv and --plot; give each output its own file"),
        (("-o", "{tmp}/x.mcap", "--csv", "{tmp}/x.mcap", "--force"),
         "is given to both --output and --csv"),
        (("--plot", "{tmp}/three.png", *SWEEP, "--q-bias", "0.001,0.01"),
         "--q, --q-bias and --r all have several values; give one of them a single value"),
    ],
)  # fmt: skip
def test_replay_refuses_a_figure_it_cannot_draw_or_write_before_any_work(
    static, tmp_path, args, fragment
):
    done = run("replay", str(static), *(a.format(tmp=tmp_path) for a in args))
    assert_one_sentence_error(done, fragment)
    assert done.stdout == ""  # nothing was replayed
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [("replay", *SWEEP), ("tune", "--no-refine")])
def test_the_figure_is_never_one_of_the_recordings(static, tmp_path, command):
    named = tmp_path / "rec.png"  # a recording whose name a figure could have
    shutil.copy(static, named)
    done = run(command[0], str(named), *command[1:], "--plot", str(tmp_path / "." / "rec.png"),
               "--force")  # fmt: skip
    assert_one_sentence_error(done, "is also an input of this command")
    assert done.stdout == ""
    assert named.read_bytes() == static.read_bytes()


def test_the_checks_before_any_work_do_not_load_matplotlib():
    """The command line imports the figure modules to check --plot before the work; only
    drawing loads matplotlib (~1 s), so a refused figure, or no figure, costs nothing."""
    code = (
        "import sys, tiltlog.cli.app, tiltlog.outputs.figures.sweep, "
        "tiltlog.outputs.figures.tradeoff; print('matplotlib' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, timeout=60)  # fmt: skip
    assert done.stdout.strip() == "False"
