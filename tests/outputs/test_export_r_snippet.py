"""The R in docs/export.md runs, with real Rscript, on every kind of CSV tiltlog writes: with the
marker columns (a session with markers), without them (every plain hardware recording), and
with them all NA (asked for with --topics on a recording that has none)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.helpers.realclients import rscript
from tests.helpers.recordings import record_bytes, record_with_markers
from tests.helpers.streams import board_stream
from tiltlog.outputs.export import ExportOptions, export_csv
from tiltlog.recording.session import Session

ROOT = Path(__file__).resolve().parents[2]
N = 400  # 4 s at 100 Hz


def _snippet() -> str:
    doc = (ROOT / "docs" / "export.md").read_text(encoding="utf-8")
    snippets = re.findall(r"```r\n(.*?)```", doc, flags=re.S)
    assert len(snippets) == 1, "docs/export.md should hold one ```r snippet"
    return snippets[0]


def _run_snippet(folder: Path) -> str:
    script = folder / "snippet.R"
    script.write_text(_snippet(), encoding="utf-8")
    done = subprocess.run(
        [rscript(), str(script)], cwd=folder, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def _sds(stdout: str) -> list[float]:
    """The three standard deviations sapply(…, sd) prints: a line of names, a line of values."""
    lines = stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.split()[:1] == ["angle_acc_deg"])
    return [float(v) for v in lines[header + 1].split()]


def _expected_sds(csv: Path) -> list[float]:
    d = pd.read_csv(csv)
    settled = d[d["time_s"] >= 2]
    names = ["angle_acc_deg", "angle_gyro_deg", "angle_board_kalman_deg"]
    return [float(np.std(settled[n], ddof=1)) for n in names]  # R's sd: n - 1


@pytest.fixture
def hardware_csv(tmp_path):
    """A recording like a real board's: no truth, no markers, so no marker columns."""
    data, _ = board_stream(N)
    path = tmp_path / "hw.mcap"
    record_bytes(path, data, session=Session(experiment="static"))
    return path


def test_the_snippet_runs_on_a_csv_without_marker_columns(hardware_csv, tmp_path):
    export_csv(hardware_csv, tmp_path / "trial.csv")
    header = (tmp_path / "trial.csv").read_text().split("\n", 1)[0].split(",")
    assert "reference_angle_deg" not in header and "marker" not in header
    out = _run_snippet(tmp_path)
    # the noise figures are R's sd of the settled rows, as numpy computes them (n - 1)
    np.testing.assert_allclose(_sds(out), _expected_sds(tmp_path / "trial.csv"), rtol=1e-6)
    assert "reference_angle_deg" not in out  # nothing about references it does not have


def test_the_snippet_runs_on_all_na_marker_columns(hardware_csv, tmp_path):
    export_csv(
        hardware_csv, tmp_path / "trial.csv", options=ExportOptions(topics=("tilt", "markers"))
    )
    d = pd.read_csv(tmp_path / "trial.csv")
    assert d["reference_angle_deg"].isna().all() and d["marker"].isna().all()
    out = _run_snippet(tmp_path)
    np.testing.assert_allclose(_sds(out), _expected_sds(tmp_path / "trial.csv"), rtol=1e-6)
    assert "<0 rows>" in out  # the (empty) table of markers, and no aggregate of nothing


def test_the_snippet_runs_on_a_csv_with_markers(tmp_path):
    data, _ = board_stream(N, truth=True)  # rests at 30°
    path = tmp_path / "trial.mcap"
    record_with_markers(path, data, [(99, "hold 30", 30.0), (199, "jolt", None)])
    export_csv(path, tmp_path / "trial.csv")
    out = _run_snippet(tmp_path)
    np.testing.assert_allclose(_sds(out), _expected_sds(tmp_path / "trial.csv"), rtol=1e-6)
    assert "hold 30" in out and "jolt" in out
    d = pd.read_csv(tmp_path / "trial.csv")
    held = d[d["reference_angle_deg"].notna()]
    expected = held.groupby("reference_angle_deg")["angle_board_kalman_deg"].mean()
    ((reference, mean),) = expected.items()
    assert reference == 30.0
    # aggregate() prints "reference_angle_deg angle_board_kalman_deg" and a row "1  30  <mean>"
    row = re.search(r"^\s*1\s+30\s+(\S+)\s*$", out, flags=re.M)
    assert row is not None, out
    assert float(row.group(1)) == pytest.approx(mean, rel=1e-6)
