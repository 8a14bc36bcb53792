"""`accuracy`: each point is the accuracy metric's error of one hold, its bar the std while
holding, over the holds the metric scored."""

from __future__ import annotations

import numpy as np
import pytest

from tests.outputs.figures.plotted import (
    ESTIMATES,
    assert_labelled,
    axes_with,
    figure_of,
    line,
    replayed,
    xy,
)
from tiltlog.outputs.figures.kinds import Kind


@pytest.fixture(scope="module")
def angles(recording):
    path = recording("angles")
    trials, fig = figure_of([path], Kind.ACCURACY)
    return path, trials[0], fig


def errors_axes(fig):
    return next(ax for ax in fig.axes if ax.get_xlabel() == "reference angle (°)")


def test_each_point_is_a_holds_error_and_each_bar_its_std(angles):
    path, trial, fig = angles
    _, result = replayed(path)
    ax = errors_axes(fig)
    for name in ESTIMATES:
        holds = result.metrics["accuracy"][name]
        assert [h.hold.reference_deg for h in holds] == [0.0, 30.0, 45.0, 60.0]
        x, y = xy(line(ax, name))
        np.testing.assert_array_equal(y, [h.error_deg for h in holds])
        # side by side: each estimate moved by the same little bit off the reference angle
        shift = x - [h.hold.reference_deg for h in holds]
        assert np.ptp(shift) < 1e-9 and abs(shift[0]) < 2.0
        (bars,) = [c for c in ax.containers if c.lines[0].get_gid() == name]
        half = [(s[1][1] - s[0][1]) / 2 for s in bars.lines[2][0].get_segments()]
        np.testing.assert_allclose(half, [h.std_deg for h in holds], rtol=1e-12)
    assert list(ax.get_xticks()) == [0.0, 30.0, 45.0, 60.0]
    assert_labelled(ax, x="(°)", y="(°)")


def test_the_series_shades_the_holds_the_metric_scored(angles):
    path, trial, fig = angles
    _, result = replayed(path)
    (series,) = axes_with(fig, "truth")
    scored = [h.hold for h in result.metrics["accuracy"]["kalman"]]
    shaded = [p for p in series.patches if p.get_gid() == "hold"]
    assert len(shaded) == len(scored) == 4
    assert [t.get_text() for t in series.texts] == ["0°", "30°", "45°", "60°"]
    np.testing.assert_array_equal(xy(line(series, "acc"))[1], result.estimates["acc"])
    assert_labelled(series, x="time (s)", y="angle (°)")
    assert fig.get_suptitle().startswith("Experiment 3 — fixed angles, trial 1 (angles.mcap)")
    legend = [t.get_text() for t in errors_axes(fig).get_legend().get_texts()]
    assert legend == ["angle_acc", "angle_gyro", "angle_kalman", "board kalman", "hold",
                      "truth (simulator)"]  # fmt: skip
