"""`noise` (Exp 1 and 2, a static recording): what the noise metric scores, drawn.

Top, one panel per trial: each estimate over the samples its noise counts — replay's own
windows (tiltlog.replay.noise_windows: after each filter's start-up, in each boot) — zoomed to
those samples, the start-up shaded. Bottom, one histogram per estimate of the same samples,
trials overlaid; the Tukey outliers the study excluded (tiltlog.metrics.noise.tukey_inliers)
are drawn apart, and each legend gives the metric's std without them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tiltlog.estimation.angles import unwrap_deg
from tiltlog.metrics.noise import tukey_inliers
from tiltlog.outputs.figures import style
from tiltlog.outputs.figures.canvas import new_figure
from tiltlog.outputs.figures.trials import PlotTrial

OUTLIER_COLOR = "tab:red"
STARTUP = "filters' start-up (not counted)"


def scored(trial: PlotTrial, windows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each estimate with NaN where its noise is not counted (``windows``: the trial's
    noise_windows()): the metric's samples, in the metric's form (unwrapped, so a hold at
    ±180° is one level)."""
    return {
        name: np.where(windows[name], unwrap_deg(values), np.nan)
        for name, values in trial.result.estimates.items()
    }


def figure(trials: Sequence[PlotTrial]):
    """The figure (matplotlib Figure); tiltlog.outputs.figures.canvas.save writes it."""
    names = style.ordered(trials[0].result.estimates)
    n, cols = len(trials), len(names)
    fig, grid = new_figure(n + 1, cols, width=max(11.0, 2.8 * cols), height=2.9 * (n + 1) + 0.6,
                           squeeze=False, layout="constrained",
                           gridspec_kw={"height_ratios": [1.0] * n + [1.1]})  # fmt: skip
    series = [style.merge(fig, grid[i, :]) for i in range(n)]
    windows = [trial.noise_windows() for trial in trials]
    values = [scored(trial, w) for trial, w in zip(trials, windows)]
    for i, (trial, ax, trial_values) in enumerate(zip(trials, series, values)):
        _series(ax, trial, trial_values, windows[i])
        if n > 1:
            ax.set_title(trial.title, fontsize=10, loc="left")
    series[-1].set_xlabel(style.TIME)
    style.legend_outside(series[0])
    study = trials[0].result.experiment.study_noise_deg
    for name, ax in zip(names, grid[n, :]):
        _histogram(ax, name, trials, values, study.get(name))
    grid[n, 0].set_ylabel("samples")
    style.suptitle(fig, trials, "noise after the filters' start-up")
    return fig


def _series(ax, trial: PlotTrial, values: dict[str, np.ndarray], windows) -> None:
    t = trial.t
    for name in style.ordered(values):
        ax.plot(t, values[name], label=style.label(name), **style.style(name))
    counted = np.zeros(len(t), dtype=bool)
    for mask in windows.values():
        counted |= mask
    ax.fill_between(t, 0, 1, where=~counted, transform=ax.get_xaxis_transform(), lw=0,
                    color=style.STARTUP_COLOR, zorder=0, label=STARTUP)  # fmt: skip
    # zoom to the counted samples: the start-up's transient would flatten the noise
    every = np.concatenate([v[np.isfinite(v)] for v in values.values()])
    if every.size:
        low, high = float(every.min()), float(every.max())
        pad = 0.06 * (high - low or 1.0)
        ax.set_ylim(low - pad, high + pad)
    ax.set_xlim(0.0, trial.end_s)
    ax.set_ylabel(style.ANGLE)
    ax.grid(True, lw=0.3, alpha=0.5)


def _histogram(ax, name: str, trials, values, study_deg: float | None) -> None:
    """The counted samples of `name`, one outline per trial; its outliers in red. The legend
    goes below the axes: over the bars it would hide the tails it is about."""
    several = len(trials) > 1
    outliers = False
    for i, (trial, trial_values) in enumerate(zip(trials, values)):
        counted = trial_values[name][np.isfinite(trial_values[name])]
        if counted.size < 4:
            continue
        inside = tukey_inliers(counted)
        stats = trial.result.metrics["noise"][name]
        edges = np.histogram_bin_edges(counted, bins="auto")
        if edges.size > 61:  # "auto" on 10,000 samples: bars thinner than a line
            edges = np.linspace(edges[0], edges[-1], 61)
        text = f"{stats.std_iqr:.3f}° ({stats.n_outliers} outliers)"
        line = style.trial_line(i)
        kept, _ = np.histogram(counted[inside], bins=edges)
        left_out, _ = np.histogram(counted[~inside], bins=edges)
        if not several:  # one trial: filled; several: outlines only, or they hide each other
            ax.stairs(kept, edges, fill=True, alpha=0.5, color=style.color(name), lw=0)
        ax.stairs(kept, edges, color=style.color(name), lw=1.0, ls=line,
                  gid=f"counted:{name}:{i}",
                  label=f"{trial.name}: {text}" if several else text)  # fmt: skip
        if stats.n_outliers:
            outliers = True
            ax.stairs(left_out, edges, color=OUTLIER_COLOR, lw=1.0, ls=line,
                      gid=f"outliers:{name}:{i}")  # fmt: skip
    if outliers:
        ax.plot([], [], color=OUTLIER_COLOR, lw=1.0, label="outliers, excluded")
    title = style.label(name) + (f" (study: {study_deg:.3f}°)" if study_deg is not None else "")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(style.ANGLE)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.22), frameon=False,
              title="std without outliers", title_fontsize=7)  # fmt: skip
