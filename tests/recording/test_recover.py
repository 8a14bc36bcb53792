"""`tiltlog recover FILE -o OUT`: an unfinished (kill -9) or damaged recording rewritten as a
complete, indexed file that the official MCAP readers open (mcap's Python reader and
@mcap/core, the one Foxglove uses), with every salvageable sample and a stated loss."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.realclients import check_mcap
from tests.helpers.recordings import record_and_kill_9, recorded_frames
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.recording.recover import EXIT_SOMETHING_LOST


def official_messages(path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as f:
        return [
            (channel.topic, message.log_time, message.data)
            for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False)
        ]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("recover") / "static.mcap"
    simulate_to_file("static", path, options={"seed": "3", "duration": "12"})
    return path


def test_a_killed_recording_becomes_one_every_reader_opens(tmp_path):
    killed = tmp_path / "killed.mcap"
    record_and_kill_9(killed, 2.5)
    with pytest.raises(McapError):  # what a user of the official reader meets today
        official_messages(killed)
    done = run("info", str(killed))
    assert done.returncode == 0 and "tiltlog recover" in done.stdout

    fixed = tmp_path / "fixed.mcap"
    done = run("recover", str(killed), "-o", str(fixed))
    assert done.returncode == EXIT_SOMETHING_LOST, done.stderr
    assert "Traceback" not in done.stderr
    assert "was never finished" in done.stdout
    salvaged = recorded_frames(killed)
    assert np.array_equal(recorded_frames(fixed), salvaged)
    messages = official_messages(fixed)  # the Python reader, indexed
    report = check_mcap(fixed)  # @mcap/core's indexed reader, every message schema-checked
    counts = {c["topic"]: c["count"] for c in report["channels"]}
    assert counts == open_recording(fixed).readable_topic_counts()
    assert sum(counts.values()) == len(messages)
    assert counts[layout.FRAMES.topic] > 0
    names = [m["name"] for m in report["metadata"]]
    assert names.count(layout.META_LINK_SUMMARY) == 1
    rec = open_recording(fixed)
    assert not rec.recovered  # complete and indexed now
    assert rec.link_summary[layout.LINK_RECOVERED_FROM] == str(killed)
    assert rec.link_summary["samples"] == str(len(salvaged))
    [note] = rec.problems()
    assert note.startswith(f"{fixed} was recovered by tiltlog recover from {killed}")


def test_a_complete_recording_is_copied_whole_with_exit_code_0(recording, tmp_path):
    out = tmp_path / "copy.mcap"
    done = run("recover", str(recording), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert done.stdout.rstrip().endswith("nothing was lost.")
    original, copy = official_messages(recording), official_messages(out)
    assert copy == original
    source, copied = open_recording(recording), open_recording(out)
    assert copied.metadata_records[:-1] == tuple(
        m for m in source.metadata_records if m[0] != layout.META_LINK_SUMMARY
    )
    assert copied.problems() == []
    check_mcap(out)


def test_a_damaged_recording_keeps_every_readable_sample_and_says_what_was_lost(
    recording, tmp_path
):
    rec = open_recording(recording)
    frames = rec.scan.channel_ids([layout.FRAMES.topic])
    chunk = [c for c in rec.scan.chunks if c.channels & frames][4]
    data = bytearray(recording.read_bytes())
    data[chunk.offset + chunk.length - 100] ^= 0x80
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(data)
    readable = open_recording(damaged).load_samples()
    [loss] = open_recording(damaged).sample_losses()

    out = tmp_path / "fixed.mcap"
    done = run("recover", str(damaged), "-o", str(out))
    assert done.returncode == EXIT_SOMETHING_LOST
    assert f"{loss.count} samples (between" in done.stdout
    fixed = open_recording(out)
    samples = fixed.load_samples()
    assert np.array_equal(samples.device_time_ns, readable.device_time_ns)
    assert np.array_equal(samples.raw, readable.raw)
    assert fixed.link_summary[layout.LINK_SAMPLES_LOST] == str(loss.count)
    [note] = fixed.problems()  # the recovered note, not a second "is damaged"
    assert "was recovered by tiltlog recover" in note and f"{loss.count} samples" in note
    check_mcap(out)
    done = run("replay", str(out))
    assert done.returncode == 0 and "was recovered by tiltlog recover" in done.stdout


def test_a_damaged_summary_alone_loses_nothing(recording, tmp_path):
    data = bytearray(recording.read_bytes())
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    data[summary_start + 12] ^= 0x01
    damaged = tmp_path / "summary.mcap"
    damaged.write_bytes(data)
    out = tmp_path / "fixed.mcap"
    done = run("recover", str(damaged), "-o", str(out))
    assert done.returncode == 0, done.stdout
    assert official_messages(out) == official_messages(recording)


def test_recover_never_writes_over_its_input(recording, tmp_path):
    link = tmp_path / "link.mcap"
    link.symlink_to(recording)
    before = recording.read_bytes()
    for target in (recording, link):
        done = run("recover", str(recording), "-o", str(target), "--force")
        assert_one_sentence_error(done, "is also an input of this command")
    assert recording.read_bytes() == before
