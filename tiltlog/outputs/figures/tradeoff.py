"""The figure of `tiltlog tune … --plot F.png`: the trade-off tune searched.

Every configuration tune evaluated is a point, noise (Candidate.noise_deg) against response
time (Candidate.response_s: the slowest step's settling, or the filter's start-up without step
recordings), on log axes (both span decades over a grid). The Pareto front (TuneResult.pareto())
is a line through its points, --max-settling a vertical line, and the chosen best and the
library's default configuration (TuneResult.default) are marked. A configuration tune could not
judge (still starting up at half a recording, a step it never settles into) has no finite
point: the figure says how many were left out and why. Every number drawn is tune's own.

matplotlib is imported by the functions that draw (canvas.pyplot()), never at import.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

from tiltlog.errors import TuneError
from tiltlog.outputs.figures import canvas
from tiltlog.outputs.tune import Candidate, TuneResult

ELIGIBLE_COLOUR = "#3b528b"  # can win
EXCLUDED_COLOUR = "#b0b0b0"  # slower than --max-settling
FRONT_COLOUR = "black"  # outside viridis: the truth and reference objectives colour by score
BEST_COLOUR = "#e41a1c"
WHAT_BEST_MEANS = {
    "noise": "least noise within --max-settling",
    "truth": "least RMSE against the truth",
    "reference": "least mean |hold error|",
}
SCORE_NAMES = {  # the objectives that rank by neither axis: what their score is
    "truth": "RMSE against the truth",
    "reference": "mean |hold error|",
}


def drawn(candidate: Candidate) -> bool:
    """Whether a candidate has a point: both of its figures are finite."""
    return math.isfinite(candidate.noise_deg) and math.isfinite(candidate.response_s)


def tradeoff_figure(result: TuneResult):
    """The trade-off of a tune (see the module docstring)."""
    points = [c for c in result.candidates if drawn(c)]
    if not points:
        raise TuneError(
            "No configuration tune evaluated has both a noise and a response time to draw; "
            "widen the search (--q, --q-bias, --r) or tune on longer recordings."
        )
    fig, ax = canvas.new_figure(width=9.0, height=6.5, layout="constrained")
    kind = result.response_kind
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"{_response_text(result)} (s)")
    ax.set_ylabel("noise std (°)")
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)
    _candidates(fig, ax, result, points)

    front = result.pareto()
    if front:
        (line,) = ax.plot([c.response_s for c in front], [c.noise_deg for c in front],
                          color=FRONT_COLOUR, linewidth=2, marker="o", markersize=4,
                          label=f"Pareto front ({len(front)}: none both quieter and faster)",
                          zorder=3)  # fmt: skip
        line.set_gid("front")
    if result.max_settling_s is not None:
        bound = ax.axvline(result.max_settling_s, color="black", linestyle=":", linewidth=1.2,
                           label=f"--max-settling {result.max_settling_s:g} s",
                           zorder=1)  # fmt: skip
        bound.set_gid("max-settling")

    best, default = result.best, result.default
    if best is not None and drawn(best):
        _mark(ax, best, "best", marker="*", size=20, colour=BEST_COLOUR,
              text=f"best: {WHAT_BEST_MEANS[result.objective]}")  # fmt: skip
    if default is not None and drawn(default):
        _mark(ax, default, "default", marker="D", size=9, colour="white",
              text="default configuration")  # fmt: skip

    notes = []
    for name, c in (("best", best), ("default", default)):
        if c is not None:
            where = "" if drawn(c) else f", not drawn: {_why_not_drawn(c, kind)}"
            notes.append(f"{name}: {_options(c, result.objective)}{where}")
    left_out = Counter(_why_not_drawn(c, kind) for c in result.candidates if not drawn(c))
    if left_out:
        reasons = "; ".join(f"{n} {why}" for why, n in left_out.most_common())
        notes.append(f"Not drawn ({sum(left_out.values())} with no finite point): {reasons}.")
    notes.extend(result.sources)
    ax.set_title(
        f"tune: noise against {kind} over {len(result.candidates)} configurations "
        f"({result.trials} recording{'s' * (result.trials != 1)})",
        fontsize=11,
    )
    # lower left: below a Pareto front nothing is (quieter and faster than the front does
    # not exist), where the upper right hid the slow candidates
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    for axis in (ax.xaxis, ax.yaxis):
        _plain_log_ticks(axis)
    fig.text(0.01, 0.0, "\n".join(notes), fontsize=7.5, va="top", ha="left")
    return fig


def _candidates(fig, ax, result: TuneResult, points: list[Candidate]) -> None:
    """Every candidate with a point: those that can win, the others in grey; on the grid as
    circles, refined as triangles. For the truth and reference objectives, which rank by
    neither axis, those that can win are coloured by their score, so the best's place reads."""
    by_score = result.objective in SCORE_NAMES
    eligible = [c for c in points if c.excluded is None]
    norm = None
    if by_score and eligible:
        from matplotlib.colors import Normalize

        scores = [c.score for c in eligible]
        norm = Normalize(min(scores), max(scores))
    groups = (
        ("eligible", eligible, "can win"),
        ("excluded", [c for c in points if c.excluded is not None], _excluded_label(result)),
    )
    mappable = None
    for gid, members, label in groups:
        for refined, marker, size in ((False, "o", 18), (True, "^", 14)):
            chosen = [c for c in members if c.refined == refined]
            if not chosen:
                continue
            if gid == "eligible" and norm is not None:
                colour = {"c": [c.score for c in chosen], "cmap": "viridis", "norm": norm}
            else:
                colour = {"color": ELIGIBLE_COLOUR if gid == "eligible" else EXCLUDED_COLOUR}
            where = "refined off the grid" if refined else "on the grid"
            dots = ax.scatter(
                [c.response_s for c in chosen], [c.noise_deg for c in chosen], s=size,
                marker=marker, alpha=0.8, linewidths=0, zorder=2,
                label=f"{label}, {where} ({len(chosen)})", **colour,
            )  # fmt: skip
            dots.set_gid(f"candidates-{gid}-{'refined' if refined else 'grid'}")
            if "cmap" in colour:
                mappable = dots
    if mappable is not None:
        bar = fig.colorbar(mappable, ax=ax, pad=0.01)
        bar.set_label(f"{SCORE_NAMES[result.objective]} (°): the objective, lower is better")


