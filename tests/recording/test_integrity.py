"""Damage on disk is found, skipped and counted: flipped bytes, garbage and cuts at seeded
positions of a real simulated recording, each read back through tiltlog's reader and compared
with the undamaged file's samples (tiltlog.recording.mcap_scan, tiltlog.recording.reader)."""

from __future__ import annotations

import base64
import json
import random
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.cli import run
from tiltlog.cli.info import recording_facts
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.errors import RecordingError
from tiltlog.recording import layout, mcap_scan
from tiltlog.recording.mcap_writer import McapWriter
from tiltlog.recording.reader import open_recording

FIELDS = ("seq", "t_us", "raw", "board_angle", "device_time_ns", "boot")


@dataclass(frozen=True)
class Clean:
    path: Path
    data: bytes
    samples: object
    truth: np.ndarray
    device_records: tuple
    frames_chunks: list  # (offset, length) of every /imu/frames chunk
    first_frames_end: int  # where the first /imu/frames chunk ends
    metadata_offsets: list
    summary_start: int


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Clean:
    """A simulated steps recording with a board reset (two boots, three device records)."""
    path = tmp_path_factory.mktemp("integrity") / "clean.mcap"
    simulate_to_file("steps", path, options={"seed": "4", "faults": "reset:6"})
    rec = open_recording(path)
    samples = rec.load_samples()
    truth, _ = rec.load_truth().aligned_to(samples.device_time_ns)
    frames = rec.scan.channel_ids([layout.FRAMES.topic])
    chunks = [(c.offset, c.length) for c in rec.scan.chunks if c.channels & frames]
    data = path.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    assert len(rec.device_records) >= 3 and rec.problems() == []
    return Clean(
        path,
        data,
        samples,
        truth,
        rec.device_records,
        chunks,
        chunks[0][0] + chunks[0][1],
        [m.offset for m in rec.scan.metadata],
        summary_start,
    )


def damaged_cases(clean: Clean, seed: int = 2026) -> list[tuple[str, int, bytes]]:
    """(kind, position, damaged bytes): 130 seeded cases."""
    rng = random.Random(seed)
    data = clean.data
    cases = []

    def flip(pos: int) -> bytes:
        d = bytearray(data)
        d[pos] ^= 1 << rng.randrange(8)
        return bytes(d)

    for _ in range(50):  # anywhere
        pos = rng.randrange(len(data))
        cases.append(("flip", pos, flip(pos)))
    for _ in range(30):  # inside the lossless store: these must always be found
        offset, length = rng.choice(clean.frames_chunks)
        pos = rng.randrange(offset + 64, offset + length)
        cases.append(("frames-flip", pos, flip(pos)))
    for _ in range(10):  # metadata records and the summary
        pos = rng.choice([*clean.metadata_offsets, clean.summary_start]) + rng.randrange(200)
        pos = min(pos, len(data) - 1)
        cases.append(("flip", pos, flip(pos)))
    for _ in range(15):  # a burst of garbage
        pos = rng.randrange(len(data) - 16)
        cases.append(("burst", pos, data[:pos] + rng.randbytes(16) + data[pos + 16 :]))
    for _ in range(25):  # cut short
        pos = rng.randrange(len(data))
        cases.append(("cut", pos, data[:pos]))
    return cases


def check_case(clean: Clean, kind: str, pos: int, path: Path) -> str | None:
    """None when the damaged file gives the clean samples minus a correctly stated loss."""
    try:
        rec = open_recording(path)
        samples = rec.load_samples()
    except RecordingError as err:
        if kind == "cut" and pos < clean.first_frames_end:
            return None  # cut before a single second was written: nothing to give
        return f"refused: {err}"
    # every sample read is a clean one, unchanged
    index = np.searchsorted(clean.samples.device_time_ns, samples.device_time_ns)
    if index.size and index.max() >= len(clean.samples):
        return "a sample that the clean file does not have"
    for name in FIELDS:
        if not np.array_equal(getattr(clean.samples, name)[index], getattr(samples, name)):
            return f"changed {name}"
    truth, _ = rec.load_truth().aligned_to(samples.device_time_ns)
    known = ~np.isnan(truth)
    if not np.array_equal(truth[known], clean.truth[index][known]):
        return "changed truth"
    # a TRUTH frame travels in its sample's batch, except when a read split the two
    if (~known).sum() > 5 * len(rec.sample_losses()):
        return f"{(~known).sum()} samples lost their truth"
    missing = len(clean.samples) - len(samples)
    stated = sum(loss.count for loss in rec.sample_losses())
    problems = " ".join(rec.problems())
    if kind == "cut":
        if missing and "was never finished" not in problems:
            return f"{missing} samples missing from a cut file, and no word of the cut"
        if stated > missing:
            return f"states {stated} lost, {missing} missing"
    elif missing != stated:
        return f"{missing} samples missing, {stated} stated"
    elif missing and f"{missing} sample" not in problems:
        return f"the loss of {missing} is not in the sentence: {problems}"
    if kind == "frames-flip" and missing == 0:
        return "a flipped byte in the frames store went unnoticed"
    if any(r not in clean.device_records for r in rec.device_records):
        return "a device record the clean file does not have"
    fewer = len(set(rec.device_records)) < len(set(clean.device_records))
    if fewer and kind != "cut" and "metadata" not in problems:  # (a cut ends before some)
        return "a device record lost without a word"
    return None


