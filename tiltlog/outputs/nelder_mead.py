"""Nelder-Mead searches as generators, so that several can share each evaluation's work.

scipy.optimize.minimize(method="Nelder-Mead") calls the function one point at a time, and each
point is a whole filter run over a recording; the filter runs several configurations side by
side for little more than the cost of one (its loop is latency-bound). So tune's refinement
runs its searches in lockstep: each search here is a generator that yields the next point it
needs and is sent that point's value, and ``minimize_together`` evaluates the points all the
searches wait on in one call.

The steps are scipy's (``scipy.optimize._optimize._minimize_neldermead``, standard
coefficients, bounds as clipping, ``maxfev`` counting every call), written again with the
same arithmetic in the same order: the same points, bit for bit, as scipy evaluates for the
same function (tests/outputs/test_nelder_mead.py compares them with scipy's own).
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence

import numpy as np

RHO, CHI, PSI, SIGMA = 1, 2, 0.5, 0.5  # reflection, expansion, contraction, shrink

# yields a point to evaluate, is sent its value; returns the best point and its value
Search = Generator[np.ndarray, float, tuple[np.ndarray, float]]


def nelder_mead(
    initial_simplex: np.ndarray,
    bounds: Sequence[tuple[float, float]],
    *,
    maxfev: int,
    xatol: float,
    fatol: float,
) -> Search:
    """One search from ``initial_simplex`` (N + 1 points of N coordinates) within ``bounds``
    ((low, high) per coordinate), ending after ``maxfev`` evaluations or once the simplex
    is within xatol and its values within fatol of the best."""
    lower = np.array([b[0] for b in bounds], dtype=float)
    upper = np.array([b[1] for b in bounds], dtype=float)
    sim = np.asarray(np.atleast_2d(initial_simplex).copy(), dtype=float)
    n = sim.shape[1]
    # a vertex beyond an upper bound is reflected into the interior, then all clipped
    sim = np.clip(np.where(sim > upper, 2 * upper - sim, sim), lower, upper)
    fsim = np.full((n + 1,), np.inf, dtype=float)
    calls = 0

    for k in range(n + 1):
        if calls >= maxfev:
            break
        calls += 1
        fsim[k] = yield np.copy(sim[k])
    order = np.argsort(fsim)
    sim, fsim = np.take(sim, order, 0), np.take(fsim, order, 0)

    while calls < maxfev:
        with np.errstate(invalid="ignore"):  # inf - inf: not converged, as in scipy
            converged = (
                np.max(np.ravel(np.abs(sim[1:] - sim[0]))) <= xatol
                and np.max(np.abs(fsim[0] - fsim[1:])) <= fatol
            )
        if converged:
            break
        xbar = np.add.reduce(sim[:-1], 0) / n
        xr = np.clip((1 + RHO) * xbar - RHO * sim[-1], lower, upper)
        calls += 1
        fxr = yield np.copy(xr)
        if fxr < fsim[0]:
            xe = np.clip((1 + RHO * CHI) * xbar - RHO * CHI * sim[-1], lower, upper)
            if calls >= maxfev:
                break
            calls += 1
            fxe = yield np.copy(xe)
            if fxe < fxr:
                sim[-1], fsim[-1] = xe, fxe
            else:
                sim[-1], fsim[-1] = xr, fxr
        elif fxr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fxr
        else:
            if fxr < fsim[-1]:  # outside contraction
                xc = np.clip((1 + PSI * RHO) * xbar - PSI * RHO * sim[-1], lower, upper)
            else:  # inside contraction
                xc = np.clip((1 - PSI) * xbar + PSI * sim[-1], lower, upper)
            if calls >= maxfev:
                break
            calls += 1
            fxc = yield np.copy(xc)
            accepted = fxc <= fxr if fxr < fsim[-1] else fxc < fsim[-1]
            if accepted:
                sim[-1], fsim[-1] = xc, fxc
            else:  # shrink towards the best vertex
                for j in range(1, n + 1):
                    sim[j] = np.clip(sim[0] + SIGMA * (sim[j] - sim[0]), lower, upper)
                    if calls >= maxfev:
                        break
                    calls += 1
                    fsim[j] = yield np.copy(sim[j])
        order = np.argsort(fsim)
        sim, fsim = np.take(sim, order, 0), np.take(fsim, order, 0)
    return sim[0], float(np.min(fsim))


def minimize_together(
    searches: Sequence[Search],
    evaluate: Callable[[list[tuple[int, np.ndarray]]], list[float]],
) -> list[tuple[np.ndarray, float]]:
    """Runs the searches to their ends, each round evaluating the point every unfinished one
    waits on in one ``evaluate`` call: (search index, point) pairs in the searches' order, their
    values back in the same order. Each search sees exactly what it would alone: its own
    points' values."""
    results: list[tuple[np.ndarray, float] | None] = [None] * len(searches)
    waiting: dict[int, np.ndarray] = {}

    def advance(k: int, value: float | None) -> None:
        try:
            waiting[k] = searches[k].send(value)  # (None starts a fresh generator)
        except StopIteration as end:
            results[k] = end.value

    for k in range(len(searches)):
        advance(k, None)
    while waiting:
        asked = [(k, waiting.pop(k)) for k in sorted(waiting)]
        for (k, _point), value in zip(asked, evaluate(asked)):
            advance(k, value)
    return results  # type: ignore[return-value]
