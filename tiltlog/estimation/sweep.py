"""Filter configurations from command-line values: one value, a list, or a range.

    0.001                   one value
    0.0005,0.001,0.002      a list
    1e-4:1e-2:9log          9 values spaced evenly in log (a geometric range)
    0.01:0.05:5             5 values spaced evenly (a linear range), ends included

Several parameters with several values form a grid (every combination). Invalid values become
one sentence naming the option and what was wrong.
"""

from __future__ import annotations

import itertools
import math
import re

import numpy as np

from tiltlog.errors import ConfigError
from tiltlog.kalman import KalmanConfig

MAX_CONFIGS = 100_000  # beyond this a sweep is almost certainly a typo (and would not fit)
_RANGE = re.compile(r"^\s*([^:]+):([^:]+):(\d+)\s*(log|lin)?\s*$")


def parse_values(option: str, text: str, *, positive: bool = True) -> tuple[float, ...]:
    """The values one option stands for (see the module docstring for the forms)."""
    text = text.strip()
    if not text:
        raise ConfigError(f"{option} is empty; give a number, a list a,b,c or a range a:b:n.")
    match = _RANGE.match(text)
    if match:
        start, stop = _number(option, match[1]), _number(option, match[2])
        count = int(match[3])
        if count < 1:
            raise ConfigError(f"{option} {text}: a range needs at least 1 value.")
        if match[4] == "log":
            if start <= 0 or stop <= 0:
                raise ConfigError(f"{option} {text}: a log range needs positive ends.")
            values = np.geomspace(start, stop, count)
        else:
            values = np.linspace(start, stop, count)
        values = tuple(float(v) for v in values)
    else:
        values = tuple(_number(option, part) for part in text.split(","))
    if positive:
        bad = [v for v in values if not v > 0]
        if bad:
            raise ConfigError(
                f"{option} must be positive: {bad[0]:g} is not (noise variances are > 0)."
            )
    return values


def _number(option: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(
            f"{option} value {text.strip()!r} is not a number; give e.g. 0.001, "
            "0.0005,0.001 or 1e-4:1e-2:9log."
        ) from None
    if not math.isfinite(value):
        raise ConfigError(f"{option} value {text.strip()!r} is not a finite number.")
    return value


def kalman_grid(q: str | None, q_bias: str | None, r: str | None) -> tuple[KalmanConfig, ...]:
    """Every combination of the given values (defaults where an option is not given)."""
    default = KalmanConfig()
    axes = (
        parse_values("--q", q) if q else (default.q_angle,),
        parse_values("--q-bias", q_bias) if q_bias else (default.q_bias,),
        parse_values("--r", r) if r else (default.r_measure,),
    )
    count = math.prod(len(a) for a in axes)
    if count > MAX_CONFIGS:
        raise ConfigError(
            f"That sweep has {count} configurations, more than the {MAX_CONFIGS} tiltlog runs at "
            "once; use fewer values per option."
        )
    return tuple(
        KalmanConfig(q_angle=a, q_bias=b, r_measure=c) for a, b, c in itertools.product(*axes)
    )


def config_label(config: KalmanConfig) -> str:
    """A short stable label, also the replay topic's name: q=0.001,qb=0.003,r=0.03."""
    return f"q={config.q_angle:.6g},qb={config.q_bias:.6g},r={config.r_measure:.6g}"


def split_names(text: str) -> tuple[str, ...]:
    """'kalman, complementary' -> ('kalman', 'complementary')."""
    return tuple(part.strip() for part in text.split(",") if part.strip())
