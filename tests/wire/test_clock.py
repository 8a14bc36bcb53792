"""tiltlog.wire.clock's boot spans: the runs of one boot, however the boots go."""

from __future__ import annotations

import numpy as np
import pytest

from tiltlog.wire.clock import boot_spans


def naive_spans(boot) -> list[tuple[int, int]]:
    spans = []
    for i, b in enumerate(boot):
        if spans and boot[spans[-1][0]] == b:
            spans[-1] = (spans[-1][0], i + 1)
        else:
            spans.append((i, i + 1))
    return spans


@pytest.mark.parametrize("seed", range(20))
def test_boot_spans_are_the_runs_of_equal_boots(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 40))
    boot = np.cumsum(rng.random(n) < 0.1) if seed % 2 else rng.integers(0, 3, n)
    assert boot_spans(boot.astype(np.int32)) == naive_spans(boot.tolist())


def test_one_boot_and_a_boot_that_comes_back_are_told_apart():
    assert boot_spans(np.array([4, 4, 4])) == [(0, 3)]
    assert boot_spans(np.array([4, 5, 4])) == [(0, 1), (1, 2), (2, 3)]
