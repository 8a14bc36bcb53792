"""The figure of a replay sweep (`tiltlog replay … --q a:b:nlog --r … --plot F.png`).

One panel per figure replay computed: the noise (the noise metric's std, IQR outliers excluded)
and, where the recordings have steps, the step settling (the steps metric's settling time into
±0.5°, the mean over the steps, as the step table reports it). Two swept parameters give a
heatmap on log axes, one a line against it; three cannot be drawn in one plane and are refused
before any work (sweep_problem). Each panel marks its best configuration (least noise, fastest
settling: what the report's "(best)" means for that table) and the default one (KalmanConfig()).

Several recordings give one panel per figure, the mean over the recordings that computed it
(the tables' "means over trials"). Every value drawn is read from TrialResult.metrics, never
computed again: a configuration with a step that never settles has no settling time (grey), and
is never the best.

matplotlib is imported by the functions that draw (canvas.pyplot()), never at import, so the
command line can call sweep_problem() before any work without loading it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tiltlog.errors import ConfigError, ReplayError
from tiltlog.kalman import PARAMETER_RTOL, KalmanConfig, same_parameter
from tiltlog.metrics.steps import SETTLING_BAND_DEG
from tiltlog.outputs.figures import canvas
from tiltlog.replay import TrialResult


@dataclass(frozen=True)
class Parameter:
    field: str  # KalmanConfig's
    option: str  # the command line's
    symbol: str
    unit: str  # Q = diag(Q_angle·dt, Q_bias·dt), R in °² (tiltlog.kalman's docstring)

    @property
    def axis_label(self) -> str:
        return f"{self.symbol}, {self.option} ({self.unit})"


PARAMETERS = (
    Parameter("q_angle", "--q", "Q_angle", "°²/s"),
    Parameter("q_bias", "--q-bias", "Q_bias", "(°/s)²/s"),
    Parameter("r_measure", "--r", "R_measure", "°²"),
)
LOG_COLOURS_RATIO = 3.0  # largest / smallest value above which the colours go in log
ANNOTATE_MAX_CELLS = 12  # per axis: above this the numbers in the cells would not fit
# The marks, in colours that stand out on both ends of viridis (dark purple, yellow).
BEST_COLOUR = "#e41a1c"
DEFAULT_COLOUR = "white"
MISSING_COLOUR = "#d0d0d0"


@dataclass(frozen=True)
class Panel:
    """One figure over the sweep: a value per configuration (in the configurations' order,
    NaN where there is none) and what it is."""

    metric: str  # the TrialResult.metrics key it comes from
    title: str
    quantity: str  # the colour bar's or y axis's label, with its unit
    unit: str
    best_means: str  # what the best mark marks
    missing_means: str  # what a configuration without a value means
    values: np.ndarray
    files: tuple[Path, ...]  # the recordings it is the mean over

    @property
    def best(self) -> int | None:
        """Index of the least value, or None when no configuration has one."""
        finite = np.isfinite(self.values)
        if not finite.any():
            return None
        return int(np.nanargmin(np.where(finite, self.values, np.nan)))


def swept(configs: Sequence[KalmanConfig]) -> tuple[Parameter, ...]:
    """The parameters that take more than one value in the sweep, in PARAMETERS order."""
    return tuple(p for p in PARAMETERS if len({getattr(c, p.field) for c in configs}) > 1)


def sweep_problem(configs: Sequence[KalmanConfig], filters: Sequence[str]) -> None:
    """Refuses, before any work, a sweep that --plot cannot draw (ConfigError)."""
    if "kalman" not in filters:
        raise ConfigError(
            "--plot draws the Kalman filter's sweep, but --filter leaves the Kalman filter out; "
            "add kalman to --filter."
        )
    varied = swept(configs)
    if not varied:
        raise ConfigError(
            "--plot draws a sweep, but each Kalman parameter has a single value; give --q, "
            "--q-bias or --r several values (e.g. --q 1e-4:1e-2:5log)."
        )
    if len(varied) == 3:
        raise ConfigError(
            "--plot draws one or two swept parameters, but --q, --q-bias and --r all have "
            "several values; give one of them a single value (or use tiltlog tune --plot)."
        )


def sweep_panels(results: Sequence[TrialResult]) -> list[Panel]:
    """The panels replay's metrics give, each the mean over the recordings that have it."""
    labels = results[0].labels
    panels = []
    with_noise = [r for r in results if "noise" in r.metrics]
    if with_noise:
        values = [[r.metrics["noise"][label].std_iqr for label in labels] for r in with_noise]
        title = "Noise: std after the filter's start-up, IQR outliers excluded\n"
        title += _source(with_noise)
        # replay's noise is the std of every sample after the start-up: where the board moves,
        # that is mostly the motion (tens of degrees), which a reader would take for noise
        moving = [r.path.name for r in with_noise
                  if r.experiment.steps_between_holds or r.experiment.unwraps]  # fmt: skip
        if moving:
            title += f"; the board moves in {', '.join(moving)}: the motion is in this std"
        panels.append(
            Panel(
                metric="noise",
                title=title,
                quantity="noise std (°)",
                unit="°",
                best_means="least noise",
                missing_means="no noise figure",
                values=np.mean(np.asarray(values, dtype=float), axis=0),
                files=tuple(r.path for r in with_noise),
            )
        )
    with_steps = [r for r in results if "steps" in r.metrics]
    if with_steps:
        values = [[_mean_settling(r.metrics["steps"][label]) for label in labels]
                  for r in with_steps]  # fmt: skip
        panels.append(
            Panel(
                metric="steps",
                title=f"Step settling into ±{SETTLING_BAND_DEG:g}°, mean over the steps\n"
                + _source(with_steps),
                quantity="settling time (s)",
                unit=" s",
                best_means="fastest settling",
                missing_means="a step never settles",
                values=np.mean(np.asarray(values, dtype=float), axis=0),
                files=tuple(r.path for r in with_steps),
            )
        )
    if not panels:
        names = ", ".join(str(r.path) for r in results)
        raise ReplayError(
            f"--plot draws the noise and the step settling, but replay computed neither for "
            f"{names}; add --metrics noise (or steps, on a recording with steps)."
        )
    return panels