def plot_tradeoff(result: TuneResult, path: Path, *, force: bool = False) -> Path:
    """Draws the trade-off and writes it to `path` (checked before tune: check_figure_path)."""
    return canvas.save(tradeoff_figure(result), path, force=force)


def _why_not_drawn(candidate: Candidate, kind: str) -> str:
    if candidate.excluded is not None:
        return candidate.excluded
    if not math.isfinite(candidate.response_s):
        return "no settling time (a step it never settles into)" if kind == "step settling" \
            else "no convergence time"  # fmt: skip
    return "no noise figure"


def _options(candidate: Candidate, objective: str) -> str:
    """The configuration as replay's options, and its figures."""
    c = candidate.config
    figures = [f"noise {_figure(candidate.noise_deg, '.4f', '°')}",
               f"response {_figure(candidate.response_s, '.3f', ' s')}"]  # fmt: skip
    if objective in SCORE_NAMES:
        figures.append(f"{SCORE_NAMES[objective]} {_figure(candidate.score, '.4f', '°')}")
    return (
        f"--q {c.q_angle:.6g} --q-bias {c.q_bias:.6g} --r {c.r_measure:.6g} ({', '.join(figures)})"
    )


def _figure(value: float, spec: str, unit: str) -> str:
    return f"{value:{spec}}{unit}" if math.isfinite(value) else "none"


def _plain_log_ticks(axis) -> None:
    """Log ticks as plain numbers (0.2, 0.3, 1): matplotlib's 2×10⁻¹ is hard to read at a
    glance. Within two decades the 2 and 5 between the decades are labelled too."""
    from matplotlib.ticker import FuncFormatter

    low, high = sorted(axis.get_view_interval())
    decades = math.log10(high / low)

    def minor(value: float, _pos) -> str:
        lead = round(value / 10 ** math.floor(math.log10(value) + 1e-9))
        return f"{value:g}" if decades <= 2 and lead in (2, 5) else ""

    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(minor))


def _response_text(result: TuneResult) -> str:
    if result.response_kind == "step settling":
        return "step settling: the slowest step into ±0.5°"
    return "response: the filter's start-up (convergence)"


def _excluded_label(result: TuneResult) -> str:
    if result.max_settling_s is not None:
        return f"slower than --max-settling {result.max_settling_s:g} s"
    return "cannot win"


def _mark(ax, candidate: Candidate, gid: str, *, marker: str, size: float, colour: str,
          text: str) -> None:  # fmt: skip
    """A marked configuration: the point, and its parameters beside it."""
    (mark,) = ax.plot(
        candidate.response_s, candidate.noise_deg, marker=marker, markersize=size, color=colour,
        markeredgecolor="black", markeredgewidth=1.2, linestyle="none", zorder=5,
        label=f"{text} ({candidate.noise_deg:.4f}°, {candidate.response_s:.3f} s)",
    )  # fmt: skip
    mark.set_gid(gid)
