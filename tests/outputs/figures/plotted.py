"""Reading a `tiltlog plot` figure back: its trials, and the artists each estimate drew."""

from __future__ import annotations

import numpy as np

from tiltlog.outputs.figures.study import build_figure
from tiltlog.outputs.figures.trials import load_trials
from tiltlog.recording.reader import open_recording
from tiltlog.replay import prepare, replay_recording

ESTIMATES = ("acc", "gyro", "board", "kalman")  # the default replay's


def figure_of(paths, kind):
    """(trials, figure) for these recordings, as `tiltlog plot` builds them."""
    trials = load_trials([open_recording(p) for p in paths], kind)
    return trials, build_figure(trials, kind)


def replayed(path):
    """The recording replayed apart from the figure, with the defaults: what it must show."""
    inputs = prepare(open_recording(path))
    return inputs, replay_recording(inputs)


def lines(ax, gid: str):
    return [line for line in ax.get_lines() if line.get_gid() == gid]


def line(ax, gid: str):
    found = lines(ax, gid)
    assert len(found) == 1, (gid, [x.get_gid() for x in ax.get_lines()])
    return found[0]


def xy(artist) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(artist.get_xdata(), float), np.asarray(artist.get_ydata(), float)


def axes_with(fig, gid: str):
    """The axes that drew an artist with this gid."""
    return [ax for ax in fig.axes if lines(ax, gid)]


def legend_texts(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def assert_labelled(ax, *, x: str | None = None, y: str | None = None) -> None:
    """The axes name their quantities with these units: "(s)", "(°)"."""
    if x is not None:
        assert x in ax.get_xlabel(), ax.get_xlabel()
    if y is not None:
        assert y in ax.get_ylabel(), ax.get_ylabel()
