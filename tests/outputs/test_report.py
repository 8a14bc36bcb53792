"""The replay report: how trials are named, and the default and best configurations marked."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.helpers.recordings import record_bytes
from tests.helpers.streams import board_stream
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.kalman import KalmanConfig
from tiltlog.outputs.report import format_results
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.replay import ReplayOptions, prepare, replay_recording


@pytest.fixture(scope="module")
def same_trial(tmp_path_factory):
    """Three files that all say trial 1 (as three plain `tiltlog record` runs do)."""
    folder = tmp_path_factory.mktemp("report")
    paths = []
    for k in range(3):
        data, _ = board_stream(1200, truth=True, angle_deg=5.0 * k)
        path = folder / f"bench-{k}.mcap"
        record_bytes(path, data, session=Session(experiment="static", trial=1))
        paths.append(path)
    return paths


def test_trials_with_the_same_number_are_named_by_file(same_trial):
    results = [replay_recording(prepare(open_recording(p))) for p in same_trial]
    text = format_results(results)
    assert "trial 1" not in text
    noise_header = next(line for line in text.splitlines() if line.strip().startswith("signal"))
    assert re.findall(r"bench-\d\.mcap", noise_header) == [p.name for p in same_trial]
    for p in same_trial:
        assert f"  {p.name}: host replay of the board's filter" in text


def test_a_sweep_marks_the_default_and_the_best_configuration(same_trial):
    grid = kalman_grid("0.0005,0.001,0.003", "0.003,0.03", None)
    results = [
        replay_recording(prepare(open_recording(p)), ReplayOptions(configs=grid))
        for p in same_trial
    ]
    text = format_results(results)
    rows = {
        line.split("  ")[1].strip(): line
        for line in text.split("Noise:")[1].split("\n\n")[0].splitlines()
        if "kalman q=" in line
    }
    # the best by hand: the least mean std (IQR) over the three trials
    means = {
        label: np.mean([r.metrics["noise"][label].std_iqr for r in results])
        for label in results[0].labels
    }
    best = min(means, key=means.get)
    default = results[0].labels[grid.index(KalmanConfig())]
    marked = {name: line for name, line in rows.items() if "(" in name}
    assert any("best" in name and best.replace("kalman[", "kalman ").rstrip("]") in name
               for name in marked), marked  # fmt: skip
    assert any("default" in name and default.replace("kalman[", "kalman ").rstrip("]") in name
               for name in marked), marked  # fmt: skip
    assert len(marked) <= 2


def test_a_log_sweep_through_the_default_marks_it(same_trial):
    """np.geomspace(0.003, 0.3, 5)[2] is 0.03000000000000001: still the default's R."""
    grid = kalman_grid(None, None, "0.003:0.3:5log")
    assert grid[2].r_measure != KalmanConfig().r_measure  # the rounding this is about
    result = replay_recording(prepare(open_recording(same_trial[0])), ReplayOptions(configs=grid))
    noise = format_results([result]).split("Noise:")[1].split("\n\n")[0]
    (marked,) = [line for line in noise.splitlines() if "default" in line]
    assert "r=0.03" in marked
    assert [c.is_default for c in grid] == [False, False, True, False, False]
    assert not KalmanConfig(r_measure=0.03 * (1 + 1e-6)).is_default  # a real difference