def test_every_flip_burst_and_cut_gives_the_clean_samples_or_a_counted_loss(clean, tmp_path):
    cases = damaged_cases(clean)
    assert len(cases) >= 100
    failures = []
    lost_any = 0
    for i, (kind, pos, data) in enumerate(cases):
        path = tmp_path / f"case{i}.mcap"
        path.write_bytes(data)
        failure = check_case(clean, kind, pos, path)
        if failure:
            failures.append(f"{kind} at byte {pos}: {failure}")
        elif kind != "cut":
            lost_any += len(open_recording(path).sample_losses()) > 0
        path.unlink()
    assert failures == []
    assert lost_any >= 30  # at least every flip inside the frames store cost (and said) a loss


def test_the_loss_is_counted_exactly_and_placed_in_time(clean, tmp_path):
    """One damaged /imu/frames chunk: exactly its samples are gone, and the sentence says how
    many and between which two surviving samples."""
    offset, length = clean.frames_chunks[3]
    data = bytearray(clean.data)
    data[offset + length // 2] ^= 0x10
    path = tmp_path / "one.mcap"
    path.write_bytes(data)
    rec = open_recording(path)
    samples = rec.load_samples()
    [loss] = rec.sample_losses()
    kept = np.isin(clean.samples.device_time_ns, samples.device_time_ns)
    gone = np.flatnonzero(~kept)
    assert loss.count == len(gone) > 0
    assert np.array_equal(gone, np.arange(gone[0], gone[-1] + 1))  # one stretch
    t = clean.samples.device_time_ns / 1e9
    assert loss.after_s == t[gone[0] - 1] and loss.before_s == t[gone[-1] + 1]
    [sentence] = rec.problems()
    assert f"{len(gone)} samples (between {t[gone[0] - 1]:.3f} s and " in sentence


def test_a_frame_failing_its_crc_32_is_dropped_where_the_chunk_has_no_crc(clean, tmp_path):
    """A chunk without a CRC (MCAP allows 0: not computed) is checked frame by frame: one
    changed character of a frame's base64 costs that one sample, counted."""
    rec = open_recording(clean.path)
    path = tmp_path / "nocrc.mcap"
    with path.open("wb") as out:  # the same messages, uncompressed, one chunk per source chunk
        writer = McapWriter(out, compression="")
        ids = {}
        for cid, ch in sorted(rec.scan.channels.items()):
            schema = rec.scan.schemas[ch.schema_id]
            sid = writer.add_schema(schema.name, schema.encoding, schema.data)
            ids[cid] = writer.add_channel(ch.topic, ch.message_encoding, sid, ch.metadata)
        for m in rec.metadata_records:
            writer.add_metadata(*m)
        for chunk in rec.scan.chunks:
            for msg in rec.scan.chunk_messages(chunk):
                writer.add_message(ids[msg.channel_id], msg.log_time, msg.data, msg.publish_time)
            writer.flush_chunk()
        writer.finish()
    data = bytearray(path.read_bytes())
    frames_chunk = next(
        c
        for c in mcap_scan.scan(path).chunks
        if b'"sample_frames":"' in data[c.offset : c.offset + c.length]
    )
    struct.pack_into("<I", data, frames_chunk.offset + 9 + 24, 0)  # no CRC
    at = data.index(b'"sample_frames":"', frames_chunk.offset) + len(b'"sample_frames":"') + 100
    data[at : at + 1] = b"A" if data[at : at + 1] != b"A" else b"B"  # one frame's bytes change
    path.write_bytes(data)
    damaged = open_recording(path)
    samples = damaged.load_samples()
    assert len(samples) == len(clean.samples) - 1
    [loss] = damaged.sample_losses()
    assert loss.count == 1 and loss.why == "failed CRC-32"
    missing = np.setdiff1d(clean.samples.device_time_ns, samples.device_time_ns)
    assert len(missing) == 1
    assert "1 sample (" in damaged.problems()[0]


def test_the_run_crc_check_agrees_with_the_frame_by_frame_one():
    """reader._all_valid (one crc32 over a batch) against columns.validate, on valid frames and
    on frames with one flipped bit anywhere."""
    from tests.helpers.streams import board_stream
    from tiltlog.recording import reader
    from tiltlog.wire import columns
    from tiltlog.wire.decoder import StreamDecoder

    data, _ = board_stream(200)
    batch = StreamDecoder().feed(data)
    frames = bytes(batch.frames)
    n = len(frames) // 32
    assert columns.validate(frames).all()
    assert reader._all_valid(frames, 32, n, reader._SAMPLE_TEMPLATE)
    rng = random.Random(1)
    for _ in range(300):
        bad = bytearray(frames)
        bad[rng.randrange(len(bad))] ^= 1 << rng.randrange(8)
        assert not columns.validate(bytes(bad)).all()
        assert not reader._all_valid(bytes(bad), 32, n, reader._SAMPLE_TEMPLATE)


def test_a_flipped_calibration_byte_is_caught_by_the_metadata_crc(clean, tmp_path):
    """The device record's gyro bias changed by one byte: without the CRC every sample of the
    boot would be converted with the wrong bias. The record is dropped and said to be."""
    data = bytearray(clean.data)
    at = data.index(b"gyro_bias")  # the first device record's key; its value follows
    value_at = at + len(b"gyro_bias") + 20
    data[value_at] ^= 0x01
    path = tmp_path / "meta.mcap"
    path.write_bytes(data)
    rec = open_recording(path)
    assert all(r in clean.device_records for r in rec.device_records)
    assert any("damaged metadata record" in p for p in rec.problems())


def test_info_counts_the_samples_replay_loads_and_a_cut_file_says_it_was_cut(clean, tmp_path):
    for fraction in (0.3, 0.6, 0.9):
        path = tmp_path / f"cut{fraction}.mcap"
        path.write_bytes(clean.data[: int(len(clean.data) * fraction)])
        rec = open_recording(path)
        facts = recording_facts(rec)
        assert facts["samples"] == len(open_recording(path).load_samples())
        assert any("was never finished" in p and "tiltlog recover" in p for p in facts["problems"])
    early = tmp_path / "early.mcap"
    early.write_bytes(clean.data[: clean.first_frames_end - 10])
    done = run("replay", str(early))
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "was cut before its first second of samples" in done.stderr


def test_a_simulated_file_closes_its_chunks_by_device_time(clean):
    """At full speed a wall second holds many device seconds: each chunk of samples still
    holds about one device second (closed after the read that crosses it, which at full speed
    brings up to the recorder's 2 KB batch and one more slice of the board's, 0.65 s at
    100 Hz: tiltlog.sim.ahead), so a cut loses about a second, not the file."""
    rec = open_recording(clean.path)
    frames = rec.scan.channel_ids([layout.FRAMES.topic])
    spans = []
    for chunk in rec.scan.chunks:
        if chunk.channels & frames:
            times = [
                np.frombuffer(base64.b64decode(json.loads(m.data)["sample_device_time_ns"]), "<i8")
                for m in rec.scan.chunk_messages(chunk)
            ]
            times = np.concatenate(times)
            spans.append((times[-1] - times[0]) / 1e9 if len(times) else 0.0)
    duration = clean.samples.device_time_ns[-1] / 1e9
    most = layout.FLUSH_INTERVAL_S + 0.7  # a second, and the read that crossed it
    assert max(spans) <= most
    # so there are as many chunks as that needs at least (not "about one a second": a chunk
    # is 1.0-1.5 device seconds here, by how much each read brought, which the load decides)
    assert len(spans) >= duration / most


@pytest.mark.parametrize("command", ["info", "replay", "export", "tune"])
def test_commands_on_a_damaged_file_state_the_loss_and_exit_normally(clean, tmp_path, command):
    offset, length = clean.frames_chunks[5]
    data = bytearray(clean.data)
    data[offset + length - 40] ^= 0x04
    path = tmp_path / "damaged.mcap"
    path.write_bytes(data)
    [loss] = open_recording(path).sample_losses()
    args = {
        "info": [],
        "replay": [],
        "export": ["--csv", str(tmp_path / "out.csv")],
        # tune: a settling bound loose enough that the lost samples (wherever the damaged
        # chunk falls among the steps) cannot leave it without a configuration
        "tune": ["--no-refine", "--max-settling", "3"],
    }[command]
    done = run(command, str(path), *args)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    said = done.stdout + done.stderr
    assert f"is damaged: {loss.count} samples (between" in said


def test_a_file_with_a_damaged_summary_is_read_whole_by_its_records(clean, tmp_path):
    data = bytearray(clean.data)
    data[clean.summary_start + 30] ^= 0x40
    path = tmp_path / "summary.mcap"
    path.write_bytes(data)
    rec = open_recording(path)
    assert rec.recovered and not rec.scan.cut
    assert len(rec.load_samples()) == len(clean.samples)
    assert rec.problems() == []
    assert any(d.kind == "summary" for d in rec.scan.damage)
    assert zlib.crc32(clean.data) != zlib.crc32(data)
