"""`accuracy` (Exp 3): each hold's error against its reference angle, per estimate.

Left, one panel per trial: the series with the accuracy metric's holds shaded (the holds it
scored: reference markers, the simulator's truth, or still stretches it found). Right, the
metric's numbers (tiltlog.metrics.holds.hold_accuracy, as replay computed them): each hold's
mean minus its reference angle against that angle, the bar the std while holding; trials
overlaid, one marker shape each.
"""

from __future__ import annotations

from collections.abc import Sequence

from tiltlog.outputs.figures import series, style
from tiltlog.outputs.figures.canvas import new_figure
from tiltlog.outputs.figures.trials import PlotTrial

ERROR = "hold mean − reference angle (°)"
REFERENCE = "reference angle (°)"


def holds(trial: PlotTrial):
    """The holds the accuracy metric scored (the same for every estimate)."""
    accuracy = trial.result.metrics["accuracy"]
    return tuple(h.hold for h in next(iter(accuracy.values())))


def points(trial: PlotTrial, name: str) -> list[tuple[float, float, float]]:
    """(reference, error, std) of each hold of `name` that has a reference angle."""
    return [
        (h.hold.reference_deg, h.error_deg, h.std_deg)
        for h in trial.result.metrics["accuracy"][name]
        if h.error_deg is not None
    ]


def figure(trials: Sequence[PlotTrial]):
    """The figure (matplotlib Figure); tiltlog.outputs.figures.canvas.save writes it."""
    n = len(trials)
    fig, grid = new_figure(n, 2, width=13.0, height=1.4 + 3.0 * max(n, 1.4), squeeze=False,
                           layout="constrained",
                           gridspec_kw={"width_ratios": [1.5, 1.0]})  # fmt: skip
    for trial, ax in zip(trials, grid[:, 0]):  # each its own time axis: trials differ in length
        _series(ax, trial)
        ax.set_title(trial.title if n > 1 else "angle against time, the scored holds shaded",
                     fontsize=9, loc="left")  # fmt: skip
    grid[-1, 0].set_xlabel(style.TIME)
    errors = style.merge(fig, grid[:, 1])
    _errors(errors, trials)
    _legend(errors, grid[0, 0], trials)
    style.suptitle(fig, trials, "accuracy at each reference angle")
    return fig


def _series(ax, trial: PlotTrial) -> None:
    result = trial.result
    style.shade_holds(ax, holds(trial), trial.end_s, reference_lines=trial.inputs.truth is None)
    for name in style.ordered(result.estimates):
        ax.plot(result.t, result.estimates[name], label=style.label(name), **style.style(name))
    if trial.inputs.truth is not None:
        ax.plot(result.t, trial.inputs.truth, label=series.TRUTH, **style.TRUTH_STYLE)
    ax.set_xlim(0.0, trial.end_s)
    ax.set_ylabel(style.ANGLE)
    ax.grid(True, lw=0.3, alpha=0.5)


def _errors(ax, trials: Sequence[PlotTrial]) -> None:
    names = style.ordered(trials[0].result.estimates)
    references = sorted({p[0] for trial in trials for name in names for p in points(trial, name)})
    # estimates side by side around each reference angle, so their bars do not cover each other
    spread = 0.015 * ((references[-1] - references[0]) if len(references) > 1 else 10.0)
    for k, name in enumerate(names):
        shift = (k - (len(names) - 1) / 2) * spread
        for i, trial in enumerate(trials):
            found = points(trial, name)
            if not found:
                continue
            x, y, err = zip(*found)
            bars = ax.errorbar([v + shift for v in x], y, yerr=err, color=style.color(name),
                               marker=style.trial_marker(i), ms=4, lw=1.0,
                               ls=style.trial_line(i), capsize=2)  # fmt: skip
            bars.lines[0].set_gid(name)  # the points (not the caps)
    ax.axhline(0.0, color="black", lw=0.8, zorder=0)
    ax.set_xticks(references)
    ax.set_xticklabels([f"{r:g}°" for r in references])
    ax.set_xlabel(REFERENCE)
    ax.set_ylabel(ERROR)
    ax.set_title("error per hold (bars: std while holding)", fontsize=9, loc="left")
    ax.grid(True, lw=0.3, alpha=0.5)


def _legend(errors, first_series, trials: Sequence[PlotTrial]) -> None:
    """One legend for both sides: the estimates' colours, each trial's marker and line when
    there are several, then what only the series shows (holds, truth, reference)."""
    from matplotlib.lines import Line2D

    names = style.ordered(trials[0].result.estimates)
    handles = [Line2D([], [], color=style.color(n), marker="o", ms=4, lw=1.0,
                      label=style.label(n)) for n in names]  # fmt: skip
    if len(trials) > 1:
        handles += [Line2D([], [], color="0.3", marker=style.trial_marker(i), ms=4, lw=1.0,
                           ls=style.trial_line(i), label=trial.name)
                    for i, trial in enumerate(trials)]  # fmt: skip
    drawn, texts = first_series.get_legend_handles_labels()
    shown = dict(zip(texts, drawn))
    handles += [shown[text] for text in ("hold", "reference angle", series.TRUTH) if text in shown]
    style.legend_outside(errors, handles=handles)
