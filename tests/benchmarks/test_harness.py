"""benchmarks/harness.py: compare() interleaves baseline and subject and reports min, median and
their ratios right; and every benchmark imports it (issue 13: one way to time, interleaved).

The timings are driven by a fake clock: each call advances it by a duration the test chose, so
the expected minimum, median and ratios are worked out here by hand, not with the harness's own
arithmetic."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from benchmarks import harness

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"

# Being converted to the harness now, by others working on issue 13 (metrics.py and
# firmware_step.py are new benchmarks): listed so that this test fails until each of them exists
# and times with the harness.
EXPECTED = (
    "replay.py",
    "replay_filter.py",
    "record.py",
    "sim.py",
    "metrics.py",
    "firmware_step.py",
)

# from harness import …  |  from benchmarks.harness import …  |  import [benchmarks.]harness  |
# from benchmarks import …, harness
IMPORTS_HARNESS = re.compile(
    r"^\s*(from\s+(benchmarks\.)?harness\s+import\b|import\s+(benchmarks\.)?harness\b"
    r"|from\s+benchmarks\s+import\s+([\w\s,]*,\s*)?harness\b)",
    re.M,
)


class FakeClock:
    """Stands for the time module inside the harness: perf_counter() reads a clock that only
    the calls under test move."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        return self.now


def scripted(clock: FakeClock, calls: list[str], tag: str, durations: list[float]):
    """A callable that logs ``tag`` and takes the next of ``durations`` on the fake clock."""
    remaining = iter(durations)

    def call() -> None:
        calls.append(tag)
        clock.now += next(remaining)

    return call


@pytest.fixture
def clock(monkeypatch) -> FakeClock:
    fake = FakeClock()
    monkeypatch.setattr(harness, "time", fake)
    return fake


def test_compare_alternates_who_goes_first_after_one_untimed_warmup_of_each(clock):
    calls: list[str] = []
    # the first duration of each is the warm-up's: 100 s, which must not be in any timing
    baseline = scripted(clock, calls, "b", [100.0, 3.0, 1.0, 2.0, 5.0, 4.0])
    subject = scripted(clock, calls, "s", [100.0, 30.0, 12.0, 20.0, 50.0, 40.0])
    result = harness.compare("base", baseline, "subj", subject, repeats=5)
    assert calls == ["b", "s", "b", "s", "s", "b", "b", "s", "s", "b", "b", "s"]
    assert result.baseline == harness.Timing("base", (3.0, 1.0, 2.0, 5.0, 4.0))
    assert result.subject == harness.Timing("subj", (30.0, 12.0, 20.0, 50.0, 40.0))
    assert (result.baseline.best, result.baseline.median) == (1.0, 3.0)
    assert (result.subject.best, result.subject.median) == (12.0, 30.0)
    assert result.ratio_best == 12.0  # 12 / 1: the minimums, each on its own side
    assert result.ratio_median == 10.0  # 30 / 3


def test_compare_without_warmup_times_every_call_and_an_even_count_has_a_midpoint_median(clock):
    calls: list[str] = []
    baseline = scripted(clock, calls, "b", [4.0, 1.0, 3.0, 2.0])
    subject = scripted(clock, calls, "s", [2.0, 8.0, 6.0, 4.0])
    result = harness.compare("base", baseline, "subj", subject, repeats=4, warmup=False)
    assert calls == ["b", "s", "s", "b", "b", "s", "s", "b"]
    assert result.baseline.seconds == (4.0, 1.0, 3.0, 2.0)
    assert result.subject.seconds == (2.0, 8.0, 6.0, 4.0)
    assert result.baseline.median == 2.5  # (2 + 3) / 2
    assert result.subject.median == 5.0  # (4 + 6) / 2
    assert result.ratio_best == 2.0  # 2 / 1
    assert result.ratio_median == 2.0  # 5 / 2.5


def test_compare_refuses_no_repeats():
    with pytest.raises(ValueError, match="repeats must be at least 1, not 0"):
        harness.compare("base", lambda: None, "subj", lambda: None, repeats=0)


def test_print_comparison_shows_min_median_per_unit_and_both_ratios(capsys):
    result = harness.Comparison(
        harness.Timing("bare", (2.0, 1.0, 4.0)), harness.Timing("ours", (6.0, 5.0, 30.0))
    )
    harness.print_comparison(result, unit_count=1000, unit="frame", scale=1e3, scale_name="ms")
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        f"  {'bare':<40} min    1.0000 s   median    2.0000 s   (1.00 / 2.00 ms per frame)",
        f"  {'ours':<40} min    5.0000 s   median    6.0000 s   (5.00 / 6.00 ms per frame)",
        "  ratio ours / bare: 5x (min), 3x (median)",
    ]


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        (998.4, "998"),
        (1316.2, "1320"),
        (2.614, "2.61"),
        (0.03451, "0.0345"),
        (99.96, "100"),  # rounded before the decimals are chosen
        (0.9996, "1.00"),
        (0.0, "0"),
        (float("nan"), "nan"),
    ],
)
def test_figure_is_three_significant_digits_in_plain_notation(value, shown):
    assert harness.figure(value) == shown


def benchmark_files() -> list[str]:
    found = {path.name for path in BENCHMARKS.glob("*.py")} - {"harness.py", "__init__.py"}
    return sorted(found | set(EXPECTED))


@pytest.mark.parametrize("name", benchmark_files())
def test_every_benchmark_times_with_the_harness(name):
    path = BENCHMARKS / name
    assert path.exists(), f"benchmarks/{name} is expected by issue 13 but does not exist yet"
    assert IMPORTS_HARNESS.search(path.read_text()), (
        f"benchmarks/{name} does not import benchmarks/harness.py"
    )


def test_the_import_check_recognises_each_way_of_importing_the_harness():
    for line in (
        "from harness import compare, print_comparison  # noqa: E402",
        "from benchmarks.harness import compare",
        "import harness",
        "    from benchmarks import harness",
        "from benchmarks import record, harness",
    ):
        assert IMPORTS_HARNESS.search(line), line
    for line in ("# timed with harness.py", "from harnesses import x", "import harnessed"):
        assert not IMPORTS_HARNESS.search(line), line
