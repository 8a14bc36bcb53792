"""The sweep figure draws replay's own metric values: each configuration's in its cell (or at
its point), on log axes with units, the best and the default marked where they are. Every
check reads the figure's artists and compares them with TrialResult.metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltlog.errors import ConfigError, ReplayError
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.kalman import KalmanConfig
from tiltlog.outputs.figures.sweep import sweep_figure, sweep_problem
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, prepare, replay_recording

GRID = {"q": "1e-4:1e-2:3log", "r": "0.003:0.3:3log"}  # holds the default, to rounding


def replayed(path, *, q=None, q_bias=None, r=None, metrics=None):
    options = ReplayOptions(configs=kalman_grid(q, q_bias, r), metrics=metrics)
    return replay_recording(prepare(open_recording(path)), options)


@pytest.fixture(scope="module")
def static(recording):
    return replayed(recording("static"), **GRID)


@pytest.fixture(scope="module")
def steps(recording):
    # q_bias 1e-7: some of these never settle into one of the steps
    return replayed(recording("steps"), q="1e-7,1e-5,1e-3", q_bias="1e-7", r="0.001,0.03,1")


def artists(fig, gid):
    found = [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]
    assert found, f"nothing drawn with gid {gid!r}"
    return found


def legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def cell(mesh, x: float, y: float) -> tuple[int, int]:
    """(column, row) of the mesh cell whose edges enclose (x, y)."""
    coords = mesh.get_coordinates()
    xe, ye = coords[0, :, 0], coords[:, 0, 1]
    (i,) = np.nonzero((xe[:-1] < x) & (x < xe[1:]))[0]
    (j,) = np.nonzero((ye[:-1] < y) & (y < ye[1:]))[0]
    return int(i), int(j)


def encloses(box, x: float, y: float) -> bool:
    x0, y0 = box.get_xy()
    return x0 < x < x0 + box.get_width() and y0 < y < y0 + box.get_height()


def test_each_configurations_noise_is_in_its_own_cell(static):
    fig = sweep_figure([static])
    (mesh,) = artists(fig, "noise")
    values = mesh.get_array()
    filled = set()
    for label, config in zip(static.labels, static.configs):
        i, j = cell(mesh, config.q_angle, config.r_measure)
        assert values[j, i] == static.metrics["noise"][label].std_iqr
        filled.add((i, j))
    assert len(filled) == values.size == 9
    assert not np.ma.is_masked(values)


def test_the_axes_are_logarithmic_labelled_with_units_and_ticked_at_the_swept_values(static):
    fig = sweep_figure([static])
    ax, bar = fig.axes[0], fig.axes[1]
    fig.canvas.draw()
    assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
    assert "Q_angle" in ax.get_xlabel() and "°²/s" in ax.get_xlabel()
    assert "R_measure" in ax.get_ylabel() and ax.get_ylabel().endswith("(°²)")
    assert bar.get_ylabel().startswith("noise std (°)")
    # the values as given, not 10^-3 decades with minor ticks between the cells
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1e-4", "1e-3", "1e-2"]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["0.003", "0.03", "0.3"]
    assert len(ax.xaxis.get_minorticklocs()) == len(ax.yaxis.get_minorticklocs()) == 0
    assert "Q_bias 0.003" in fig.get_suptitle()  # the parameter held fixed


def test_the_best_and_the_default_are_marked_in_their_cells(static):
    fig = sweep_figure([static])
    noise = [static.metrics["noise"][label].std_iqr for label in static.labels]
    best = static.configs[int(np.argmin(noise))]
    (box,) = artists(fig, "best")
    assert encloses(box, best.q_angle, best.r_measure)
    others = [c for c in static.configs if c != best]
    assert not any(encloses(box, c.q_angle, c.r_measure) for c in others)
    (default,) = artists(fig, "default")
    assert encloses(default, KalmanConfig().q_angle, KalmanConfig().r_measure)
    texts = legend_texts(fig.axes[0])
    assert f"best: least noise ({min(noise):#.3g}°)" in texts
    assert any(t.startswith("default (Q_angle 0.001, R_measure 0.03)") for t in texts)


def test_settling_is_the_mean_over_the_steps_and_grey_where_a_step_never_settles(steps):
    fig = sweep_figure([steps])
    assert "noise" not in steps.metrics  # a step recording's default metrics: one panel
    (mesh,) = artists(fig, "steps")
    values = mesh.get_array()
    settled = {}
    for label, config in zip(steps.labels, steps.configs):
        times = [s.settling_time_s for s in steps.metrics["steps"][label]]
        i, j = cell(mesh, config.q_angle, config.r_measure)
        if None in times:
            assert values.mask[j, i]
        else:
            assert values[j, i] == pytest.approx(sum(times) / len(times), rel=1e-12)
            settled[config] = sum(times) / len(times)
    assert 0 < len(settled) < len(steps.configs)  # both kinds of cell are drawn
    (box,) = artists(fig, "best")
    best = min(settled, key=settled.get)
    assert encloses(box, best.q_angle, best.r_measure)
    texts = legend_texts(fig.axes[0])
    assert "a step never settles" in texts
    # the plane drawn is at Q_bias 1e-7, where the default configuration is not
    assert "default not in this sweep (Q_bias 1e-7, default 0.003)" in texts
    assert not [a for a in fig.axes[0].get_children() if a.get_gid() == "default"]
    assert fig.axes[1].get_ylabel().startswith("settling time (s)")


def test_several_recordings_draw_the_mean_over_those_that_have_the_figure(recording, static):
    second = replayed(recording("static2"), **GRID)
    moving = replayed(recording("steps"), **GRID)
    fig = sweep_figure([static, second, moving])
    (noise,) = artists(fig, "noise")
    (settling,) = artists(fig, "steps")
    for label, config in zip(static.labels, static.configs):
        i, j = cell(noise, config.q_angle, config.r_measure)
        expected = (static.metrics["noise"][label].std_iqr
                    + second.metrics["noise"][label].std_iqr) / 2  # fmt: skip
        assert noise.get_array()[j, i] == pytest.approx(expected, rel=1e-12)
        times = [s.settling_time_s for s in moving.metrics["steps"][label]]
        assert settling.get_array()[j, i] == pytest.approx(np.mean(times), rel=1e-12)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert "mean over 2 recordings (static.mcap, static2.mcap)" in titles[0]
    assert "from steps.mcap" in titles[1]


def test_one_swept_parameter_is_a_line_against_it(static, recording):
    result = replayed(recording("static"), q="1e-4:1e-2:5log")
    fig = sweep_figure([result])
    (line,) = artists(fig, "noise")
    noise = {c.q_angle: result.metrics["noise"][label].std_iqr
             for label, c in zip(result.labels, result.configs)}  # fmt: skip
    assert list(line.get_xdata()) == sorted(noise)
    assert list(line.get_ydata()) == [noise[q] for q in sorted(noise)]
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "(°²/s)" in ax.get_xlabel()
    assert ax.get_ylabel() == "noise std (°)"
    (best,) = artists(fig, "best")
    q_best = min(noise, key=noise.get)
    assert (best.get_xdata()[0], best.get_ydata()[0]) == (q_best, noise[q_best])
    (default,) = artists(fig, "default")
    q_default = next(q for q in noise if math.isclose(q, 0.001, rel_tol=1e-9))
    assert (default.get_xdata()[0], default.get_ydata()[0]) == (q_default, noise[q_default])


def test_sweeps_that_cannot_be_drawn_are_refused_with_what_to_do():
    with pytest.raises(ConfigError, match="all have several values; give one of them a single"):
        sweep_problem(kalman_grid("1e-4,1e-3", "1e-3,1e-2", "0.01,0.1"), ("kalman",))
    with pytest.raises(ConfigError, match="single value; give --q, --q-bias or --r several"):
        sweep_problem(kalman_grid(None, None, None), ("kalman",))
    with pytest.raises(ConfigError, match="add kalman to --filter"):
        sweep_problem(kalman_grid("1e-4,1e-3", None, None), ("complementary",))
    sweep_problem(kalman_grid("1e-4,1e-3", "1e-3,1e-2", None), ("kalman", "ahrs"))


def test_a_replay_with_neither_noise_nor_steps_says_which_metric_to_add(recording):
    result = replayed(recording("static"), q="1e-4,1e-3", metrics=("truth",))
    with pytest.raises(ReplayError, match=r"computed neither for .*static\.mcap; add --metrics"):
        sweep_figure([result])
