"""The demo's closing table: one row per finding, the profile in its title, within 100
characters a line, and a count of the findings that agree."""

from __future__ import annotations

from tiltlog.experiments import Experiment
from tiltlog.outputs.study_findings import Check
from tiltlog.outputs.study_summary import WIDTH, summary_table

CHECKS = (
    Check(Experiment.STATIC, "acc std °", "0.192", "0.183 (-4.4 %)", True),
    Check(Experiment.STATIC, "gyro std °", "0.136", "0.082 (-39.7 %)", False),
    Check(Experiment.ANGLES, "Kalman error, restarted", "grows with the angle",
          "+0.02 +0.05 +0.09 +0.13 °", True, {"0": 0.02, "30": 0.05, "45": 0.09, "60": 0.13}),
    Check(Experiment.ANGLES, "… not restarted", "(not its procedure)",
          "+0.18 +0.13 +0.10 +0.07 °", None, {"0": 0.18, "30": 0.13, "45": 0.10, "60": 0.07}),
    Check(Experiment.WHEEL, "acc angle, sine R²", "resembles a sine wave", "not measured", None),
)  # fmt: skip


def test_it_names_the_profile_and_gives_each_finding_a_row_under_its_experiment():
    lines = summary_table(CHECKS, profile="study", trials=3).splitlines()
    assert lines[0] == "The study beside tiltlog (profile study, 3 trials per experiment):"
    assert lines[1].split() == ["exp", "finding", "study", "tiltlog", "agrees"]
    rows = lines[3:8]
    assert rows[0].split()[:2] == ["1", "static"] and rows[0].endswith("  yes")
    assert rows[1].startswith("   ") and rows[1].endswith("  no")  # same experiment: no label
    assert rows[2].split()[:2] == ["3", "angles"] and "+0.02 +0.05 +0.09 +0.13 °" in rows[2]
    assert rows[3].endswith("  —") and rows[4].split()[:2] == ["5", "wheel"]
    # the columns line up: each row's study text starts where the header's does
    at = lines[1].index("study")
    assert all(row[at:].startswith(c.study) for row, c in zip(rows, CHECKS))


def test_it_counts_only_the_judged_findings_and_states_its_rules():
    text = summary_table(CHECKS, profile="datasheet", trials=1)
    assert "(profile datasheet, 1 trial per experiment)" in text
    assert "2 of 3 findings agree." in text  # yes, no, yes; the two "—" are not judged
    assert "its reference (0, 30, 45, 60°)" in " ".join(text.split())
    assert "agrees within ±20 %" in text


def test_every_line_fits_a_terminal():
    for line in summary_table(CHECKS, profile="datasheet", trials=3).splitlines():
        assert len(line) <= WIDTH, line
