"""The reader drops the frames it has loaded and still answers as before: the same losses,
problems, time offset, and the same columns when asked to load them again."""

from __future__ import annotations

import numpy as np
import pytest

from tiltlog.cli.simulate import simulate_to_file
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording

FIELDS = ("seq", "t_us", "raw", "board_angle", "device_time_ns", "boot")


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    """A simulated recording with a reset, one of whose /imu/frames chunks is damaged."""
    folder = tmp_path_factory.mktemp("reader")
    path = folder / "damaged.mcap"
    simulate_to_file("static", path, options={"seed": "2", "duration": "12", "faults":
                                              "reset:5"})  # fmt: skip
    rec = open_recording(path)
    frames = rec.scan.channel_ids([layout.FRAMES.topic])
    chunk = [c for c in rec.scan.chunks if c.channels & frames][1]
    data = bytearray(path.read_bytes())
    data[chunk.offset + chunk.length - 20] ^= 0x40  # inside its compressed records
    path.write_bytes(bytes(data))
    return path


def facts(rec):
    samples = rec.load_samples()
    truth = rec.load_truth()
    return {
        "samples": [getattr(samples, name) for name in FIELDS],
        "truth": [truth.device_time_ns, truth.angle_deg, truth.rate_dps],
        "losses": rec.sample_losses(),
        "problems": rec.problems(),
        "offset": rec.log_time_offset_ns(),
    }


def same(a, b):
    assert a["losses"] == b["losses"] and a["problems"] == b["problems"]
    assert a["offset"] == b["offset"]
    for x, y in zip(a["samples"] + a["truth"], b["samples"] + b["truth"], strict=True):
        assert np.array_equal(x, y) and x.dtype == y.dtype


def test_released_frames_leave_the_same_answers(damaged):
    kept = open_recording(damaged)
    before = facts(kept)
    assert before["losses"] and before["problems"]  # the damage this test is about
    released = open_recording(damaged)
    released.load_samples()
    released.load_truth()
    released.release_payload()
    assert all(not b.frames for b in released._batches)
    after = {
        "losses": released.sample_losses(),
        "problems": released.problems(),
        "offset": released.log_time_offset_ns(),
    }
    assert after == {k: before[k] for k in after}
    same(facts(released), before)  # loaded again from the file
    same(facts(released), before)
