"""Sweep values from the command line: lists, linear and log ranges, and clear refusals."""

import pytest

from tiltlog.errors import ConfigError
from tiltlog.estimation.sweep import config_label, kalman_grid, parse_values


def test_forms():
    assert parse_values("--q", "0.001") == (0.001,)
    assert parse_values("--q", "0.0005, 0.001,0.002") == (0.0005, 0.001, 0.002)
    assert parse_values("--q", "1e-4:1e-2:3log") == pytest.approx((1e-4, 1e-3, 1e-2))
    assert parse_values("--q", "0.01:0.05:5") == pytest.approx((0.01, 0.02, 0.03, 0.04, 0.05))
    assert parse_values("--q", "0.01:0.05:5lin") == pytest.approx((0.01, 0.02, 0.03, 0.04, 0.05))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("-1", "must be positive"),
        ("0", "must be positive"),
        ("abc", "is not a number"),
        ("1e-4:1e-2:0log", "at least 1 value"),
        ("0:1:3log", "positive ends"),
        ("nan", "not a finite number"),
        ("", "is empty"),
    ],
)
def test_refusals_are_sentences(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_values("--q", text)


def test_grid_is_every_combination_with_defaults_elsewhere():
    grid = kalman_grid("0.001,0.002", None, "0.01:0.03:3")
    assert len(grid) == 6
    assert {c.q_bias for c in grid} == {0.003}
    pairs = {(c.q_angle, round(c.r_measure, 9)) for c in grid}
    assert pairs == {(q, r) for q in (0.001, 0.002) for r in (0.01, 0.02, 0.03)}
    assert config_label(grid[0]) == "q=0.001,qb=0.003,r=0.01"


def test_a_huge_grid_is_refused():
    with pytest.raises(ConfigError, match="configurations"):
        kalman_grid("1e-5:1:100log", "1e-5:1:100log", "1e-3:1:100log")
