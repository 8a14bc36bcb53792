"""What every figure of a recording shares: each estimate's colour and name, titles, holds,
markers, and axes that span several cells of a grid.

An estimate keeps its colour in every figure, and its name is the one the replay tables print
(angle_acc, angle_gyro, angle_kalman, board kalman), so a figure reads beside the table.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from tiltlog.estimation.angles import HALF_TURN_DEG, wrap_deg
from tiltlog.metrics.holds import Hold
from tiltlog.outputs.report import estimate_name

# In the order legends and panels list them; "zorder" is the drawing order, back to front: the
# noisy accelerometer behind, the filters on top. The board's filter is a broad pale band under
# the host's Kalman line: they are the same filter with the same parameters (on simulated
# recordings they agree to 1e-8°), so either line drawn over the other would hide it; this way
# both show, and where they part the band shows it.
_STYLES = {
    "acc": {"color": "#8d99ab", "lw": 0.8, "zorder": 2},
    "gyro": {"color": "tab:orange", "lw": 1.0, "zorder": 3},
    "kalman": {"color": "tab:blue", "lw": 1.2, "zorder": 7},
    "board": {"color": "tab:green", "lw": 3.2, "alpha": 0.45, "zorder": 6},
    "complementary": {"color": "tab:purple", "lw": 1.0, "zorder": 4},
    "ahrs": {"color": "tab:brown", "lw": 1.0, "zorder": 5},
}
TRUTH_STYLE = {"color": "black", "lw": 0.8, "ls": (0, (2, 1.5)), "zorder": 10, "gid": "truth"}
REFERENCE_STYLE = {"color": "black", "lw": 1.0, "ls": (0, (4, 2)), "zorder": 10,
                   "gid": "reference"}  # fmt: skip
HOLD_COLOR = "0.93"
STARTUP_COLOR = "#fbe3d6"
MARKER_COLOR = "tab:red"
TRIAL_LINES = ("-", (0, (5, 2)), (0, (1, 1)), (0, (3, 1, 1, 1)))  # several trials in one panel
TRIAL_MARKERS = ("o", "s", "^", "D", "v", "P")
ANGLE = "angle (°)"
TIME = "time (s)"


def label(name: str) -> str:
    """An estimate's name as the replay tables print it."""
    return estimate_name(name)


def ordered(names: Iterable[str]) -> list[str]:
    """Estimates in the order legends list them, any others last."""
    names = list(names)
    known = [n for n in _STYLES if n in names]
    return known + [n for n in names if n not in _STYLES]


def style(name: str) -> dict:
    """Line properties of an estimate (colour, width, dashes, z-order) for Axes.plot."""
    props = dict(_STYLES.get(name, {"color": "tab:red", "lw": 1.0, "zorder": 8}))
    props["gid"] = name  # what the line is, for whoever reads the figure back (the tests)
    return props


def color(name: str) -> str:
    return style(name)["color"]


def trial_line(index: int):
    return TRIAL_LINES[index % len(TRIAL_LINES)]


def trial_marker(index: int) -> str:
    return TRIAL_MARKERS[index % len(TRIAL_MARKERS)]


def hold_spans(holds: Sequence[Hold], t_end: float) -> list[tuple[float, float, Hold]]:
    """(start, end, hold) with the end clipped to the recording (a marker's hold lasts
    until the next marker, the last one for ever)."""
    return [(h.start_s, min(h.end_s, t_end), h) for h in holds if h.start_s < t_end]


def shade_holds(ax, holds: Sequence[Hold], t_end: float, *, reference_lines: bool = False) -> None:
    """Holds as grey bands, each named by its reference angle at the top of the axes; with
    ``reference_lines`` the reference angle is drawn across the hold too."""
    transform = ax.get_xaxis_transform()
    first = True
    for start, end, hold in hold_spans(holds, t_end):
        ax.axvspan(start, end, facecolor=HOLD_COLOR, edgecolor="0.78", zorder=0, lw=0.6,
                   gid="hold", label="hold" if first else None)  # fmt: skip
        if hold.reference_deg is not None:
            ax.text((start + end) / 2, 0.98, f"{hold.reference_deg:g}°", transform=transform,
                    ha="center", va="top", fontsize=7, color="0.35")  # fmt: skip
            if reference_lines:
                ax.hlines(hold.reference_deg, start, end, **REFERENCE_STYLE,
                          label="reference angle" if first else None)  # fmt: skip
        first = False


def draw_markers(ax, markers) -> None:
    """Markers set while recording as vertical lines, each with its label beside it."""
    transform = ax.get_xaxis_transform()
    for i, marker in enumerate(markers):
        ax.axvline(marker.device_time_s, color=MARKER_COLOR, lw=0.9, ls=(0, (1, 1)),
                   zorder=11, gid="marker", label="marker" if i == 0 else None)  # fmt: skip
        if marker.label:
            ax.text(marker.device_time_s, 0.02, f" {marker.label}", transform=transform,
                    rotation=90, ha="left", va="bottom", fontsize=7,
                    color=MARKER_COLOR)  # fmt: skip


def wrapped_with_breaks(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times, angle) with the angle wrapped into [−180°, 180°) and a gap (NaN) where it
    wraps, so a line drawn through it does not cross the whole axis at every turn."""
    wrapped = np.asarray(wrap_deg(np.asarray(values, dtype=float)), dtype=float)
    jumps = np.flatnonzero(np.abs(np.diff(wrapped)) > HALF_TURN_DEG) + 1
    return np.insert(np.asarray(t, dtype=float), jumps, np.nan), np.insert(wrapped, jumps, np.nan)


def merge(fig, axes):
    """One Axes in place of ``axes`` (cells of one grid): the rectangle they cover."""
    axes = list(np.ravel(axes))
    specs = [ax.get_subplotspec() for ax in axes]
    grid = specs[0].get_gridspec()
    rows = [r for s in specs for r in s.rowspan]
    cols = [c for s in specs for c in s.colspan]
    for ax in axes:
        ax.remove()
    return fig.add_subplot(grid[min(rows) : max(rows) + 1, min(cols) : max(cols) + 1])


def legend_outside(ax, **kw):
    """A legend to the right of the axes: never over the data."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=8, frameon=False, **kw)  # fmt: skip


def suptitle(fig, trials, what: str) -> None:
    """The figure's title: the experiment (its title from tiltlog.experiments), the trial or
    how many, and what the figure shows."""
    experiments = list(dict.fromkeys(trial.result.experiment for trial in trials))
    head = "; ".join(e.title for e in experiments)
    who = trials[0].title if len(trials) == 1 else f"{len(trials)} trials"
    fig.suptitle(f"{head}, {who}: {what}")