def _source(results: Sequence[TrialResult]) -> str:
    """Which recordings a panel is drawn from: with several files, each panel may come from
    different ones (a static file has no steps, a step file no noise by default)."""
    names = [r.path.name for r in results]
    if len(names) == 1:
        return f"from {names[0]}"
    listed = ", ".join(names) if len(names) <= 3 else ", ".join(names[:2]) + ", …"
    return f"mean over {len(names)} recordings ({listed})"


def _mean_settling(steps) -> float:
    """The steps' mean settling time; NaN when one never settles (it has no settling time)."""
    times = [s.settling_time_s for s in steps]
    if not times or any(t is None for t in times):
        return math.nan
    return float(np.mean(times))


# ---- drawing -----------------------------------------------------------------------------------


def sweep_figure(results: Sequence[TrialResult]):
    """The figure of the sweep the results ran (see the module docstring)."""
    if not results:
        raise ReplayError("There are no replay results to draw.")
    configs = results[0].configs
    sweep_problem(configs, ("kalman",) if configs else ())
    varied = swept(configs)
    panels = sweep_panels(results)
    if len(varied) == 1:
        fig, axes = canvas.new_figure(1, len(panels), width=max(6.5, 5.2 * len(panels)), height=4.4,
                                      squeeze=False, layout="constrained")  # fmt: skip
        for ax, panel in zip(axes[0], panels):
            _line(ax, panel, configs, varied[0])
    else:
        # constrained: a colour bar's label and the next panel's axis label do not overlap
        fig, axes = canvas.new_figure(1, len(panels), width=6.2 * len(panels), height=5.4,
                                      squeeze=False, layout="constrained")  # fmt: skip
        for ax, panel in zip(axes[0], panels):
            _heatmap(fig, ax, panel, configs, varied)
    fig.suptitle(_title(configs, varied), fontsize=11)
    return fig


