"""The registry scores a block of estimates as it scores a dict of them, and the per-estimate
metrics alone for a block whose recording was checked already."""

import numpy as np
import pytest

from tests.metrics.same import same
from tiltlog.errors import DataError
from tiltlog.metrics.holds import Hold
from tiltlog.metrics.noise import Window
from tiltlog.metrics.registry import (
    METRICS,
    MetricInputs,
    compute_estimate_metrics,
    compute_metrics,
)
from tiltlog.metrics.rows import EstimateBlock

RATE_HZ = 100.0


def recording(rng, k=3):
    levels = (0.0, 30.0, 45.0)
    truth = np.concatenate([np.full(700, level) for level in levels])
    t = np.arange(truth.size) / RATE_HZ
    acc = truth + rng.normal(0, 0.3, truth.size)
    gyro = truth + np.cumsum(rng.normal(0, 0.01, truth.size))
    kalman = truth + rng.normal(0, 0.1, (k, truth.size))
    holds = (Hold(0.5, 6.5, 0.0), Hold(7.5, 13.5, 30.0), Hold(14.5, 20.5, 45.0))
    return t, truth, acc, gyro, kalman, holds


NAMES = ["noise", "drift", "accuracy", "steps", "truth"]


def test_a_block_scores_as_a_dict_does(backend):
    t, truth, acc, gyro, kalman, holds = recording(np.random.default_rng(0))
    labels = [f"kalman[{i}]" for i in range(len(kalman))]
    windows = {label: Window(t.size, ((0, 50 * i),)) for i, label in enumerate(labels)}
    masks = {label: w.mask() for label, w in windows.items()}
    common = dict(t=t, holds=holds, truth=truth, kalman_bias_dps=0.01)
    as_dict = MetricInputs(estimates={"acc": acc, "gyro": gyro, **dict(zip(labels, kalman))},
                           noise_windows=masks, **common)  # fmt: skip
    expected = compute_metrics(NAMES, as_dict)
    block = MetricInputs(estimates=EstimateBlock(labels, kalman), noise_windows=windows,
                         lookup={"acc": acc, "gyro": gyro}, **common)  # fmt: skip
    scored = compute_estimate_metrics(NAMES, block)
    assert set(scored) == {"noise", "accuracy", "steps", "truth"}  # drift: the recording's
    for name, by_label in scored.items():
        assert same(by_label, {label: expected[name][label] for label in labels}), name
    everything = compute_metrics(NAMES, block)
    assert same(everything["drift"], expected["drift"])  # the gyro angle from the lookup


def test_only_per_estimate_metrics_skip_the_recording_checks():
    assert {m.name for m in METRICS.values() if m.per_estimate} == {
        "noise", "accuracy", "steps", "periodic", "truth"
    }  # fmt: skip
    t = np.arange(1000) / RATE_HZ
    still = MetricInputs(t=t, estimates=EstimateBlock(["k"], np.zeros((1, t.size))),
                         lookup={"acc": np.zeros(t.size)})  # fmt: skip
    with pytest.raises(DataError, match="needs a periodic motion"):
        compute_metrics(["periodic"], still)
    assert set(compute_estimate_metrics(["periodic", "axis"], still)) == {"periodic"}
