"""`wheel` (Exp 5): the angle against time, and against the rotation the periodic metric fitted.

One row per trial. Left: each estimate's angle against time, wrapped into [−180°, 180°) as the
wheel's position, with a gap where it wraps (no line across the axis at each turn). Middle:
each estimate minus its own fitted rotation (or sinusoid; tiltlog.metrics.periodic) over the
samples the fit covers, whose RMS is the metric's residual. Right: the same against the
fitted wheel angle: where on the wheel each estimate errs (the accelerometer's centripetal
error is a pattern over the turn, not noise).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tiltlog.estimation.angles import unwrap_deg, wrap_deg
from tiltlog.metrics.periodic import PeriodicFit
from tiltlog.outputs.figures import series, style
from tiltlog.outputs.figures.canvas import new_figure
from tiltlog.outputs.figures.trials import PlotTrial

RESIDUAL = "angle − fitted (°)"
POSITION = {"rotation": "fitted wheel angle (°)", "oscillation": "phase of the fitted sinusoid (°)"}


def fit(trial: PlotTrial, name: str) -> PeriodicFit:
    return trial.result.metrics["periodic"][name]


def motion(trial: PlotTrial) -> str:
    """ "rotation" or "oscillation": what the accelerometer angle does (the periodic metric
    judges the motion by it)."""
    return fit(trial, "acc").kind


def follows(trial: PlotTrial, name: str) -> bool:
    """Whether `name` moves as the wheel does: a gyro integrating the wrong axis (the study's
    Exp 5 failure) stays put, and the sinusoid fitted to its drift is no measure of tracking."""
    return fit(trial, name).kind == motion(trial)


def residual(trial: PlotTrial, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, position in the cycle, estimate − fit) over the samples the fit covers."""
    found = fit(trial, name)
    t = trial.t
    covered = found.fitted if found.fitted is not None else np.ones(len(t), dtype=bool)
    t = t[covered]
    fitted = found.angle_at(t)
    difference = unwrap_deg(trial.result.estimates[name])[covered] - fitted  # as the metric
    if found.kind == "rotation":
        position = wrap_deg(fitted)
    else:  # where in its cycle the sinusoid is
        phase = 360.0 * found.frequency_hz * (t - found.t0_s) + np.degrees(found.phase_rad or 0.0)
        position = wrap_deg(phase)
    return t, np.asarray(position, dtype=float), difference


def figure(trials: Sequence[PlotTrial]):
    """The figure (matplotlib Figure); tiltlog.outputs.figures.canvas.save writes it."""
    n = len(trials)
    fig, grid = new_figure(n, 3, width=15.0, height=1.2 + 3.4 * n, squeeze=False,
                           layout="constrained",
                           gridspec_kw={"width_ratios": [1.6, 1.2, 1.0]})  # fmt: skip
    for i, trial in enumerate(trials):
        _angles(grid[i, 0], trial)
        _residuals(grid[i, 1], grid[i, 2], trial)
        if n > 1:
            grid[i, 0].set_title(trial.title, fontsize=10, loc="left")
    grid[-1, 0].set_xlabel(style.TIME)
    grid[-1, 1].set_xlabel(style.TIME)
    kind = motion(trials[0])
    grid[-1, 2].set_xlabel(POSITION[kind])
    _legend(grid[0, 2], trials)
    style.suptitle(fig, trials, "angle against time and against the fitted " +
                   ("rotation" if kind == "rotation" else "sinusoid"))  # fmt: skip
    return fig


def _angles(ax, trial: PlotTrial) -> None:
    result = trial.result
    for name in style.ordered(result.estimates):
        ax.plot(*style.wrapped_with_breaks(result.t, result.estimates[name]),
                label=style.label(name), **style.style(name))  # fmt: skip
    if trial.inputs.truth is not None:
        ax.plot(*style.wrapped_with_breaks(result.t, trial.inputs.truth), label=series.TRUTH,
                **style.TRUTH_STYLE)  # fmt: skip
    ax.set_ylim(-180.0, 180.0)
    ax.set_yticks([-180, -90, 0, 90, 180])
    ax.set_xlim(0.0, trial.end_s)
    ax.set_ylabel("wheel angle (°)")
    ax.grid(True, lw=0.3, alpha=0.5)


def _residuals(over_time, over_turn, trial: PlotTrial) -> None:
    for name in style.ordered(trial.result.estimates):
        if not follows(trial, name):
            continue
        t, position, difference = residual(trial, name)
        props = style.style(name)
        over_time.plot(t, difference, **props)
        # dots as wide as the estimate's line, so the board's pale band still shows beneath
        over_turn.plot(position, difference, ls="none", marker=".", ms=1.2 + props["lw"],
                       mew=0, color=props["color"], alpha=props.get("alpha", 1.0),
                       zorder=props["zorder"], gid=name)  # fmt: skip
    over_time.set_ylabel(RESIDUAL)
    over_turn.set_xlim(-180.0, 180.0)
    over_turn.set_xticks([-180, -90, 0, 90, 180])
    for ax in (over_time, over_turn):
        ax.axhline(0.0, color="black", lw=0.6, zorder=0)
        ax.grid(True, lw=0.3, alpha=0.5)


def _legend(ax, trials: Sequence[PlotTrial]) -> None:
    """Each estimate with the metric's RMS residual (trial by trial; "—" where it does not
    move as the wheel does), then the truth."""
    from matplotlib.lines import Line2D

    still = "does not turn" if motion(trials[0]) == "rotation" else "does not oscillate"
    handles = []
    for name in style.ordered(trials[0].result.estimates):
        moving = [follows(trial, name) for trial in trials]
        rms = " / ".join(f"{fit(trial, name).rms_residual_deg:.2f}" if moves else "—"
                         for trial, moves in zip(trials, moving))  # fmt: skip
        if not any(moving):
            text = f"{style.label(name)}: {still}"
        elif all(moving):
            text = f"{style.label(name)}: RMS {rms}°"
        else:
            text = f"{style.label(name)}: RMS {rms}° (—: {still})"
        handles.append(Line2D([], [], label=text, **style.style(name)))
    if any(trial.inputs.truth is not None for trial in trials):
        handles.append(Line2D([], [], label=series.TRUTH, **style.TRUTH_STYLE))
    style.legend_outside(ax, handles=handles, title="residual to the fit")
