"""/link by device time: one at each whole second of the recording's device time, whatever the
speed; one by the wall clock while the board says nothing; the last one holds the link
summary's counters."""

from __future__ import annotations

import json

import pytest
from mcap.reader import make_reader

from tests.helpers.realclients import check_mcap
from tests.helpers.recordings import record_bytes
from tests.helpers.streams import board_stream
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.record import RecordOptions, record_session
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.recording.writer import LINK_COUNTERS

SUMMED = ("samples", *LINK_COUNTERS)  # what the last /link and the link summary both hold


def messages_of(path, topic: str) -> list[tuple[int, dict]]:
    with open(path, "rb") as f:
        return [
            (m.log_time, json.loads(m.data))
            for _, _, m in make_reader(f).iter_messages(topics=[topic], log_time_order=True)
        ]


def assert_last_link_is_the_summary(path, links) -> None:
    summary = open_recording(path).link_summary
    assert {k: links[-1][1][k] for k in SUMMED} == {k: int(summary[k]) for k in SUMMED}
    assert links[-1][1]["device_time_s"] == pytest.approx(float(summary["duration_s"]))


def test_a_full_speed_simulation_has_a_link_each_device_second(tmp_path):
    path = tmp_path / "static.mcap"
    simulate_to_file("static", path)  # tiltlog simulate static: 30 s of data in a wall second
    links = messages_of(path, layout.LINK.topic)
    times = [v["device_time_s"] for _, v in links]
    assert 29 <= len(links) <= 31
    # at the first sample of each whole second (the board's samples are 10 ms apart), and one
    # more at the last sample (29.99 s: the 30 s one is past the requested end by 2 µs)
    per_second = times[:-1]
    assert per_second == pytest.approx([k + 1 for k in range(len(per_second))], abs=0.01)
    assert all(b > a for a, b in zip(times, times[1:]))
    assert [v["sample_rate_hz"] for _, v in links] == pytest.approx([100.0] * len(links), rel=1e-4)
    assert [v["samples"] for _, v in links[:-1]] == [100 * t + 1 for t in range(1, len(links))]
    # each sits at its sample's log_time, on the data's timeline
    tilt_times = {lt for lt, _ in messages_of(path, layout.TILT.topic)}
    assert {lt for lt, _ in links} <= tilt_times
    elapsed = [v["elapsed_s"] for _, v in links]
    assert elapsed == sorted(elapsed) and elapsed[-1] < 10  # host seconds: far fewer
    assert_last_link_is_the_summary(path, links)
    check_mcap(path)  # every /link valid against tiltlog.LinkStats, as Foxglove reads it


def test_a_stall_at_full_speed_shows_as_a_low_rate_and_the_frames_lost(tmp_path):
    path = tmp_path / "stall.mcap"
    simulate_to_file("static", path, options={"duration": "10", "faults": "stall:5/2.5"})
    links = [v for _, v in messages_of(path, layout.LINK.topic)]
    after = next(v for v in links if v["frames_lost"] > 0)  # the first after the gap
    assert after["sample_rate_hz"] < 50  # a 2.5 s gap in the samples since the previous one
    assert all(
        v["sample_rate_hz"] == pytest.approx(100.0, rel=1e-4) for v in links if v is not after
    )
    gaps = [b["device_time_s"] - a["device_time_s"] for a, b in zip(links, links[1:])]
    assert max(gaps) > 2.5  # no /link inside the gap: no device second passed in it


def test_a_stalled_realtime_board_gets_a_link_by_the_wall_clock(tmp_path):
    path = tmp_path / "stall.mcap"
    url = "sim://static?speed=realtime&faults=stall:1/2"  # two wall seconds without a byte
    record_session(RecordOptions(port=url, output=path, duration_s=3))
    links = [v for _, v in messages_of(path, layout.LINK.topic)]
    silent = [v for v in links if v["sample_rate_hz"] == 0]
    assert silent, links  # the board said nothing for two wall seconds: at least one shows it
    resumed = next(v for v in links if v["frames_lost"] > 0)
    for v in silent:
        # at the last sample before the stall, later in host time each
        assert v["device_time_s"] < resumed["device_time_s"] - 1.5
        assert v["samples"] < resumed["samples"]
    elapsed = [v["elapsed_s"] for v in silent]
    assert elapsed == sorted(elapsed)
    assert_last_link_is_the_summary(path, messages_of(path, layout.LINK.topic))
    check_mcap(path)


def test_the_writer_puts_a_link_at_each_whole_device_second(tmp_path):
    """The writer alone, on a board's stream of 1234 samples 10 ms apart from one read every
    10 ms of host time: /link at exactly 1 s, 2 s … 12 s of device time and at the end."""
    data, _ = board_stream(1234)
    path = tmp_path / "r.mcap"
    record_bytes(path, data)
    links = messages_of(path, layout.LINK.topic)
    times = [v["device_time_s"] for _, v in links]
    assert times == pytest.approx([*range(1, 13), 12.33])
    assert [v["samples"] for _, v in links] == [*(100 * k + 1 for k in range(1, 13)), 1234]
    assert [v["sample_rate_hz"] for _, v in links] == pytest.approx([100.0] * 13)
    assert_last_link_is_the_summary(path, links)
