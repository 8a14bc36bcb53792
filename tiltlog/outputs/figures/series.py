"""`series`: each estimate's angle against time, with the truth or the reference angles, the
holds shaded and the markers as vertical lines. Any recording; several are one panel each."""

from __future__ import annotations

from collections.abc import Sequence

from tiltlog.outputs.figures import style
from tiltlog.outputs.figures.canvas import new_figure
from tiltlog.outputs.figures.trials import PlotTrial

TRUTH = "truth (simulator)"
UNWRAPPED = "angle, unwrapped (°)"  # a wheel's: continuous through ±180°, a turn adds 360°


def figure(trials: Sequence[PlotTrial]):
    """The figure (matplotlib Figure); tiltlog.outputs.figures.canvas.save writes it."""
    n = len(trials)
    fig, axes = new_figure(n, 1, width=11.0, height=1.2 + 3.0 * n, squeeze=False,
                           layout="constrained")  # fmt: skip
    for trial, ax in zip(trials, axes[:, 0]):
        draw(ax, trial)
        if n > 1:
            ax.set_title(trial.title, fontsize=10, loc="left")
    axes[-1, 0].set_xlabel(style.TIME)
    style.legend_outside(axes[0, 0])
    style.suptitle(fig, trials, "angle against time")
    return fig


def draw(ax, trial: PlotTrial) -> None:
    """One recording's series on `ax`."""
    result, inputs = trial.result, trial.inputs
    truth = inputs.truth
    # the reference angle across each hold where there is no truth to show it
    style.shade_holds(ax, inputs.holds, trial.end_s, reference_lines=truth is None)
    for name in style.ordered(result.estimates):
        ax.plot(result.t, result.estimates[name], label=style.label(name), **style.style(name))
    if truth is not None:
        ax.plot(result.t, truth, label=TRUTH, **style.TRUTH_STYLE)
    style.draw_markers(ax, trial.markers)
    ax.set_ylabel(UNWRAPPED if trial.unwrapped else style.ANGLE)
    ax.set_xlim(0.0, trial.end_s)
    ax.grid(True, lw=0.3, alpha=0.5)
