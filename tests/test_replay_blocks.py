"""A sweep in blocks within a memory budget: every figure, series and output file is the same
however the sweep is cut, and the same as each configuration replayed alone."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.helpers.recordings import simulated_on_first_use
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.kalman import usable_cores
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.outputs.report import format_results, results_json
from tiltlog.recording.reader import open_recording
from tiltlog.replay import SCRATCH_ROWS, ReplayOptions, block_budget, prepare, replay_recording

SMALL = 1 << 20  # the least budget: 20 s at 1 kHz with bias is 320 kB a configuration
GRID = kalman_grid("1e-4:1e-2:4log", "0.001,0.01", "0.01,0.1")  # 16 configurations


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    return simulated_on_first_use(tmp_path_factory.mktemp("blocks"), {
        "steps": ("steps", {"seed": "4", "rate": "1000"}),
        "wheel": ("wheel", {"seed": "4", "rate": "1000", "duration": "12"}),
    })  # fmt: skip


def _blocks(recordings, name, budget):
    calls = []
    inputs = prepare(open_recording(recordings(name)))
    result = replay_recording(
        inputs,
        ReplayOptions(configs=GRID, filters=("kalman", "complementary"),
                      memory_budget_bytes=budget),
        series=lambda labels, angle, bias: calls.append((labels, angle.copy(), bias)),
        keep_series=False,
    )  # fmt: skip
    return inputs, result, calls


@pytest.mark.parametrize("name", ["steps", "wheel"])
def test_a_sweep_cut_into_blocks_scores_as_one_block_and_as_each_alone(recordings, name):
    inputs, small, calls = _blocks(recordings, name, SMALL)
    _, large, _ = _blocks(recordings, name, 1 << 30)
    # configurations of 8-byte samples within what the budget leaves beside the columns
    left = block_budget(inputs, {"gyro": np.empty(len(inputs.t)), "board": np.empty(len(inputs.t))},
                        SMALL)  # fmt: skip
    fits = max(1, left // (len(inputs.t) * 8))
    assert len(calls) == -(-16 // fits) > 1  # cut into several blocks ...
    assert [label for labels, _, _ in calls for label in labels] == list(small.labels)
    # ... and every figure is the same to the last bit as in one block
    assert json.dumps(results_json([small])) == json.dumps(results_json([large]))
    assert format_results([small]) == format_results([large])
    assert small.names == large.names
    assert not any(label in small.estimates for label in small.labels)  # none kept
    for labels, angle, _ in calls:
        for label, row in zip(labels, angle):
            config = GRID[small.labels.index(label)]
            alone = replay_recording(inputs, ReplayOptions(configs=(config,)))
            # the series handed over are the filter's, as a replay of it alone keeps it
            np.testing.assert_array_equal(row, alone.estimates["kalman"])
            for metric, by_estimate in small.metrics.items():
                if isinstance(by_estimate, dict) and label in by_estimate:
                    assert repr(by_estimate[label]) == repr(alone.metrics[metric]["kalman"])
            assert small.noise_from_s[label] == alone.noise_from_s["kalman"]


def test_the_outputs_stream_to_the_same_files_whatever_the_budget(recordings, tmp_path):
    path = recordings("steps")
    files = {}
    for budget in (SMALL, 1 << 30):
        folder = tmp_path / str(budget)
        folder.mkdir()
        options = ReplayOptions(configs=GRID, filters=("kalman", "complementary"),
                                memory_budget_bytes=budget)  # fmt: skip
        run_replay(
            ReplayRequest(files=(path,), options=options, mcap_out=folder / "r.mcap",
                          csv_out=folder / "r.csv"),
            show_progress=False,
        )  # fmt: skip
        assert sorted(p.name for p in folder.iterdir()) == ["r.configs.csv", "r.csv", "r.mcap"]
        with (folder / "r.mcap").open("rb") as f:
            read = make_reader(f).iter_messages(log_time_order=False)
            messages = [(c.topic, m.log_time, m.data) for _, c, m in read]
        files[budget] = ((folder / "r.csv").read_bytes(), messages)
    assert files[SMALL] == files[1 << 30]
    csv, messages = files[SMALL]
    topics = {topic for topic, _, _ in messages}
    assert {f"/replay/kalman_{i:02d}" for i in range(16)} | {"/replay/complementary"} <= topics
    assert csv.split(b"\n", 1)[0].count(b",replay_kalman_") == 16


def test_the_budget_counts_the_columns_the_replay_holds(recordings):
    inputs = prepare(open_recording(recordings("steps")))
    n = len(inputs.t)
    gyro = np.empty(n)
    baselines = {"acc": inputs.acc_angle, "gyro": gyro}  # acc: the column itself, counted once
    columns = sum(v.nbytes for v in vars(inputs).values() if isinstance(v, np.ndarray))
    scratch = SCRATCH_ROWS * usable_cores() * n * 8
    budget = 1 << 30
    assert block_budget(inputs, baselines, budget) == budget - columns - gyro.nbytes - scratch
    assert block_budget(inputs, baselines, 1 << 20) == 0  # less than the columns: one a block
