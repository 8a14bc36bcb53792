"""`noise`: the series over replay's own noise windows, and histograms of exactly the samples
the noise metric counts, its outliers apart."""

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
from tiltlog.kalman import KalmanConfig
from tiltlog.outputs.figures.kinds import Kind
from tiltlog.replay import noise_windows

TITLES = {
    "acc": "angle_acc",
    "gyro": "angle_gyro",
    "kalman": "angle_kalman",
    "board": "board kalman",
}


@pytest.fixture(scope="module")
def static(recording):
    path = recording("static")
    trials, fig = figure_of([path], Kind.NOISE)
    return path, trials[0], fig


def stairs(ax, gid: str):
    (found,) = [p for p in ax.patches if p.get_gid() == gid]
    return found.get_data()


def histogram(fig, name: str):
    (ax,) = [ax for ax in fig.axes if ax.get_title().split(" (")[0] == TITLES[name]]
    return ax


def test_the_series_are_the_estimates_over_their_noise_windows(static):
    path, trial, fig = static
    inputs, result = replayed(path)
    windows, _, _ = noise_windows(inputs, {"kalman": KalmanConfig()}, result.estimates)
    (series,) = axes_with(fig, "kalman")  # the histograms below draw no lines
    assert series.get_xlabel() == "time (s)"
    for name in ESTIMATES:
        x, y = xy(line(series, name))
        np.testing.assert_array_equal(x, result.t)
        window = windows[name].mask()
        assert 0 < window.sum() < len(window)  # the start-up is left out
        np.testing.assert_array_equal(y[window], result.estimates[name][window])
        assert np.isnan(y[~window]).all()
        assert x[np.isfinite(y)][0] == result.noise_from_s[name]
    # zoomed to the counted samples (the axes hold all of them, and little more)
    counted = np.concatenate([result.estimates[n][windows[n].mask()] for n in ESTIMATES])
    low, high = series.get_ylim()
    assert low <= counted.min() and counted.max() <= high
    assert high - low < 1.2 * np.ptp(counted)
    assert_labelled(series, x="(s)", y="(°)")


def test_each_histogram_counts_what_the_noise_metric_counts(static):
    path, trial, fig = static
    _, result = replayed(path)
    for name in ESTIMATES:
        stats = result.metrics["noise"][name]
        ax = histogram(fig, name)
        kept, edges, _ = stairs(ax, f"counted:{name}:0")
        assert kept.sum() == stats.n_used
        left_out = stairs(ax, f"outliers:{name}:0")[0].sum() if stats.n_outliers else 0
        assert left_out == stats.n_outliers
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend[0] == f"{stats.std_iqr:.3f}° ({stats.n_outliers} outliers)"
        assert_labelled(ax, x="angle (°)")
    assert histogram(fig, "acc").get_ylabel() == "samples"
    # the study's own figure beside the estimates it reported
    assert histogram(fig, "kalman").get_title() == "angle_kalman (study: 0.075°)"
    assert histogram(fig, "board").get_title() == "board kalman"


def test_trials_get_a_series_each_and_share_the_histograms(recording):
    trials, fig = figure_of([recording("static"), recording("static2")], Kind.NOISE)
    series = axes_with(fig, "kalman")
    assert len(series) == 2
    for trial, ax in zip(trials, series):
        y = xy(line(ax, "kalman"))[1]
        finite = np.isfinite(y)
        np.testing.assert_array_equal(y[finite], trial.result.estimates["kalman"][finite])
        assert ax.get_title(loc="left") == trial.title
    ax = histogram(fig, "acc")
    for i, trial in enumerate(trials):
        assert (
            stairs(ax, f"counted:acc:{i}")[0].sum() == trial.result.metrics["noise"]["acc"].n_used
        )
    assert "2 trials" in fig.get_suptitle()
