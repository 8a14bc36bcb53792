"""How a sweep is cut into blocks of configurations that fit a memory budget.

A sweep's filter runs all its configurations in one pass over the samples, and its metrics need
each configuration's whole series (the noise's quartiles are order statistics). Holding every
series at once costs 8 bytes per sample·configuration: 29 MB a configuration for an hour at
1 kHz, 29 GB for a thousand of them. So the configurations run in blocks, each block's series
scored (and written, when asked) and then dropped; the block's size follows the budget, and the
blocks are made about equal so the last is not a sliver (the filter is fastest with many
configurations side by side).
"""

from __future__ import annotations

import math

from tiltlog.errors import ConfigError

# What one replay's arrays may take: the recording's columns (~120 bytes a sample with the
# baselines), the metrics' scratch (48 bytes a sample on two cores) and one block of series
# (each Kalman configuration's angle, and its bias when written, 8 bytes a sample each) in
# what is left (tiltlog.replay.block_budget). An hour at 1 kHz peaks at ~1.4 GB with it
# however many configurations are swept.
DEFAULT_BUDGET_BYTES = 1 << 30
MIN_BUDGET_BYTES = 1 << 20


def parse_size(text: str, option: str = "--memory") -> int:
    """'512M', '2G', '1.5G', '800000' (bytes) -> bytes; one sentence if it is not a size."""
    units = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    cleaned = text.strip().upper().removesuffix("B").removesuffix("I")
    number, unit = cleaned, ""
    if cleaned and cleaned[-1] in units:
        number, unit = cleaned[:-1], cleaned[-1]
    try:
        value = float(number)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(
            f"{option} {text!r} is not a size; give bytes or a number with K, M or G, e.g. 512M."
        )
    return int(value * units[unit])


def block_sizes(n_configs: int, n_samples: int, *, bytes_per_value: int, budget_bytes: int
                ) -> list[int]:  # fmt: skip
    """Sizes of consecutive blocks covering n_configs configurations, each within the budget
    (at least one configuration a block, however small the budget), about equal."""
    if n_configs <= 0:
        return []
    per_config = max(1, n_samples) * bytes_per_value
    fits = max(1, budget_bytes // per_config)
    count = math.ceil(n_configs / fits)
    base, extra = divmod(n_configs, count)
    return [base + 1] * extra + [base] * (count - extra)
