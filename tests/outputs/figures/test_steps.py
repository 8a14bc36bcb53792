"""`steps`: one column per step the steps metric found, every estimate aligned at the step's
start, its distance from its own final level and its settling time the metric's."""

from __future__ import annotations

import numpy as np
import pytest

from tests.outputs.figures.plotted import ESTIMATES, assert_labelled, figure_of, line, replayed, xy
from tiltlog.outputs.figures.kinds import Kind


@pytest.fixture(scope="module")
def steps(recording):
    path = recording("steps")
    trials, fig = figure_of([path], Kind.STEPS)
    return path, trials[0], fig


def test_each_column_is_a_step_aligned_at_its_start(steps):
    path, trial, fig = steps
    inputs, result = replayed(path)
    responses = result.metrics["steps"]
    starts = [r.start_s for r in responses["kalman"]]
    assert len(starts) == 3  # 0 → 30 → 45 → 60°
    top, bottom = np.array(fig.axes).reshape(2, 3)
    t = result.t
    for k, start in enumerate(starts):
        assert top[k].get_title() == ["step 1: 0° → 30°", "step 2: 30° → 45°",
                                      "step 3: 45° → 60°"][k]  # fmt: skip
        for name in ESTIMATES:
            response = responses[name][k]
            x, y = xy(line(top[k], name))
            inside = (t >= start - 0.5) & (t <= (starts + [t[-1]])[k + 1])
            np.testing.assert_array_equal(x, t[inside] - start)
            np.testing.assert_array_equal(y, result.estimates[name][inside])
            x, y = xy(line(bottom[k], name))
            np.testing.assert_array_equal(y, result.estimates[name][inside] - response.final_deg)
            (dot,) = [d for d in bottom[k].get_lines() if d.get_gid() == f"settling:{name}"]
            assert xy(dot)[0][0] == response.settling_time_s
        truth = xy(line(top[k], "truth"))[1]
        np.testing.assert_array_equal(truth, inputs.truth[inside])
        legend = [t.get_text() for t in bottom[k].get_legend().get_texts()]
        assert f"angle_kalman: {responses['kalman'][k].settling_time_s:.2f} s" in legend
        assert bottom[k].get_ylim() == (-3.0, 3.0)  # six times the ±0.5° band
        assert_labelled(bottom[k], x="(s)")
    assert_labelled(top[0], y="angle (°)")
    assert_labelled(bottom[0], y="(°)")


def test_several_trials_share_the_columns(recording):
    trials, fig = figure_of([recording("steps"), recording("steps")], Kind.STEPS)
    top = fig.axes[0]
    assert len(fig.axes) == 6
    assert len([x for x in top.get_lines() if x.get_gid() == "kalman"]) == 2  # one per trial
    assert "2 trials" in fig.get_suptitle()
