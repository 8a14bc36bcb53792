"""`wheel`: the angle as the wheel's position, never a line across the axis at a wrap, and each
estimate against the periodic metric's own fit, whose residual it reproduces."""

from __future__ import annotations

import numpy as np
import pytest

from tests.outputs.figures.plotted import (
    ESTIMATES,
    assert_labelled,
    figure_of,
    line,
    lines,
    replayed,
    xy,
)
from tiltlog.estimation.angles import wrap_deg
from tiltlog.metrics.periodic import periodic_fit
from tiltlog.outputs.figures.kinds import Kind


@pytest.fixture(scope="module")
def wheel(recording):
    path = recording("wheel")
    trials, fig = figure_of([path], Kind.WHEEL)
    return path, trials[0], fig


def test_the_angle_is_wrapped_with_a_gap_at_each_turn(wheel):
    path, trial, fig = wheel
    _, result = replayed(path)
    angles = fig.axes[0]
    for name in ESTIMATES:
        x, y = xy(line(angles, name))
        drawn = np.isfinite(y)
        np.testing.assert_array_equal(x[drawn], result.t)
        np.testing.assert_array_equal(y[drawn], wrap_deg(result.estimates[name]))
        turns = int(np.sum(np.abs(np.diff(wrap_deg(result.estimates[name]))) > 180.0))
        assert turns >= 2 and np.count_nonzero(~drawn) == turns  # one gap per wrap
        steps = np.abs(np.diff(y))
        assert np.nanmax(steps) < 90.0  # no segment crosses the axis
    assert angles.get_ylim() == (-180.0, 180.0)
    assert_labelled(angles, x="time (s)", y="(°)")


def test_the_residual_is_the_periodic_metrics(wheel):
    path, trial, fig = wheel
    _, result = replayed(path)
    over_time, over_turn = fig.axes[1], fig.axes[2]
    for name in ESTIMATES:
        fit = result.metrics["periodic"][name]
        assert fit.kind == "rotation"
        x, residual = xy(line(over_time, name))
        assert x[0] > 2.0  # the rest before the wheel turns is not part of the fit
        assert np.sqrt(np.mean(residual**2)) == pytest.approx(fit.rms_residual_deg, rel=1e-9)
        position, again = xy(line(over_turn, name))
        np.testing.assert_array_equal(again, residual)
        assert position.min() >= -180.0 and position.max() < 180.0
    legend = [t.get_text() for t in over_turn.get_legend().get_texts()]
    acc = result.metrics["periodic"]["acc"].rms_residual_deg
    assert legend[0] == f"angle_acc: RMS {acc:.2f}°"
    assert_labelled(over_time, x="time (s)", y="(°)")
    assert_labelled(over_turn, x="fitted wheel angle (°)")
    assert "fitted rotation" in fig.get_suptitle()


def test_the_fit_of_an_oscillation_is_drawn_where_its_residual_says():
    t = np.arange(0.0, 20.0, 0.01)
    angle = (
        5.0
        + 25.0 * np.sin(2 * np.pi * 0.7 * t + 0.3)
        + np.random.default_rng(1).normal(0.0, 0.2, t.size)
    )
    fit = periodic_fit(t + 3.0, angle)  # a recording that does not start at 0 s
    residual = angle - fit.angle_at(t + 3.0)
    assert np.sqrt(np.mean(residual**2)) == pytest.approx(fit.rms_residual_deg, rel=1e-9)
    assert fit.fitted.all()


def test_a_gyro_on_the_wrong_axis_is_said_not_to_turn(recording):
    # its angle stays put: the sinusoid fitted to its drift has a tiny residual, which would
    # read as the best tracking of all
    (trial,), fig = figure_of([recording("wheel_y")], Kind.WHEEL)
    assert trial.result.metrics["periodic"]["gyro"].kind == "oscillation"
    angles, over_time, over_turn = fig.axes
    assert line(angles, "gyro")  # drawn where it is: flat, while the wheel turns
    assert not lines(over_time, "gyro") and not lines(over_turn, "gyro")
    legend = [t.get_text() for t in over_turn.get_legend().get_texts()]
    assert "angle_gyro: does not turn" in legend
