"""tiltlog replay -o: the replayed MCAP keeps the recording's layout (chunk groups, every
metadata record in order) so it loads and replays like its source, and its /replay/kalman
topics carry the filter's own bias estimate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.helpers.realclients import check_mcap
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.kalman import kalman_reference
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.outputs.report import results_json
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, prepare

GRID = kalman_grid("0.001,0.01", "0.003,0.0003", None)
OPTIONS = ReplayOptions(configs=GRID, filters=("kalman", "complementary"))


def _replay(path: Path, out: Path | None = None, options: ReplayOptions = OPTIONS):
    run = run_replay(
        ReplayRequest(files=(path,), options=options, mcap_out=out), show_progress=False
    )
    return run.results[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """`tiltlog simulate steps -o r.mcap --faults reset:2.5`, replayed to r1.mcap, and r1.mcap
    replayed again to r2.mcap."""
    folder = tmp_path_factory.mktemp("replayed")
    source, once, twice = folder / "r.mcap", folder / "r1.mcap", folder / "r2.mcap"
    simulate_to_file("steps", source, options={"seed": "1", "faults": "reset:2.5"})
    _replay(source, once)
    _replay(once, twice)
    return source, once, twice


def _messages(path: Path, topic: str) -> list[dict]:
    with path.open("rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def _summary(path: Path):
    with path.open("rb") as f:
        return make_reader(f).get_summary()


# ---- the Kalman topics carry the bias ----
def test_kalman_topics_carry_the_bias_the_filter_estimated_and_complementary_none(files):
    source, once, _ = files
    inputs = prepare(open_recording(source))
    starts = [s.lo for s in inputs.spans]
    assert len(starts) == 2  # the reset: the filters start over at its first sample
    for i, config in enumerate(GRID):
        body = _messages(once, f"/replay/kalman_{i:02d}")
        assert len(body) == len(inputs.t)
        assert {m["config"] for m in body} == {
            f"q={config.q_angle:g},qb={config.q_bias:g},r={config.r_measure:g}"
        }
        # the scalar reference loop (tiltlog.kalman.kalman_reference), boot by boot
        angle, bias = [], []
        for span in inputs.spans:
            a, b = kalman_reference(inputs.acc_angle[span.lo : span.hi],
                                    inputs.gyro_rate[span.lo : span.hi],
                                    inputs.dt[span.lo : span.hi], config)  # fmt: skip
            angle += a
            bias += b
        got = np.array([m["bias_dps"] for m in body])  # 9 significant digits
        np.testing.assert_allclose(got, bias, rtol=1e-8, atol=1e-15)
        np.testing.assert_allclose([m["angle_deg"] for m in body], angle, rtol=1e-8, atol=1e-12)
        assert all(got[s] == 0.0 for s in starts)  # the bias state starts at 0 at each boot
        assert np.abs(got).max() > 1e-3  # and is estimated: not a column of zeros
    assert {m["bias_dps"] for m in _messages(once, "/replay/complementary")} == {None}


# ---- chunk groups ----
def _chunk_topics(path: Path) -> list[set[str]]:
    summary = _summary(path)
    topic = {cid: ch.topic for cid, ch in summary.channels.items()}
    return [{topic[c] for c in ci.message_index_offsets} for ci in summary.chunk_indexes]


def _frame_chunk_bytes(path: Path) -> int:
    """Bytes a reader of /imu/frames decompresses: the chunks that hold any frame batch."""
    summary = _summary(path)
    frames = {cid for cid, ch in summary.channels.items() if ch.topic == layout.FRAMES.topic}
    return sum(ci.uncompressed_size for ci in summary.chunk_indexes
               if frames & set(ci.message_index_offsets))  # fmt: skip


def test_frames_and_replayed_topics_are_in_chunks_of_their_own(files):
    source, once, twice = files
    for path in files:
        chunks = _chunk_topics(path)
        assert any(layout.FRAMES.topic in c for c in chunks)
        for topics in chunks:
            if layout.FRAMES.topic in topics:
                assert topics == {layout.FRAMES.topic}, (path.name, topics)
            replayed = {t for t in topics if t.startswith(layout.REPLAY_PREFIX)}
            assert not replayed or replayed == topics, (path.name, topics)
        groups = {t.topic: t.chunk_group for t in layout.RECORDED_TOPICS}
        assert all(len({groups.get(t, -1) for t in c}) == 1 for c in chunks)
    # so a replayed file's samples cost what its source's do: the frame messages only
    assert _frame_chunk_bytes(once) == _frame_chunk_bytes(twice) == _frame_chunk_bytes(source)
    check_mcap(once)  # and Foxglove's reader opens it, every message fitting its schema


# ---- metadata, and replaying a replayed file ----
def _figures(result) -> str:
    trial = results_json([result])["trials"][0]
    trial.pop("file")
    return json.dumps(trial, sort_keys=True)


def test_a_replayed_file_keeps_every_metadata_record_and_replays_the_same(files):
    source, once, twice = files
    original = open_recording(source)
    assert [r.boot for r in original.device_records] == [0, 1, 1]  # one per boot, and at close
    for path in (once, twice):
        replayed = open_recording(path)
        names = [name for name, _ in replayed.metadata_records]
        assert names.count(layout.META_REPLAY) == 1  # this replay's, not the source's too
        assert replayed.metadata_records[:-1] == original.metadata_records
        assert replayed.metadata_records[-1][0] == layout.META_REPLAY
        assert replayed.device_records == original.device_records
        assert replayed.session == original.session
        assert replayed.link_summary == original.link_summary
    # the same figures from the recording, its replayed file and that one's replayed file
    figures = _figures(_replay(source))
    assert _figures(_replay(once)) == figures
    assert _figures(_replay(twice)) == figures
    # a replayed file replayed again: its /replay topics replaced, not doubled
    topics = [ch.topic for ch in _summary(twice).channels.values()]
    assert sorted(t for t in topics if t.startswith(layout.REPLAY_PREFIX)) == [
        "/replay/complementary", "/replay/kalman_00", "/replay/kalman_01", "/replay/kalman_02",
        "/replay/kalman_03",
    ]  # fmt: skip
    assert len(topics) == len(set(topics))
    counts = open_recording(twice).topic_counts
    assert counts["/replay/kalman_00"] == len(_replay(source).t)
    for topic, count in original.topic_counts.items():
        assert counts[topic] == count
