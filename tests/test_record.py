"""`tiltlog record` through a real device node: the simulated board (the firmware's own loop on
the emulated MPU6050) served on a pty, opened by pyserial by its path, recorded with
record_session, and every file judged by Foxglove's reader (check_mcap).

The tests know what the board sent independently of the recorder: a tee between the device and
the pty keeps every byte that went into the pty, and the firmware objects (one per boot) count
the SAMPLE frames they wrote.
"""

from __future__ import annotations

import time

import numpy as np

from tests.helpers.recordings import assert_judged_complete, recorded_frames, served
from tiltlog.record import RecordOptions, record_session
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording


def test_ten_minutes_at_1khz_through_a_pty_lose_no_frame(tmp_path):
    """600 000 samples (10 min of device time at 1 kHz) recorded from a real device node:
    exactly the frames the board sent in those 10 minutes, byte for byte, nothing lost."""
    path = tmp_path / "ten_minutes.mcap"
    started = time.monotonic()
    with served("sim://static?rate=1000&duration=600&speed=max") as (bridge, tee):
        result = record_session(RecordOptions(port=bridge.path, output=path, duration_s=600))
        bridge.close()  # the board stops here: what it made beyond the pty is still counted
        tee.drain()
        sent_total = tee.samples_sent
        fw = tee.firmware
        assert fw.dropped == fw.i2c_errors == 0 and tee.fault_counts.resets == 0
    wall = time.monotonic() - started
    assert result.samples == 600_000 and result.stop_reason == "the duration"
    assert (result.frames_lost, result.crc_errors, result.resets) == (0, 0, 0)

    sent, decoder = tee.decoded()
    assert len(sent) == sent_total > 600_000  # the board ran on while the recorder stopped
    assert decoder.stats.crc_errors == decoder.stats.sequence_gaps == 0
    got = recorded_frames(path)
    assert np.array_equal(got, sent[:600_000])  # every frame of the ten minutes, as sent
    summary = open_recording(path).link_summary
    assert summary["samples"] == "600000"
    for key in (
        "frames_lost",
        "sequence_gaps",
        "crc_errors",
        "frames_truncated",
        "frames_malformed",
        "bytes_discarded",
        "resets",
    ):
        assert summary[key] == "0", (key, summary)
    assert float(summary["duration_s"]) <= 600.0
    counts = assert_judged_complete(path, 600_000)
    assert counts[layout.TRUTH.topic] == 600_000
    print(f"10-minute 1 kHz session through the pty: {wall:.1f} s wall")


def test_duration_is_device_time_and_gives_the_exact_sample_count(tmp_path):
    path = tmp_path / "d.mcap"
    with served("sim://static?rate=500&speed=max&seed=4") as (bridge, tee):
        result = record_session(
            RecordOptions(port=bridge.path, output=path, duration_s=3.0, experiment="static")
        )
        bridge.close()
        tee.drain()
    assert result.samples == 1500 and result.stop_reason == "the duration"
    sent, _ = tee.decoded()
    got = recorded_frames(path)
    assert np.array_equal(got, sent[:1500])
    times = open_recording(path).load_samples().device_time_ns
    assert times[-1] <= 3_000_000_000 < times[-1] + 2_000_000  # the next sample is past 3 s
    counts = assert_judged_complete(path, 1500)
    # The true angle of each kept sample, and none beyond the duration.
    assert counts[layout.TRUTH.topic] == 1500
    assert result.summary().startswith("Recorded 1500 samples (3.0 s at 500.")


def test_a_pulled_cable_keeps_every_sample_received(tmp_path):
    """unplug:T in-process: Disconnected, one sentence, the file complete and indexed."""
    path = tmp_path / "pulled.mcap"
    with served("sim://static?rate=1000&speed=max&faults=unplug:2.5") as (bridge, tee):
        try:
            record_session(RecordOptions(port=bridge.path, output=path))
        except Exception as err:  # noqa: BLE001 - the type and the sentence are checked below
            error = err
        else:
            raise AssertionError("a pulled cable must end the recording with an error")
        assert tee.fault_counts.unplugged
    assert type(error).__name__ == "Disconnected"
    message = str(error)
    assert message.startswith("The board disconnected after ")
    assert message.count(". ") == 1 and message.endswith("record again.")  # one sentence + hint
    got = recorded_frames(path)
    assert f"holds all {len(got)} samples received" in message
    sent, _ = tee.decoded()
    # What arrived before the pull is a prefix of what was sent, byte for byte. (Bytes still in
    # the pty when the cable went are lost with it, as on a real USB unplug.)
    assert len(got) > 1500 and np.array_equal(got, sent[: len(got)])
    assert_judged_complete(path, len(got))
