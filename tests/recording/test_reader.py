"""The reader drops the frames it has loaded and still answers as before: the same losses,
problems, time offset, and the same columns when asked to load them again. It reads the
/imu/frames bodies the recorder writes without a JSON parser, and gets what JSON gets."""

from __future__ import annotations

import binascii

import numpy as np
import pytest

from tiltlog.cli.simulate import simulate_to_file
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import base64_bulk, layout, reader
from tiltlog.recording.messages import frame_batch_message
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


# ---- the written form, read without a JSON parser ---------------------------------------------


def test_a_recording_reads_the_same_through_the_written_form_as_through_json(damaged, monkeypatch):
    monkeypatch.setattr(base64_bulk, "_numba_loaded", lambda: True)  # the written form
    written = facts(open_recording(damaged))
    monkeypatch.setattr(base64_bulk, "_numba_loaded", lambda: False)  # (a small file)
    assert base64_bulk.strict_decoder_for(1) is base64_bulk.strict_binascii
    same(written, facts(open_recording(damaged)))
    monkeypatch.setattr(reader, "_written_frame_batch", lambda *a: reader._NOT_WRITTEN)  # JSON
    same(written, facts(open_recording(damaged)))


def batch_facts(batch):
    if batch is None:
        return None
    truth = batch.truth()
    return (batch.log_time, batch.boot, batch.first_sample, batch.count, batch.frames,
            batch.time_ns.tolist(), batch.truth_count,
            None if truth is None else (truth[0], truth[1].tolist()))  # fmt: skip


def body(count=2, truth_count=1) -> bytes:
    frame = bytes(range(bp.SAMPLE_FRAME_SIZE))
    return frame_batch_message(3, 40, frame * count, list(range(count)),
                               b"\x07" * 20 * truth_count, [5] * truth_count)  # fmt: skip


WRITTEN = {  # bodies in the recorder's own form, and whether they are batches: read without
    # JSON, as JSON reads them
    "as written": (body(), True),
    "no first sample": (body().replace(b'"first_sample":40', b'"first_sample":null'), True),
    "none": (body(count=0, truth_count=0), True),
    "a negative count": (body().replace(b'"sample_count":2', b'"sample_count":-2'), False),
    "frames short of the count": (body().replace(b'"sample_count":2', b'"sample_count":3'), False),
    "a negative first sample": (body().replace(b'"first_sample":40', b'"first_sample":-1'), False),
}
OTHER_FORMS = {  # anything else: JSON reads it
    "spaces": body().replace(b'"boot":3', b'"boot": 3'),
    "keys in another order": body().replace(b'{"boot":3,', b"{").replace(b'"}', b'","boot":3}'),
    "an escape in a string": body().replace(b'"sample_frames":"A', b'"sample_frames":"\\u0041'),
    "a boolean": body().replace(b'"boot":3', b'"boot":true'),
    "a leading zero": body().replace(b'"boot":3', b'"boot":03'),
    "a float": body().replace(b'"sample_count":2', b'"sample_count":2.0'),
    "something after it": body() + b" ",
    "a stray character": body().replace(b'"sample_frames":"A', b'"sample_frames":"*'),
    "padding inside": body().replace(b'"sample_frames":"AA', b'"sample_frames":"A='),
    "not an object": b"[1, 2]",
    "cut": body()[:-30],
}


@pytest.mark.parametrize("strict", [base64_bulk.canonical, base64_bulk.strict_binascii])
@pytest.mark.parametrize("name", list(WRITTEN) + list(OTHER_FORMS))
def test_a_frame_batch_body_reads_as_json_reads_it(name, strict):
    """Each strict decoder: the compiled one of large files, binascii's of the others."""
    data, is_batch = WRITTEN.get(name) or (OTHER_FORMS[name], None)
    through_json = reader._frame_batch(7, reader._json_object(data), binascii.a2b_base64)
    written = reader._written_frame_batch(7, data, strict)
    if name in OTHER_FORMS:
        assert written is reader._NOT_WRITTEN
    else:
        assert (through_json is not None) is is_batch
        assert batch_facts(written) == batch_facts(through_json)
