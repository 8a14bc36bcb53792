"""The demo's closing table: every finding of the study beside tiltlog's trials, one row each
(tiltlog.outputs.study_findings judges them), under a title that names the simulator's profile.

It is meant to be read on a terminal: at most ``WIDTH`` characters a line.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

from tiltlog.outputs.study_findings import (
    FIGURE_TOLERANCE,
    NEAR_PERFECT_SINE,
    SINE_LIKE,
    SMOOTHER,
    Check,
)

WIDTH = 100
_AGREES = {True: "yes", False: "no", None: "—"}


def summary_table(checks: Sequence[Check], *, profile: str, trials: int) -> str:
    """The table, its title and the rules it judges by."""
    n = f"{trials} trial{'s' * (trials != 1)}"
    lines = [f"The study beside tiltlog (profile {profile}, {n} per experiment):"]
    header = ("exp", "finding", "study", "tiltlog", "agrees")
    rows, last = [], None
    for check in checks:
        exp = check.experiment
        label = f"{exp.number} {exp.value}" if exp != last else ""
        last = exp
        rows.append((label, check.what, check.study, check.tiltlog, _AGREES[check.agrees]))
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, tuple("-" * w for w in widths), *rows):
        cells = [c.ljust(w) for c, w in zip(row[:-1], widths)] + [row[-1]]
        lines.append("  " + "  ".join(cells).rstrip())
    judged = [c for c in checks if c.agrees is not None]
    agreed = sum(1 for c in judged if c.agrees)
    angles = next((list(c.figures) for c in checks if c.experiment.number == 3 and c.figures), [])
    at = f" ({', '.join(angles)}°)" if angles else ""
    rules = (
        f"{agreed} of {len(judged)} findings agree. std: IQR outliers out, mean of trials, "
        f"agrees within ±{100 * FIGURE_TOLERANCE:.0f} %. Kalman error: each hold's mean minus "
        f"its reference{at}, mean of trials; restarted: the study's procedure, the filter "
        "started afresh at each hold; judged: what the restart adds. Settling: into ±0.5°, from "
        "the step's start. Sine R²: the share of each swing's variance a sinusoid explains "
        f"(acc ≥ {SINE_LIKE:g}, Kalman ≥ {NEAR_PERFECT_SINE:g}); roughness: RMS of the second "
        f"difference, acc's ≥ {SMOOTHER:g}× the Kalman's."
    )
    lines += textwrap.wrap(rules, WIDTH, initial_indent="  ", subsequent_indent="  ")
    return "\n".join(lines)