def plot_sweep(results: Sequence[TrialResult], path: Path, *, force: bool = False) -> Path:
    """Draws the sweep and writes it to `path` (checked before the replay: check_figure_path)."""
    return canvas.save(sweep_figure(results), path, force=force)


def _title(configs, varied) -> str:
    fixed = [p for p in PARAMETERS if p not in varied]
    held = ", ".join(f"{p.symbol} {_number(getattr(configs[0], p.field))} {p.unit}"
                     for p in fixed)  # fmt: skip
    return f"Kalman sweep, {len(configs)} configurations; {held} fixed"


def _number(value: float, *, exponent: bool | None = None) -> str:
    """A parameter value, short: 0.003, 0.0949, 0.3 as decimals, 1e-4, 3.16e-4 with an
    exponent (below 1e-3 a decimal has too many zeros to read at a glance)."""
    if exponent is None:
        exponent = not 1e-3 <= abs(value) < 1e4
    if not exponent:
        return f"{value:.3g}"
    mantissa, power = f"{value:.2e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(power)}"


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted positive values, halfway between neighbours in log."""
    logs = np.log10(values)
    if len(logs) == 1:
        return 10.0 ** np.array([logs[0] - 0.5, logs[0] + 0.5])
    mids = (logs[:-1] + logs[1:]) / 2
    return 10.0 ** np.concatenate([[2 * logs[0] - mids[0]], mids, [2 * logs[-1] - mids[-1]]])


def _norm(grid: np.ndarray):
    """A log colour scale where the values span more than LOG_COLOURS_RATIO: on a linear one
    the few worst cells took most of the colours and the low ones, where the best is, all
    looked alike."""
    from matplotlib.colors import LogNorm, Normalize

    finite = grid[np.isfinite(grid)]
    if len(finite) and finite.min() > 0 and finite.max() / finite.min() > LOG_COLOURS_RATIO:
        return LogNorm(finite.min(), finite.max())
    return Normalize()


def _plain_log_bar(bar) -> None:
    """A log colour bar's ticks as plain numbers (0.02, 0.03, 0.05), not 2×10⁻²; within a
    decade matplotlib labelled only one or two of them."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    bar.ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
    bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    bar.ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _pos: ""))


def _log_ticks(axis, values: np.ndarray) -> None:
    """Ticks at the swept values only, labelled as the values are given: a log axis's own
    decade ticks (10⁻³) and minor ticks would sit between cells and crowd the labels."""
    from matplotlib.ticker import FixedLocator, NullLocator

    # one form for the whole axis: 0.003 beside 9.49e-3 reads as two scales
    exponent = not all(1e-3 <= v < 1e4 for v in values)
    axis.set_major_locator(FixedLocator(values))
    axis.set_major_formatter(lambda v, _pos: _number(v, exponent=exponent))
    axis.set_minor_locator(NullLocator())


def _default_position(configs, varied) -> tuple[tuple[float, ...] | None, str]:
    """Where the default configuration is in the plane drawn, and a legend text: its swept
    values (None when a fixed parameter differs from the default: not in this plane)."""
    default = KalmanConfig()
    here = configs[0]
    for p in PARAMETERS:
        if p not in varied and not same_parameter(
            getattr(here, p.field), getattr(default, p.field)
        ):
            return None, (
                f"default not in this sweep ({p.symbol} {_number(getattr(here, p.field))}, "
                f"default {_number(getattr(default, p.field))})"
            )
    values = tuple(getattr(default, p.field) for p in varied)
    text = "default (" + ", ".join(f"{p.symbol} {_number(v)}" for p, v in zip(varied, values))
    return values, text + ")"


def _on_grid(value: float, grid: np.ndarray) -> int | None:
    """The index of the grid value equal to `value` (to rounding: 0.03 vs 3e-3·10), or None."""
    close = np.nonzero(np.isclose(grid, value, rtol=PARAMETER_RTOL, atol=0))[0]
    return int(close[0]) if len(close) else None


