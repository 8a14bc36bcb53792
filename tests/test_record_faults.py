"""The simulated board's faults, recorded through a real pty: the recording holds every SAMPLE the
firmware sent minus exactly the ones the faults destroyed, and the link summary's loss figures
equal the faults injected, per the mapping in docs/simulator.md (Faults, "Counted exactly").

Each session ends with the cable pulled (unplug:T). The pty loses whatever is still in flight
when the master hangs up (test_record.py checks that case); here the unplug is handed to the pty
only once the recorder has read every byte sent, so what was sent is exactly what was received.
"""

from __future__ import annotations

import fcntl
import struct
import termios

import numpy as np
import pytest
from serial import SerialException

from tests.helpers.recordings import (
    TeeDevice,
    assert_judged_complete,
    recorded_frames,
    wait_for,
)
from tiltlog.errors import Disconnected
from tiltlog.firmware import binary_protocol as bp
from tiltlog.record import RecordOptions, record_session
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.recording.writer import SUMMARY_COUNTERS
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.pty_bridge import PtyBridge
from tiltlog.sim.url import parse_sim_url
from tiltlog.wire.decoder import StreamDecoder


def _input_queued(fd: int) -> int:
    return struct.unpack("i", fcntl.ioctl(fd, termios.TIOCINQ, b"\0\0\0\0"))[0]


class DrainedUnplugTee(TeeDevice):
    """Hands the pulled cable to the pty only when the pty's input queue has been read empty."""

    bridge: PtyBridge

    def read(self, size: int = 1, timeout: float | None = None) -> bytes:
        try:
            return super().read(size, timeout)
        except SerialException:
            fd = self.bridge._slave
            quiet = []  # empty on two looks 20 ms apart: nothing left in the flip buffer either

            def drained() -> bool:
                quiet.append(_input_queued(fd) == 0)
                return quiet[-2:] == [True, True]

            wait_for(drained, "the recorder to read what was sent", every=0.02)
            raise


def record_until_unplugged(url: str, path):
    tee = DrainedUnplugTee(SimulatedDevice(parse_sim_url(url)))
    bridge = PtyBridge(tee)
    tee.bridge = bridge
    try:
        with pytest.raises(Disconnected) as err:
            record_session(RecordOptions(port=bridge.path, output=path))
        assert tee.fault_counts.unplugged
    finally:
        bridge.close()
    return tee, str(err.value)


def missing_slots(
    times_ns: np.ndarray, boot_starts_ns: list[tuple[int, int]], period_ns: int
) -> int:
    """Sample slots with nothing in them, on the board's clock; the gap of each reset (the
    largest diff between the last sample of a boot and the first of the next) is not counted."""
    d = np.diff(times_ns)
    slots = np.round(d / period_ns) - 1
    for lo, hi in boot_starts_ns:
        ends = times_ns[1:]
        inside = np.flatnonzero((ends > lo) & (ends <= hi))
        slots[inside[np.argmax(d[inside])]] = 0
    return int(slots.sum())


ALL_AT_ONCE = (
    "bitflip:4,drop:4,garbage:4,text:3,traceback:1,stall:2/0.3,reset:4.5,eio:1,"
    "eio_burst:0.005,unplug:8"
)


