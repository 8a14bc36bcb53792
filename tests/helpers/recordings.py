"""Recordings for tests: byte streams recorded through the real writer, and the simulated board
served on a pty with a tee that knows exactly what was sent."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np

from tests.helpers.realclients import check_mcap
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.recording.writer import RecordingWriter
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.pty_bridge import PtyBridge
from tiltlog.sim.url import parse_sim_url
from tiltlog.wire.decoder import StreamDecoder

HOST_T0 = 1_765_000_000_000_000_000


def simulated_on_first_use(folder: Path, scenarios: dict[str, tuple[str, dict[str, str]]]):
    """path(name): the simulated recording of scenarios[name] = (scenario, options) in folder,
    made the first time it is asked for (a fixture's tests that need none of them pay nothing)."""
    from tiltlog.cli.simulate import simulate_to_file

    made: dict[str, Path] = {}

    def path(name: str) -> Path:
        if name not in made:
            scenario, options = scenarios[name]
            made[name] = Path(folder) / f"{name}.mcap"
            simulate_to_file(scenario, made[name], options=options)
        return made[name]

    return path


def record_bytes(path, data: bytes, *, chunk: int = 997, session=None):
    """Feeds data in odd-sized chunks, as a port would deliver it."""
    decoder = StreamDecoder()
    with RecordingWriter(path, session or Session(experiment="angles", ref_angles=(30.0,))) as w:
        host = HOST_T0
        for i in range(0, len(data), chunk):
            w.handle(decoder.feed(data[i : i + chunk]), host)
            host += 10_000_000
            if i % (chunk * 20) == 0:
                w.flush()
        w.handle(decoder.finish(), host)
        w.close(decoder.stats)
    return decoder.stats


def record_with_markers(path, data: bytes, markers, *, session=None) -> None:
    """Records frame by frame (64-byte reads), setting each (after_sample, label, angle) marker
    right after that sample arrived, as a key press while recording would."""
    decoder = StreamDecoder()
    pending = list(markers)
    with RecordingWriter(path, session or Session(experiment="angles")) as w:
        host = HOST_T0
        for i in range(0, len(data), 64):
            w.handle(decoder.feed(data[i : i + 64]), host)
            host += 1_000_000
            while pending and w.samples_written > pending[0][0]:
                _, label, angle = pending.pop(0)
                w.marker(label, angle, host)
        w.handle(decoder.finish(), host)
        w.close(decoder.stats)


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
        frames = [decoder.feed(c).frames for c in self.chunks]
        frames.append(decoder.finish().frames)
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
    raw = b"".join(batch.frames for batch in rec._frame_batches())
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


@contextlib.contextmanager
def full_disk_soon(folder: Path, size: str = "512k"):
    """A real ENOSPC: a tmpfs of `size` mounted at `folder` (mounting needs root; this sandbox
    allows it), unmounted afterwards."""
    import subprocess

    folder.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert mounted.returncode == 0, f"cannot mount a tmpfs here: {mounted.stderr}"
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def start_record(port: str, output, *args: str, **popen):
    """`tiltlog record --port PORT -o OUTPUT --no-live ARGS` as a real process."""
    import subprocess

    from tests.helpers.cli import TILTLOG

    return subprocess.Popen(
        [*TILTLOG, "record", "--port", port, "-o", str(output), "--no-live", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **popen,
    )


def record_and_kill_9(path: Path, seconds: float, rate: int = 1000) -> np.ndarray:
    """A realtime simulated board recorded by a real `tiltlog record` process, killed with
    SIGKILL after `seconds` of streaming; returns every SAMPLE frame the board sent."""
    import signal

    with served(f"sim://static?rate={rate}&speed=realtime") as (bridge, tee):
        proc = start_record(bridge.path, path)
        wait_for(lambda: tee.delivered > seconds * rate * 56, f"{seconds:g} s of streaming")
        proc.kill()
        proc.communicate(timeout=30)
        sent, _ = tee.decoded()
    assert proc.returncode == -signal.SIGKILL
    return sent