def _heatmap(fig, ax, panel: Panel, configs, varied) -> None:
    from matplotlib.patches import Patch

    px, py = varied
    xs = np.array(sorted({getattr(c, px.field) for c in configs}))
    ys = np.array(sorted({getattr(c, py.field) for c in configs}))
    grid = np.full((len(ys), len(xs)), np.nan)
    for config, value in zip(configs, panel.values):
        i = int(np.searchsorted(xs, getattr(config, px.field)))
        j = int(np.searchsorted(ys, getattr(config, py.field)))
        grid[j, i] = value
    xe, ye = _edges(xs), _edges(ys)
    plt = canvas.pyplot()
    cmap = plt.get_cmap("viridis").with_extremes(bad=MISSING_COLOUR)
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(grid), cmap=cmap, shading="flat",
                         norm=_norm(grid))  # fmt: skip
    mesh.set_gid(panel.metric)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    _log_ticks(ax.xaxis, xs)
    _log_ticks(ax.yaxis, ys)
    if len(xs) > 6:
        ax.tick_params(axis="x", labelrotation=45)
    ax.set_xlabel(px.axis_label)
    ax.set_ylabel(py.axis_label)
    ax.set_title(panel.title, fontsize=10)
    bar = fig.colorbar(mesh, ax=ax, pad=0.02)
    logarithmic = mesh.norm.__class__.__name__ == "LogNorm"
    bar.set_label(panel.quantity + (", log colours: lower is better" if logarithmic
                                    else ": lower is better"))  # fmt: skip
    if logarithmic:
        _plain_log_bar(bar)
    where, text = _default_position(configs, varied)
    on_grid = where is not None and None not in (_on_grid(where[0], xs), _on_grid(where[1], ys))
    if len(xs) <= ANNOTATE_MAX_CELLS and len(ys) <= ANNOTATE_MAX_CELLS:
        _annotate(ax, mesh, grid, xs, ys, ye, avoid=None if on_grid else where)

    handles = []
    if np.isnan(grid).any():
        handles.append(Patch(facecolor=MISSING_COLOUR, edgecolor="none", label=panel.missing_means))
    best = panel.best
    if best is not None:
        config = configs[best]
        i = int(np.searchsorted(xs, getattr(config, px.field)))
        j = int(np.searchsorted(ys, getattr(config, py.field)))
        box = _cell_box(xe, ye, i, j, BEST_COLOUR, "-", gid="best")
        box.set_label(f"best: {panel.best_means} ({panel.values[best]:#.3g}{panel.unit})")
        handles.append(ax.add_patch(box))  # the legend draws it as it is drawn
    if where is not None:
        if on_grid:
            i, j = _on_grid(where[0], xs), _on_grid(where[1], ys)
            box = _cell_box(xe, ye, i, j, DEFAULT_COLOUR, "--", gid="default")
            box.set_label(text)
            handles.append(ax.add_patch(box))
        elif xe[0] <= where[0] <= xe[-1] and ye[0] <= where[1] <= ye[-1]:
            (mark,) = ax.plot(*where, marker="P", markersize=10, color=DEFAULT_COLOUR,
                              markeredgecolor="black", linestyle="none", zorder=3,
                              label=text + ", off grid")  # fmt: skip
            mark.set_gid("default")
            handles.append(mark)
        else:
            handles.append(Patch(color="none", label=text + ": outside the sweep"))
    else:
        handles.append(Patch(color="none", label=text))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2 if len(xs) > 6
              else -0.14), fontsize=8, frameon=False, ncols=1)  # fmt: skip


