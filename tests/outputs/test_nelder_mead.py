"""The lockstep Nelder-Mead evaluates exactly the points scipy's own does, in the same order,
alone or beside other searches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from tiltlog.outputs.nelder_mead import minimize_together, nelder_mead

BOUNDS = [(-3.0, 1.5), (-2.0, 2.5)]


def _rosenbrock(x):
    return float((1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2)


def _stepped(x):
    """Like tune's merit: the point rounded to 4 significant digits first (plateaus, ties)."""
    a, b = (float(f"{v:.4g}") for v in x)
    return round((a - 0.7) ** 2 + 3 * (b + 1.1) ** 2, 3)


def _walled(x):
    """Infinite (unjudged) beyond a line: the values tune gives a configuration it excludes."""
    return math.inf if x[0] + x[1] > 1.0 else float(abs(x[0] - 0.2) + (x[1] - 0.4) ** 2)


FUNCTIONS = {"rosenbrock": _rosenbrock, "stepped": _stepped, "walled": _walled}
STARTS = [np.array([-1.2, 1.0]), np.array([1.4, 2.4]), np.array([0.0, -1.9])]
OPTIONS = {"maxfev": 60, "xatol": 1e-4, "fatol": 1e-6}


def _simplex(x0):
    return np.clip(np.array([x0, x0 + [0.5, 0.0], x0 + [0.0, 0.5]]), *np.array(BOUNDS).T)


def _scipy_points(function, x0, **options):
    points = []

    def recorded(x):
        points.append(np.array(x))
        return function(x)

    result = minimize(recorded, x0, method="Nelder-Mead", bounds=BOUNDS,
                      options={"initial_simplex": _simplex(x0), **options})  # fmt: skip
    return points, result


def _alone(function, x0, **options):
    points = []

    def evaluate(asked):
        points.extend(point for _k, point in asked)
        return [function(point) for _k, point in asked]

    search = nelder_mead(_simplex(x0), BOUNDS, **options)
    ((best, value),) = minimize_together([search], evaluate)
    return points, best, value


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # scipy: inf - inf
@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("start", range(len(STARTS)))
@pytest.mark.parametrize("maxfev", [1, 2, 3, 4, 5, 7, 11, 60, 400])
def test_the_same_points_as_scipy(name, start, maxfev):
    function, x0 = FUNCTIONS[name], STARTS[start]
    options = {**OPTIONS, "maxfev": maxfev}
    expected, result = _scipy_points(function, x0, **options)
    points, best, value = _alone(function, x0, **options)
    assert len(points) == len(expected) <= maxfev
    for ours, theirs in zip(points, expected):
        assert ours.tobytes() == theirs.tobytes()
    assert best.tobytes() == result.x.tobytes()
    assert value == result.fun or (math.isinf(value) and math.isinf(result.fun))


def test_the_searches_in_lockstep_each_see_what_they_would_alone():
    """Three searches of one function run together: each evaluates its own sequence as alone,
    and every round asks each unfinished search for one point."""
    function = _stepped
    sequences = [_scipy_points(function, x0, **OPTIONS)[0] for x0 in STARTS]
    seen: list[list[np.ndarray]] = [[] for _ in STARTS]
    rounds = []

    def evaluate(asked):
        rounds.append([k for k, _point in asked])
        for k, point in asked:
            seen[k].append(point)
        return [function(point) for _k, point in asked]

    searches = [nelder_mead(_simplex(x0), BOUNDS, **OPTIONS) for x0 in STARTS]
    minimize_together(searches, evaluate)
    for ours, theirs in zip(seen, sequences):
        assert [p.tobytes() for p in ours] == [p.tobytes() for p in theirs]
    longest = max(len(s) for s in sequences)
    assert len(rounds) == longest  # one point per search per round, no round wasted
    assert rounds[0] == [0, 1, 2]
