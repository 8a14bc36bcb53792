"""The tune figure draws tune's own figures: every candidate at its noise and response time,
the Pareto front through non-dominated points only, the best and the default where they are.
Every check reads the figure's artists and compares them with the TuneResult."""

from __future__ import annotations

import math
from collections import Counter

import pytest

from tiltlog.errors import TuneError
from tiltlog.kalman import KalmanConfig
from tiltlog.outputs import tune as tune_module
from tiltlog.outputs.figures.tradeoff import tradeoff_figure
from tiltlog.outputs.tune import Candidate, TuneOptions, TuneResult, tune

GRID = {"q": "1e-4:1e-1:4log", "q_bias": "1e-3:1e-1:3log", "r": "1e-3:1e-1:3log"}  # 36


@pytest.fixture(scope="module")
def noise_tune(recording):
    # a few refinement steps are enough to have refined candidates to draw, and keep it fast
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tune_module, "REFINE_EVALUATIONS", 6)
        files = [recording("static"), recording("steps")]
        return tune(files, TuneOptions(max_settling_s=0.3, **GRID))


def artists(fig, gid_start: str):
    return [a for a in fig.axes[0].get_children() if (a.get_gid() or "").startswith(gid_start)]


def points(collections) -> Counter:
    return Counter(tuple(map(float, xy)) for dots in collections for xy in dots.get_offsets())


def at(candidate: Candidate) -> tuple[float, float]:
    return (candidate.response_s, candidate.noise_deg)


def finite(c: Candidate) -> bool:
    return math.isfinite(c.noise_deg) and math.isfinite(c.response_s)


def test_every_candidate_with_both_figures_is_a_point_at_them(noise_tune):
    fig = tradeoff_figure(noise_tune)
    candidates = noise_tune.candidates
    drawn = [c for c in candidates if finite(c)]
    assert points(artists(fig, "candidates-")) == Counter(at(c) for c in drawn)
    assert points(artists(fig, "candidates-eligible")) == Counter(
        at(c) for c in drawn if c.excluded is None
    )
    assert points(artists(fig, "candidates-eligible-refined")) == Counter(
        at(c) for c in drawn if c.excluded is None and c.refined
    )
    assert any(c.refined for c in drawn) and any(c.excluded for c in drawn)
    left_out = len(candidates) - len(drawn)
    assert left_out > 0
    assert f"Not drawn ({left_out} with no finite point)" in fig.texts[0].get_text()


def test_the_front_is_tunes_pareto_front_and_no_point_beats_it(noise_tune):
    fig = tradeoff_figure(noise_tune)
    (line,) = artists(fig, "front")
    front = list(zip(map(float, line.get_xdata()), map(float, line.get_ydata())))
    assert front == [at(c) for c in noise_tune.pareto()]
    assert len(front) > 2
    judged = [at(c) for c in noise_tune.candidates if finite(c)
              and (c.excluded is None or c.excluded.startswith("slower than"))]  # fmt: skip
    for r, n in front:  # nothing judged is both at least as fast and as quiet, and better
        assert not any(r2 <= r and n2 <= n and (r2, n2) != (r, n) for r2, n2 in judged)
    for r, n in judged:  # and every other point is no better than some point of the front
        assert any(fr <= r and fn <= n for fr, fn in front)


def test_the_best_and_the_default_are_marked_at_their_figures(noise_tune, recording):
    fig = tradeoff_figure(noise_tune)
    eligible = [c for c in noise_tune.candidates if c.excluded is None]
    best = min(eligible, key=lambda c: c.noise_deg)
    assert best.response_s <= 0.3 + 1e-9
    (mark,) = artists(fig, "best")
    assert (mark.get_xdata()[0], mark.get_ydata()[0]) == at(best)
    # the default, scored by tune on its own, is where the figure marks it
    alone = tune([recording("static"), recording("steps")],
                 TuneOptions(max_settling_s=0.3, q="0.001", q_bias="0.003", r="0.03",
                             refine=False)).candidates[0]  # fmt: skip
    assert alone.config == KalmanConfig() == noise_tune.default.config
    (mark,) = artists(fig, "default")
    assert (mark.get_xdata()[0], mark.get_ydata()[0]) == at(alone)
    (bound,) = artists(fig, "max-settling")
    assert list(bound.get_xdata()) == [0.3, 0.3]


def test_the_axes_are_logarithmic_with_units_and_plain_tick_labels(noise_tune):
    fig = tradeoff_figure(noise_tune)
    ax = fig.axes[0]
    fig.canvas.draw()
    assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
    assert ax.get_xlabel().endswith(" (s)") and "step settling" in ax.get_xlabel()
    assert ax.get_ylabel() == "noise std (°)"
    labels = [t.get_text() for t in ax.get_xticklabels() + ax.get_yticklabels() if t.get_text()]
    assert labels and not [t for t in labels if "$" in t or "times" in t]  # 0.2, not 2×10⁻¹
    assert "best: least noise within --max-settling" in "".join(
        t.get_text() for t in ax.get_legend().get_texts()
    )


def test_an_objective_on_neither_axis_colours_the_candidates_by_their_score(recording):
    result = tune([recording("steps")], TuneOptions(objective="truth", refine=False, **GRID))
    fig = tradeoff_figure(result)
    eligible = [c for c in result.candidates if finite(c) and c.excluded is None]
    colours = artists(fig, "candidates-eligible")
    assert sorted(float(v) for dots in colours for v in dots.get_array()) == sorted(
        c.score for c in eligible
    )
    assert fig.axes[1].get_ylabel().startswith("RMSE against the truth (°)")
    # here the most accurate filter has no noise figure (it settles into a hold too late):
    # it is not drawn, and the note says so with its options
    assert math.isinf(result.best.noise_deg)
    assert not artists(fig, "best")
    note = fig.texts[0].get_text()
    assert f"best: --q {result.best.config.q_angle:.6g} " in note
    assert "not drawn: no noise figure" in note


def test_nothing_to_draw_is_one_sentence():
    never = Candidate(KalmanConfig(), math.inf, math.inf, None, None, math.inf, "x")
    with pytest.raises(TuneError, match="^No configuration tune evaluated has both"):
        tradeoff_figure(TuneResult("noise", (never,), "convergence", 1))
