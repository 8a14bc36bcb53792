"""One way to time a subject against its baseline: interleaved, the same number of repeats.

The machine is shared and noisy. Timing the baseline once and the subject as best of 20 lets a
burst of load land on one side only, so ratios swung 28–70× between runs. Here each repeat runs
the baseline and then the subject back to back (alternating which goes first), so load that
comes and goes hits both alike, and both the minimum (the machine's best) and the median (what a
user sees) are reported, with the ratio of each.

    from harness import compare, print_comparison
    result = compare("mcap iter_messages", baseline, "tiltlog load", subject, repeats=7)
    print_comparison(result, unit_count=n_samples, unit="sample")
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Timing:
    name: str
    seconds: tuple[float, ...]  # one per repeat

    @property
    def best(self) -> float:
        return min(self.seconds)

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)


@dataclass(frozen=True)
class Comparison:
    baseline: Timing
    subject: Timing

    @property
    def ratio_best(self) -> float:
        """subject time / baseline time at their minimums (< 1: the subject is faster)."""
        return self.subject.best / self.baseline.best

    @property
    def ratio_median(self) -> float:
        return self.subject.median / self.baseline.median


def timed(call: Callable[[], object]) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def compare(
    baseline_name: str,
    baseline: Callable[[], object],
    subject_name: str,
    subject: Callable[[], object],
    *,
    repeats: int = 5,
    warmup: bool = True,
) -> Comparison:
    """Runs baseline and subject ``repeats`` times each, interleaved (the order alternates every
    repeat), after one untimed warm-up call of each when ``warmup`` (compiles, caches)."""
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, not {repeats}")
    if warmup:
        baseline()
        subject()
    base, subj = [], []
    for k in range(repeats):
        if k % 2 == 0:
            base.append(timed(baseline))
            subj.append(timed(subject))
        else:
            subj.append(timed(subject))
            base.append(timed(baseline))
    return Comparison(Timing(baseline_name, tuple(base)), Timing(subject_name, tuple(subj)))


def figure(value: float) -> str:
    """Three significant digits in plain notation (998, 1316, 2.61, 0.0345): per-unit times are
    read side by side, and 1.32e+03 beside 998 hides which is larger."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    rounded = float(f"{value:.3g}")  # first, so that 99.96 is 100, not 100.0
    decimals = max(0, 2 - math.floor(math.log10(abs(rounded))))
    return f"{rounded:.{decimals}f}"


def print_comparison(
    result: Comparison,
    *,
    unit_count: float | None = None,
    unit: str = "item",
    scale: float = 1e9,
    scale_name: str = "ns",
) -> None:
    """Both timings (minimum and median, and per unit when ``unit_count`` is given) and the
    subject/baseline ratio at each."""
    width = max(40, len(result.baseline.name), len(result.subject.name))
    for timing in (result.baseline, result.subject):
        line = f"  {timing.name:<{width}} min {timing.best:9.4f} s   median {timing.median:9.4f} s"
        if unit_count:
            per_min = figure(timing.best / unit_count * scale)
            per_median = figure(timing.median / unit_count * scale)
            line += f"   ({per_min} / {per_median} {scale_name} per {unit})"
        print(line)
    print(
        f"  ratio {result.subject.name} / {result.baseline.name}: "
        f"{result.ratio_best:.3g}x (min), {result.ratio_median:.3g}x (median)"
    )
