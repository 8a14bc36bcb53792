"""`steps` (Exp 4): each step's response, every estimate aligned at the step's start.

One column per step (the steps metric's, tiltlog.metrics.steps: between consecutive holds),
time counted from the end of the hold before. Top: the angle through the step, with the truth
the metric measures the lag against. Bottom: the same minus each estimate's own final level
(the metric's), zoomed, the ±0.5° settling band shaded and the metric's settling time marked.
Several trials: the same step of each trial in the same column, one line style per trial.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tiltlog.metrics.steps import SETTLING_BAND_DEG, StepResponse
from tiltlog.outputs.figures import series, style
from tiltlog.outputs.figures.canvas import new_figure
from tiltlog.outputs.figures.trials import PlotTrial

BEFORE_S = 0.5  # shown before each step
ZOOM_DEG = 6 * SETTLING_BAND_DEG  # the bottom row's half height
SINCE = "time since the step began (s)"
FROM_FINAL = "angle − final level (°)"


def step_starts(trial: PlotTrial) -> list[float]:
    """When each step the metric found begins, in order (any estimate's: the holds are the
    same for all, an estimate that moved too little for one just lacks it)."""
    responses = trial.result.metrics["steps"]
    return sorted({r.start_s for found in responses.values() for r in found})


def response(trial: PlotTrial, name: str, start_s: float) -> StepResponse | None:
    """`name`'s response to the step beginning at start_s, as the metric measured it."""
    return next((r for r in trial.result.metrics["steps"][name] if r.start_s == start_s), None)


def window(trial: PlotTrial, k: int) -> tuple[float, float]:
    """(start, end) of the k-th step: from BEFORE_S before it to the next step's start."""
    starts = step_starts(trial)
    end = starts[k + 1] if k + 1 < len(starts) else trial.end_s
    return starts[k] - BEFORE_S, end


def figure(trials: Sequence[PlotTrial]):
    """The figure (matplotlib Figure); tiltlog.outputs.figures.canvas.save writes it."""
    columns = max(len(step_starts(trial)) for trial in trials)
    fig, grid = new_figure(2, columns, width=max(9.0, 3.6 * columns + 2.5), height=7.0,
                           squeeze=False, sharex="col", layout="constrained")  # fmt: skip
    names = style.ordered(trials[0].result.estimates)
    for k in range(columns):
        top, bottom = grid[0, k], grid[1, k]
        for i, trial in enumerate(trials):
            if k < len(step_starts(trial)):
                _draw_step(top, bottom, trial, k, i, names)
        bottom.axhspan(-SETTLING_BAND_DEG, SETTLING_BAND_DEG, color=style.HOLD_COLOR, lw=0,
                       zorder=0)  # fmt: skip
        bottom.set_ylim(-ZOOM_DEG, ZOOM_DEG)
        bottom.set_xlabel(SINCE)
        for ax in (top, bottom):
            ax.axvline(0.0, color="0.5", lw=0.8, zorder=1)
            ax.grid(True, lw=0.3, alpha=0.5)
    grid[0, 0].set_ylabel(style.ANGLE)
    grid[1, 0].set_ylabel(FROM_FINAL)
    _legends(grid, trials, names)
    style.suptitle(fig, trials, "step responses, aligned at each step")
    return fig


def _draw_step(top, bottom, trial: PlotTrial, k: int, i: int, names) -> None:
    t, result = trial.t, trial.result
    start = step_starts(trial)[k]
    lo, hi = window(trial, k)
    inside = (t >= lo) & (t <= hi)
    since = t[inside] - start
    line = style.trial_line(i)
    levels = None
    for name in names:
        found = response(trial, name, start)
        if found is None:
            continue
        levels = levels or (found.initial_deg, found.final_deg)
        props = {**style.style(name), "ls": line}
        values = result.estimates[name][inside]
        top.plot(since, values, **props)
        bottom.plot(since, values - found.final_deg, **props)
        if found.settling_time_s is not None:
            settled = found.settling_time_s
            bottom.plot([settled], [np.interp(settled, since, values - found.final_deg)],
                        marker="o", ms=4, color=props["color"], zorder=20, ls="none",
                        gid=f"settling:{name}")  # fmt: skip
    truth = trial.inputs.truth
    if truth is not None:  # aligned at the step, every trial's truth is the same line
        top.plot(since, truth[inside], **style.TRUTH_STYLE)
    if levels is not None and i == 0:
        top.set_title(f"step {k + 1}: {levels[0]:.0f}° → {levels[1]:.0f}°", fontsize=9)


def _legends(grid, trials: Sequence[PlotTrial], names) -> None:
    """Top right: what each line is. Under each step: every estimate's settling time for it
    (trial by trial), beside the dot that marks it."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], label=style.label(n), **style.style(n)) for n in names]
    if any(trial.inputs.truth is not None for trial in trials):
        handles.append(Line2D([], [], label=series.TRUTH, **style.TRUTH_STYLE))
    if len(trials) > 1:
        handles += [Line2D([], [], color="0.3", ls=style.trial_line(i), label=trial.name)
                    for i, trial in enumerate(trials)]  # fmt: skip
    handles.append(Patch(color=style.HOLD_COLOR, label=f"±{SETTLING_BAND_DEG:g}° settling band"))
    style.legend_outside(grid[0, -1], handles=handles)
    for k, ax in enumerate(grid[1, :]):
        rows = []
        for name in names:
            times = []
            for trial in trials:
                starts = step_starts(trial)
                found = response(trial, name, starts[k]) if k < len(starts) else None
                settled = None if found is None else found.settling_time_s
                times.append("—" if settled is None else f"{settled:.2f}")
            rows.append(Line2D([], [], marker="o", ls="none", color=style.color(name), ms=4,
                               label=f"{style.label(name)}: {' / '.join(times)} s"))  # fmt: skip
        title = "settling time" + (" (" + ", ".join(t.name for t in trials) + ")"
                                   if len(trials) > 1 else "")  # fmt: skip
        ax.legend(handles=rows, title=title, loc="upper center", bbox_to_anchor=(0.5, -0.18),
                  fontsize=7, title_fontsize=7, frameon=False)  # fmt: skip