def _cell_box(xe, ye, i: int, j: int, colour: str, style: str, *, gid: str):
    """An outline of cell (i, j), drawn over a black edge so it shows on any colour, leaving
    the number in the cell readable."""
    from matplotlib import patheffects
    from matplotlib.patches import Rectangle

    # inset a little (in log, as the axes are), so an outline on the border stays inside
    x0, x1 = _inset(xe[i], xe[i + 1]), _inset(xe[i + 1], xe[i])
    y0, y1 = _inset(ye[j], ye[j + 1]), _inset(ye[j + 1], ye[j])
    box = Rectangle(
        (x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor=colour,
        linestyle=style, linewidth=2.5, zorder=3,
        path_effects=[patheffects.Stroke(linewidth=4.5, foreground="black"), patheffects.Normal()],
    )  # fmt: skip
    box.set_gid(gid)
    return box


def _inset(edge: float, other: float, share: float = 0.05) -> float:
    return 10.0 ** (math.log10(edge) + share * (math.log10(other) - math.log10(edge)))


def _annotate(ax, mesh, grid, xs, ys, ye, *, avoid=None) -> None:
    """Each cell's value, in black or white after the cell's brightness. In the cell where an
    off-grid default's mark falls (`avoid`), the number moves to the half of the cell away
    from it, so neither hides the other."""
    shifted = {}
    if avoid is not None:
        xe = _edges(xs)
        i = int(np.searchsorted(xe, avoid[0])) - 1
        j = int(np.searchsorted(ye, avoid[1])) - 1
        if 0 <= i < len(xs) and 0 <= j < len(ys):
            low, high = math.log10(ye[j]), math.log10(ye[j + 1])
            up = avoid[1] < ys[j]
            shifted[(i, j)] = 10.0 ** (low + (0.75 if up else 0.25) * (high - low))
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            y = shifted.get((i, j), ys[j])
            value = grid[j, i]
            if not np.isfinite(value):
                ax.text(x, y, "—", ha="center", va="center", fontsize=8, color="black")
                continue
            r, g, b, _ = mesh.cmap(mesh.norm(value))
            colour = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"
            ax.text(x, y, f"{value:#.3g}", ha="center", va="center", fontsize=8, color=colour)


def _line(ax, panel: Panel, configs, parameter: Parameter) -> None:
    xs = np.array([getattr(c, parameter.field) for c in configs])
    order = np.argsort(xs)
    (line,) = ax.plot(xs[order], panel.values[order], marker="o", color="#3b528b",
                      label=panel.quantity)  # fmt: skip
    line.set_gid(panel.metric)
    ax.set_xscale("log")
    _log_ticks(ax.xaxis, np.unique(xs))
    if len(np.unique(xs)) > 6:
        ax.tick_params(axis="x", labelrotation=45)
    ax.set_xlabel(parameter.axis_label)
    ax.set_ylabel(panel.quantity)
    ax.set_title(panel.title, fontsize=10)
    ax.grid(True, alpha=0.3)
    handles = [line]
    missing = ~np.isfinite(panel.values)
    if missing.any():
        low = np.nanmin(panel.values) if (~missing).any() else 0.0
        (gaps,) = ax.plot(xs[missing], np.full(missing.sum(), low), marker="x", linestyle="none",
                          color="grey",
                          label=f"{panel.missing_means} (drawn at the bottom)")  # fmt: skip
        handles.append(gaps)
    best = panel.best
    if best is not None:
        (mark,) = ax.plot(xs[best], panel.values[best], marker="*", markersize=16,
                          color=BEST_COLOUR, markeredgecolor="black", linestyle="none",
                          label=f"best: {panel.best_means} ({panel.values[best]:#.3g}{panel.unit})",
                          zorder=3)  # fmt: skip
        mark.set_gid("best")
        handles.append(mark)
    where, text = _default_position(configs, (parameter,))
    k = None if where is None else _on_grid(where[0], xs)
    if k is not None and np.isfinite(panel.values[k]):
        (mark,) = ax.plot(xs[k], panel.values[k], marker="D", markersize=9, color="white",
                          markeredgecolor="black", markeredgewidth=1.5, linestyle="none",
                          label=text, zorder=2.5)  # fmt: skip
        mark.set_gid("default")
    elif where is not None and xs.min() <= where[0] <= xs.max():
        # between grid values (or where this panel has no value): its place on the axis
        off = "" if k is not None else ", off grid"
        mark = ax.axvline(where[0], color="black", linestyle="--", linewidth=1, label=text + off)
        mark.set_gid("default")
    else:
        from matplotlib.patches import Patch

        outside = "" if where is None else ": outside the sweep"
        mark = Patch(color="none", label=text + outside)
    handles.append(mark)
    ax.legend(handles=handles, fontsize=8, loc="best")
