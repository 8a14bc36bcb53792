"""Blocks of a sweep within a memory budget, and sizes as the --memory option takes them."""

from __future__ import annotations

import pytest

from tiltlog.errors import ConfigError
from tiltlog.estimation.blocks import block_sizes, parse_size


@pytest.mark.parametrize("n_configs", [1, 7, 64, 100, 1000, 1001])
@pytest.mark.parametrize("budget", [1, 8 * 3000 * 5, 8 * 3000 * 64, 1 << 30])
def test_blocks_cover_the_sweep_within_the_budget_and_are_about_equal(n_configs, budget):
    sizes = block_sizes(n_configs, 3000, bytes_per_value=8, budget_bytes=budget)
    assert sum(sizes) == n_configs and all(size >= 1 for size in sizes)
    fits = max(1, budget // (3000 * 8))  # one configuration a block at least, however small
    assert max(sizes) <= fits
    assert max(sizes) - min(sizes) <= 1
    # no more blocks than the budget needs
    assert len(sizes) == -(-n_configs // fits)


def test_no_configurations_no_blocks():
    assert block_sizes(0, 3000, bytes_per_value=8, budget_bytes=1 << 30) == []


@pytest.mark.parametrize(
    ("text", "expected"),
    [("512M", 512 << 20), ("1G", 1 << 30), ("1.5g", 3 << 29), ("800000", 800_000),
     ("2GB", 2 << 30), ("64KiB", 64 << 10), ("4 G", 4 << 30)],
)  # fmt: skip
def test_sizes_read_as_bytes(text, expected):
    assert parse_size(text) == expected


@pytest.mark.parametrize("text", ["", "lots", "-1G", "0", "1X", "nanG", "infM"])
def test_a_size_that_is_not_one_is_one_sentence(text):
    with pytest.raises(ConfigError, match=r"^--memory .* is not a size; give bytes or a number"):
        parse_size(text)
