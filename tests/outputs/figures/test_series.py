"""`series`: every line is the estimate it names, with the truth, holds and markers drawn where
the recording has them."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers.recordings import record_with_markers
from tests.helpers.streams import board_stream
from tests.outputs.figures.plotted import (
    ESTIMATES,
    assert_labelled,
    figure_of,
    line,
    lines,
    replayed,
    xy,
)
from tiltlog.outputs.figures.kinds import Kind
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session

NAMES = {
    "acc": "angle_acc",
    "gyro": "angle_gyro",
    "kalman": "angle_kalman",
    "board": "board kalman",
}
# (after sample, label, reference angle): a hold at 20°, a plain marker, a second hold at 20°
MARKERS = [(299, "hold 20", 20.0), (699, "jolt", None), (999, "again", 20.0)]


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """A recording as a board makes it: no truth, markers set while recording."""
    path = tmp_path_factory.mktemp("series") / "board.mcap"
    record_with_markers(path, board_stream(1500, angle_deg=20.0)[0], MARKERS,
                        session=Session(experiment="free"))  # fmt: skip
    return path


def span(ax, patch) -> tuple[float, float]:
    """The data x range an axvspan covers (a Polygon or a Rectangle, by matplotlib version)."""
    box = patch.get_window_extent()
    return tuple(ax.transData.inverted().transform([[box.x0, 0.0], [box.x1, 0.0]])[:, 0])


def test_each_line_is_its_estimate_and_the_truth_is_the_recordings(recording):
    path = recording("steps")
    (trial,), fig = figure_of([path], Kind.SERIES)
    inputs, result = replayed(path)
    (ax,) = fig.axes
    for name in ESTIMATES:
        drawn = line(ax, name)
        x, y = xy(drawn)
        np.testing.assert_array_equal(x, result.t)
        np.testing.assert_array_equal(y, result.estimates[name])
        assert drawn.get_label() == NAMES[name]
    np.testing.assert_array_equal(xy(line(ax, "truth"))[1], inputs.truth)
    # holds shaded where the simulator's truth stands still, each named by its angle
    shaded = [span(ax, p) for p in ax.patches if p.get_gid() == "hold"]
    assert len(shaded) == len(inputs.holds) == 4
    for (start, end), hold in zip(shaded, inputs.holds):
        assert (start, end) == pytest.approx((hold.start_s, min(hold.end_s, result.t[-1])))
    assert [t.get_text() for t in ax.texts] == ["0°", "30°", "45°", "60°"]
    assert not lines(ax, "marker")  # a simulated recording has none
    assert_labelled(ax, x="time (s)", y="angle (°)")
    assert fig.get_suptitle().startswith("Experiment 4 — steps between fixed angles, trial 1 (")


def test_markers_are_vertical_lines_and_references_are_drawn_without_truth(board):
    (trial,), fig = figure_of([board], Kind.SERIES)
    (ax,) = fig.axes
    markers = open_recording(board).load_markers()
    assert [xy(m)[0][0] for m in lines(ax, "marker")] == [m.device_time_s for m in markers]
    assert {"hold 20", "jolt", "again"} <= {t.get_text().strip() for t in ax.texts}
    assert not lines(ax, "truth")
    # no truth: the reference angle across each marker's hold, to the recording's end
    references = [c for c in ax.collections if c.get_gid() == "reference"]
    segments = [tuple(map(tuple, s)) for c in references for s in c.get_segments()]
    holds = trial.inputs.holds
    assert [h.reference_deg for h in holds] == [20.0, 20.0]
    assert segments == [((h.start_s, 20.0), (min(h.end_s, trial.end_s), 20.0)) for h in holds]
    assert fig.get_suptitle().startswith("Free recording, trial 1 (board.mcap)")


def test_a_wheel_is_drawn_continuous_and_says_so(recording):
    (trial,), fig = figure_of([recording("wheel")], Kind.SERIES)
    (ax,) = fig.axes
    for name in ESTIMATES:
        y = xy(line(ax, name))[1]
        assert y.max() > 360.0  # it turned more than once ...
        assert np.max(np.abs(np.diff(y))) < 30.0  # ... without a jump of a turn anywhere
    assert ax.get_ylabel() == "angle, unwrapped (°)"


def test_several_recordings_are_one_panel_each(recording):
    trials, fig = figure_of([recording("static"), recording("static2")], Kind.SERIES)
    assert len(fig.axes) == 2
    for trial, ax in zip(trials, fig.axes):
        np.testing.assert_array_equal(xy(line(ax, "kalman"))[1], trial.result.estimates["kalman"])
        assert ax.get_title(loc="left") == trial.title
    # both say trial 1, so they are named by their files, as the replay tables name them
    assert [t.name for t in trials] == ["static.mcap", "static2.mcap"]
    assert fig.get_suptitle() == "Experiment 1 — static, short, 2 trials: angle against time"