@pytest.mark.parametrize(
    ("faults", "injected"),
    [
        ("bitflip:20,unplug:3", "bit_errors"),
        ("drop:20,unplug:3", "dropped_bytes"),
        ("garbage:20,text:10,traceback:2,unplug:3", "garbage_runs text_lines tracebacks"),
        ("stall:1.5/0.4,unplug:3", "stall_frames stall_samples"),
        ("reset:1.5,unplug:3", "resets"),
        ("eio_at:1/0.04,eio:2,unplug:3", "eio"),
        (ALL_AT_ONCE, "bit_errors dropped_bytes garbage_runs tracebacks stall_frames resets eio"),
    ],
    ids=["bitflip", "drop", "garbage-text-traceback", "stall", "reset", "eio", "all-at-once"],
)
def test_faults_cost_exactly_what_they_destroy(tmp_path, faults, injected):
    rate = 1000
    path = tmp_path / "faults.mcap"
    tee, message = record_until_unplugged(
        f"sim://static?rate={rate}&seed=5&speed=max&faults={faults}", path
    )
    fc = tee.fault_counts
    for what in injected.split():  # the case really injected its faults
        assert getattr(fc, what) > 0, (what, fc)
    damaged = fc.bit_errors + fc.dropped_bytes
    sent = tee.samples_sent
    expected = sent - damaged
    assert message.startswith("The board disconnected after ")
    assert f"holds all {expected} samples received" in message

    # The link summary: the faults injected, mapped as docs/simulator.md says.
    summary = open_recording(path).link_summary
    figures = {k: int(summary[k]) for k in ("samples", *SUMMARY_COUNTERS)}
    assert summary[layout.LINK_STOPPED_BY] == "the board disconnecting"
    # pyserial flushes the input when it opens the port: the boot HELLO the board sent before
    # (and a fault that came with it) never reaches the recorder. Nothing else is missing.
    flushed = b"".join(tee.chunks)[: tee.delivered - figures["bytes_received"]]
    before_open = StreamDecoder()
    before_open.feed(flushed)
    lost_at_open = before_open.finish().stats
    assert len(flushed) <= 200 and lost_at_open.frames_by_type.get(bp.SAMPLE, 0) == 0
    figures["bytes_discarded"] += lost_at_open.bytes_discarded
    figures["text_lines"] += lost_at_open.text_lines
    assert figures["samples"] == expected
    assert figures["crc_errors"] == damaged
    assert figures["sequence_gaps"] == damaged + fc.stalls_with_loss
    assert figures["frames_lost"] == damaged + fc.stall_frames
    assert figures["bytes_discarded"] == fc.garbage_bytes + fc.damaged_bytes
    assert figures["text_lines"] == fc.text_lines
    assert figures["resets"] == fc.resets
    assert figures["frames_truncated"] == figures["frames_malformed"] == 0
    lost, ok = figures["frames_lost"], figures["frames_ok"]
    assert float(summary["loss_percent"]) == pytest.approx(100 * lost / (ok + lost), abs=1e-4)

    # The file: every valid SAMPLE as sent, byte for byte; Foxglove reads it and every
    # message validates.
    delivered, _ = tee.decoded()
    got = recorded_frames(path)
    assert np.array_equal(got, delivered)
    counts = assert_judged_complete(path, expected)
    assert counts[layout.TRUTH.topic] == sent  # TRUTH frames are never damaged
    assert counts[layout.BOARD_STATUS.topic] >= 1

    # The board's own clock tells where samples are missing. Every SAMPLE sent has its TRUTH
    # (never damaged): the truths lack exactly the slots the I2C errors and the stalls cost,
    # and the samples lack, beyond those, exactly the ones the link destroyed.
    rec = open_recording(path)
    samples, truth = rec.load_samples(), rec.load_truth()
    eio = sum(fw.i2c_errors for fw in tee._firmwares.values())
    assert eio == fc.eio
    t = samples.device_time_ns
    boots = [
        (int(t[samples.boot == b - 1][-1]), int(t[samples.boot == b][0]))
        for b in range(1, int(samples.boot.max()) + 1)
    ]
    assert len(boots) == fc.resets
    period = 1_000_000_000 // rate
    assert missing_slots(truth.device_time_ns, boots, period) == fc.eio + fc.stall_samples
    assert set(t.tolist()) <= set(truth.device_time_ns.tolist())
    assert len(truth.device_time_ns) - len(t) == damaged

    if fc.tracebacks:
        logs = [m for m in _log_lines(path) if m["name"] == "repl" and m["level"] == 4]
        assert sum(m["message"].startswith("Traceback") for m in logs) == fc.tracebacks


def _log_lines(path) -> list[dict]:
    import json

    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [
            json.loads(m.data)
            for _, _, m in make_reader(f).iter_messages(topics=[layout.LOG.topic])
        ]
