"""`tiltlog record` through a real device node: the simulated board (the firmware's own loop on
the emulated MPU6050) served on a pty, opened by pyserial by its path, recorded with
record_session, and every file judged by Foxglove's reader (check_mcap).

The tests know what the board sent independently of the recorder: a tee between the device and
the pty keeps every byte that went into the pty, and the firmware objects (one per boot) count
the SAMPLE frames they wrote.
"""

from __future__ import annotations

import base64
import contextlib
import time
from pathlib import Path

import numpy as np

from tests.realclients import check_mcap
from tiltlog.firmware import binary_protocol as bp
from tiltlog.record import RecordOptions, record_session
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.pty_bridge import PtyBridge
from tiltlog.sim.url import parse_sim_url
from tiltlog.wire.decoder import StreamDecoder


class TeeDevice:
    """A SimulatedDevice that also keeps every byte it handed to the pty, and each boot's
    firmware (a reset replaces it), so a test knows what was sent."""

    def __init__(self, device: SimulatedDevice) -> None:
        self._device = device
        self.chunks: list[bytes] = []
        self.delivered = 0  # bytes handed to the pty so far
        self._firmwares: dict[int, object] = {}

    def _note_firmware(self) -> None:
        fw = self._device.firmware
        if fw is not None:
            self._firmwares[id(fw)] = fw

    def read(self, size: int = 1, timeout: float | None = None) -> bytes:
        self._note_firmware()
        try:
            data = self._device.read(size, timeout=timeout)
        finally:
            self._note_firmware()
        if data:
            self.chunks.append(data)
            self.delivered += len(data)
        return data

    def __getattr__(self, name):
        return getattr(self._device, name)

    @property
    def samples_sent(self) -> int:
        """SAMPLE frames the firmware wrote, over every boot (not those a stall refused)."""
        self._note_firmware()
        return sum(fw.samples for fw in self._firmwares.values())

    def drain(self) -> None:
        """What the device made but the pty never took (after the recorder stopped)."""
        with contextlib.suppress(Exception):
            self.chunks.append(self._device.read(1 << 24, timeout=0))

    def decoded(self) -> tuple[np.ndarray, StreamDecoder]:
        """The valid SAMPLE frames (32 bytes each, as sent) in everything delivered."""
        decoder = StreamDecoder()
        frames = [decoder.feed(c).samples.frames for c in self.chunks]
        frames.append(decoder.finish().samples.frames)
        data = np.frombuffer(b"".join(frames), np.uint8)
        return data.reshape(-1, bp.SAMPLE_FRAME_SIZE), decoder


@contextlib.contextmanager
def served(url: str):
    """(bridge, tee): the simulated device of `url` on a pty; bridge.path is the device node."""
    tee = TeeDevice(SimulatedDevice(parse_sim_url(url)))
    bridge = PtyBridge(tee)
    try:
        yield bridge, tee
    finally:
        bridge.close()


def wait_for(condition, what: str, timeout: float = 60.0, every: float = 0.01) -> None:
    """Polls `condition` until it holds (a poll on an observable fact, not a guessed sleep)."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(every)


def channel_counts(report: dict) -> dict[str, int]:
    return {c["topic"]: c["count"] for c in report["channels"]}


def recorded_frames(path: Path) -> np.ndarray:
    """The /imu/frames store: every recorded SAMPLE frame as received, (n, 32) uint8."""
    rec = open_recording(path)
    raw = b"".join(base64.b64decode(m["sample_frames"]) for m in rec._frame_batches())
    frames = np.frombuffer(raw, np.uint8).reshape(-1, bp.SAMPLE_FRAME_SIZE)
    assert len(rec.load_samples()) == len(frames)  # and replay's loader sees the same samples
    return frames


def assert_judged_complete(path: Path, samples: int) -> dict:
    """Foxglove's reader opens it, every message validates, /imu and /tilt hold `samples`."""
    report = check_mcap(path)
    counts = channel_counts(report)
    assert counts[layout.IMU.topic] == samples
    assert counts[layout.TILT.topic] == samples
    names = {m["name"] for m in report["metadata"]}
    assert {layout.META_SESSION, layout.META_DEVICE, layout.META_LINK_SUMMARY} <= names
    rec = open_recording(path)
    assert not rec.recovered  # the summary section and its indexes are there
    return counts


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
    assert decoder.stats.crc_failures == decoder.stats.seq_gaps == 0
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
