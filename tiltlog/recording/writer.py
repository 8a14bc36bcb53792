"""Writes a tiltlog recording: decoder batches in, the layout's topics and metadata out.

Timing (docs/recording.md): the device clock is the timing truth. Each message's log_time is
the sample's unwrapped device time mapped onto host UTC by one offset, fixed when the first
sample arrives (host receive time of that sample minus its device time), so USB batching
jitter never shows in plots; publish_time is the host time the bytes were received.

Durability: flush() closes the current zstd chunk and fsyncs; the recorder calls it every
layout.FLUSH_INTERVAL_S, so a crash loses at most about a second. close() (also on Ctrl-C,
SIGTERM, a pulled cable) writes the link summary and the indexed summary section.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from tiltlog import __version__
from tiltlog.errors import TiltlogError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import layout, messages
from tiltlog.recording.mcap_writer import McapWriter
from tiltlog.recording.session import Session
from tiltlog.wire import units
from tiltlog.wire.decoder import Batch, Error, Hello, LinkStats, Log, Reset, Status, TextLine, Truth
from tiltlog.wire.device_info import DeviceInfo

LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4


class DiskFullError(TiltlogError):
    pass


def link_summary(stats: LinkStats, samples: int, duration_s: float) -> dict[str, str]:
    """The link counters as the tiltlog.link_summary metadata record (all text)."""
    return {
        "samples": str(samples),
        "duration_s": repr(duration_s),  # device time from the first to the last sample
        "frames_ok": str(stats.frames_ok),
        "frames_lost": str(stats.frames_lost),
        "sequence_gaps": str(stats.seq_gaps),
        "loss_percent": f"{stats.loss_percent:.4f}",
        "crc_errors": str(stats.crc_failures),
        "frames_truncated": str(stats.frames_truncated),
        "frames_malformed": str(stats.frames_malformed),
        "bytes_received": str(stats.bytes_in),
        "bytes_discarded": str(stats.bytes_discarded),
        "text_lines": str(stats.text_lines),
        "resets": str(stats.resets),
    }


class RecordingWriter:
    """One recording file. Use as a context manager; close() is idempotent."""

    def __init__(self, path: Path, session: Session) -> None:
        self.path = Path(path)
        self.session = session
        try:
            self._file = self.path.open("wb")
        except OSError as err:
            raise TiltlogError(f"{self.path} cannot be written: {err.strerror}.") from err
        self._mcap = McapWriter(
            self._file,
            profile=layout.PROFILE,
            library=f"{layout.LIBRARY_PREFIX} {__version__}",
            durable=True,
        )
        self._channels = {}
        schema_ids = {}
        for topic in layout.RECORDED_TOPICS:
            if topic.schema not in schema_ids:
                schema_ids[topic.schema] = self._mcap.add_schema(
                    topic.schema, "jsonschema", layout.schema_bytes(topic.schema)
                )
            self._channels[topic.topic] = self._mcap.add_channel(
                topic.topic,
                "json",
                schema_ids[topic.schema],
                {"description": topic.description},
                chunk_group=topic.chunk_group,
            )
        self._mcap.add_metadata(layout.META_SESSION, session.to_metadata())
        self.device: DeviceInfo | None = None
        self.samples_written = 0
        self.last_acc_angle: float | None = None  # for the live display
        self.last_board_angle: float | None = None
        self._offset_ns: int | None = None  # host UTC ns - device ns, set at the first sample
        self._first_time_ns: int | None = None  # device time_ns of the first sample
        self._gyro_angle: float | None = None  # host-side gyro integration state
        self._gyro_boot = -1
        self._gyro_prev_ns = 0
        self._last_time_ns: int | None = None
        self._next_tf_ns = 0
        self._pending_frames: list[bytes] = []
        self._pending_times: list[np.ndarray] = []
        self._pending_truth: list[bytes] = []
        self._pending_truth_times: list[int] = []
        self._pending_boot = 0
        self._pending_count = 0
        self._truth_encoder = bp.Encoder()
        self._closed = False
        # The recording ends here (device seconds): later samples of the last read are not
        # part of it. None: no limit.
        self.limit_s: float | None = None
        self.seen_s = 0.0  # device seconds of the latest sample received, kept or not

    # ---- time ----
    def _log_time(self, device_ns: int, host_ns: int) -> int:
        if self._offset_ns is None:
            return host_ns
        return device_ns - (self._first_time_ns or 0) + self._offset_ns

    def device_seconds(self, time_ns) -> np.ndarray | float:
        """Device time since the recording's first sample, seconds."""
        return (time_ns - (self._first_time_ns or 0)) * 1e-9

    @property
    def duration_s(self) -> float:
        if self._last_time_ns is None:
            return 0.0
        return float(self.device_seconds(self._last_time_ns))

    # ---- batches ----
    def handle(self, batch: Batch, host_ns: int) -> None:
        """Everything one decoder batch holds, in stream order."""
        samples = batch.samples
        start = 0
        truths: list[Truth] = []  # a TRUTH follows its SAMPLE: written after the samples' run
        for index, record in batch.events:
            if isinstance(record, Truth):
                truths.append(record)  # splitting the run per TRUTH cost ~150 µs a sample
                continue
            if index > start:
                self._samples(samples, start, index, host_ns)
                start = index
            if truths:
                self._truths(truths, host_ns)
                truths = []
            self._record(record, host_ns)
        if len(samples) > start:
            self._samples(samples, start, len(samples), host_ns)
        if truths:
            self._truths(truths, host_ns)

    def _record(self, record, host_ns: int) -> None:
        if isinstance(record, Hello):
            self._hello(record)
        elif isinstance(record, Truth):
            self._truths([record], host_ns)
        elif isinstance(record, Status):
            self._status(record, host_ns)
        elif isinstance(record, Log):
            self.log(record.level, record.text, "board", host_ns)
        elif isinstance(record, TextLine):
            level = LOG_ERROR if _looks_like_error(record.text) else LOG_INFO
            self.log(level, record.text, "repl", host_ns)
        elif isinstance(record, Error):
            name = bp.FRAME_NAMES.get(record.cmd_type, hex(record.cmd_type))
            self.log(LOG_ERROR, f"board refused {name}: {record.message}", "board", host_ns)
        elif isinstance(record, Reset):
            self._flush_frames()
            self.log(
                LOG_WARNING,
                f"board reset ({record.reason}); boot {record.boot} begins",
                "tiltlog",
                host_ns,
            )

    def _hello(self, record: Hello) -> None:
        device = DeviceInfo.from_hello(dict(record.info))
        if device != self.device:
            self.device = device
            self._mcap.add_metadata(layout.META_DEVICE, device.to_metadata())

    def _samples(self, block, lo: int, hi: int, host_ns: int) -> None:
        if self.device is None:
            return  # cannot convert before a HELLO; the recorder never starts streaming first
        device = self.device
        time_ns = block.time_ns[lo:hi]
        raw = block.raw[lo:hi]
        boots = block.boot[lo:hi]
        if self._offset_ns is None:
            self._first_time_ns = int(time_ns[0])
            self._offset_ns = host_ns
        self.seen_s = float(self.device_seconds(time_ns[-1]))
        if self.limit_s is not None:
            keep = int(
                np.searchsorted(time_ns, self._first_time_ns + self.limit_s * 1e9, side="right")
            )
            if keep < len(time_ns):
                hi = lo + keep
                if hi == lo:
                    return
                time_ns, raw, boots = time_ns[:keep], raw[:keep], boots[:keep]
        t_s = self.device_seconds(time_ns)
        log_times = (time_ns - self._first_time_ns + self._offset_ns).tolist()
        publish = [host_ns] * len(log_times)
        acc_angle = units.acc_angle_deg(raw, device)
        rate = units.tilt_rate_dps(raw, device)
        gyro_angle = self._integrate_gyro(time_ns, boots, acc_angle, rate)
        seq = block.seq[lo:hi]
        self._mcap.add_messages(
            self._channels[layout.IMU.topic],
            log_times,
            messages.imu_messages(
                t_s,
                seq,
                boots,
                block.t_us[lo:hi],
                raw,
                units.accel_g(raw, device),
                units.gyro_dps(raw, device),
                units.temperature_c(raw),
            ),
            publish,
            seq.tolist(),
        )
        self._mcap.add_messages(
            self._channels[layout.TILT.topic],
            log_times,
            messages.tilt_messages(t_s, acc_angle, gyro_angle, block.angle[lo:hi], rate),
            publish,
        )
        self._transforms(time_ns, block.angle[lo:hi], log_times, host_ns)
        # The lossless store: frames as received, batched per boot.
        boot = int(boots[0])
        if boot != self._pending_boot or int(boots[-1]) != boot:
            self._flush_frames()
        self._pending_boot = int(boots[-1])
        size = bp.SAMPLE_FRAME_SIZE
        self._pending_frames.append(block.frames[lo * size : hi * size])
        self._pending_times.append(time_ns - self._first_time_ns)
        self._pending_count += hi - lo
        self.samples_written += hi - lo
        self._last_time_ns = int(time_ns[-1])
        self.last_acc_angle = float(acc_angle[-1])
        self.last_board_angle = float(block.angle[hi - 1])
        if self._pending_count >= layout.FRAME_BATCH_MAX:
            self._flush_frames()

    def _integrate_gyro(self, time_ns, boots, acc_angle, rate) -> np.ndarray:
        """Host-side gyro angle: starts at the first accelerometer angle of each boot."""
        out = np.empty(len(time_ns))
        start = 0
        n = len(time_ns)
        while start < n:
            boot = int(boots[start])
            end = start + int(np.searchsorted(boots[start:], boot, side="right"))
            if boot != self._gyro_boot or self._gyro_angle is None:
                self._gyro_boot = boot
                self._gyro_angle = float(acc_angle[start])
                prev_ns = int(time_ns[start])
            else:
                prev_ns = self._gyro_prev_ns
            t = time_ns[start:end]
            dt = np.diff(t, prepend=prev_ns) * 1e-9
            seg = self._gyro_angle + np.cumsum(rate[start:end] * dt)
            out[start:end] = seg
            self._gyro_angle = float(seg[-1])
            self._gyro_prev_ns = int(t[-1])
            start = end
        return out

    def _transforms(self, time_ns, board_angle, log_times, host_ns) -> None:
        step = 1_000_000_000 // layout.TRANSFORM_RATE_HZ
        channel = self._channels[layout.TRANSFORM.topic]
        last = int(time_ns[-1])
        if last < self._next_tf_ns:
            return
        idx = np.searchsorted(time_ns, self._next_tf_ns)
        while idx < len(time_ns):
            lt = log_times[idx]
            self._mcap.add_message(
                channel,
                lt,
                messages.transform_message(
                    lt, float(board_angle[idx]), layout.WORLD_FRAME, layout.BOARD_FRAME
                ),
                host_ns,
            )
            self._next_tf_ns = int(time_ns[idx]) + step
            idx = np.searchsorted(time_ns, self._next_tf_ns)

    def _truths(self, records: list[Truth], host_ns: int) -> None:
        if self._first_time_ns is None:
            return
        if self.limit_s is not None:  # like the samples: none past the end of the recording
            end = self._first_time_ns + self.limit_s * 1e9
            records = [r for r in records if r.time_ns <= end]
            if not records:
                return
        time_ns = np.array([r.time_ns for r in records], dtype=np.int64)
        self._mcap.add_messages(
            self._channels[layout.TRUTH.topic],
            (time_ns - self._first_time_ns + self._offset_ns).tolist(),
            messages.truth_messages(
                self.device_seconds(time_ns),
                np.array([r.angle_deg for r in records]),
                np.array([r.rate_dps for r in records]),
            ),
            [host_ns] * len(records),
        )
        encode = self._truth_encoder.truth
        self._pending_truth.extend(
            bytes(encode(r.seq, r.t_us, r.angle_deg, r.rate_dps)) for r in records
        )
        self._pending_truth_times.extend((time_ns - self._first_time_ns).tolist())

    def _status(self, record: Status, host_ns: int) -> None:
        values = {"device_time_s": float(self.device_seconds(record.time_ns))}
        values.update({k: getattr(record, k) for k in bp.STATUS_FIELDS[1:]})
        self._write_plain(
            layout.BOARD_STATUS, self._log_time(record.time_ns, host_ns), values, host_ns
        )

    def _write_plain(self, topic, log_time: int, values: dict, host_ns: int) -> None:
        self._mcap.add_message(
            self._channels[topic.topic], log_time, messages.plain_message(values), host_ns
        )

    # ---- host-side messages ----
    def log(self, level: int, text: str, name: str, host_ns: int) -> None:
        """A foxglove.Log line on /log (board LOG frames, REPL text, tiltlog's own notes)."""
        lt = self._host_log_time(host_ns)
        self._mcap.add_message(
            self._channels[layout.LOG.topic],
            lt,
            messages.log_message(lt, level, text, name),
            host_ns,
        )

    def _host_log_time(self, host_ns: int) -> int:
        # Host events sit at the device time of the latest sample, so they line up with data.
        if self._last_time_ns is None:
            return host_ns
        return self._log_time(self._last_time_ns, host_ns)

    def marker(self, label: str, reference_angle_deg: float | None, host_ns: int) -> None:
        t_s = self.duration_s
        self._write_plain(
            layout.MARKERS,
            self._host_log_time(host_ns),
            {"device_time_s": t_s, "label": label, "reference_angle_deg": reference_angle_deg},
            host_ns,
        )

    def link(self, stats: LinkStats, elapsed_s: float, rate_hz: float, host_ns: int) -> None:
        values = {
            "device_time_s": self.duration_s,
            "elapsed_s": elapsed_s,
            "samples": self.samples_written,
            "sample_rate_hz": rate_hz,
            "frames_ok": stats.frames_ok,
            "frames_lost": stats.frames_lost,
            "crc_errors": stats.crc_failures,
            "bytes_discarded": stats.bytes_discarded,
            "text_lines": stats.text_lines,
            "resets": stats.resets,
            "bytes_received": stats.bytes_in,
            "loss_percent": stats.loss_percent,
        }
        self._write_plain(layout.LINK, self._host_log_time(host_ns), values, host_ns)

    # ---- durability ----
    def _flush_frames(self) -> None:
        if not self._pending_count and not self._pending_truth:
            return
        times = (
            np.concatenate(self._pending_times) if self._pending_times else np.zeros(0, np.int64)
        )
        body = messages.frame_batch_message(
            self._pending_boot,
            b"".join(self._pending_frames),
            times,
            b"".join(self._pending_truth),
            self._pending_truth_times,
        )
        first = int(times[0]) if len(times) else (self._pending_truth_times[0])
        lt = first + (self._offset_ns or 0)
        self._mcap.add_message(self._channels[layout.FRAMES.topic], lt, body, lt)
        self._pending_frames, self._pending_times = [], []
        self._pending_truth, self._pending_truth_times = [], []
        self._pending_count = 0

    def flush(self) -> None:
        """Closes the chunk and fsyncs: everything handled so far survives a crash."""
        self._flush_frames()
        try:
            self._mcap.flush_chunk()
        except OSError as err:
            raise _write_error(self.path, err) from err

    def close(self, stats: LinkStats | None = None) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._flush_frames()
            if self.device is not None:
                self._mcap.add_metadata(layout.META_DEVICE, self.device.to_metadata())
            if stats is not None:
                self._mcap.add_metadata(
                    layout.META_LINK_SUMMARY,
                    link_summary(stats, self.samples_written, self.duration_s),
                )
            self._mcap.finish()
        except OSError as err:
            # Closing flushes the file's buffer, which fails again on a full disk: that second
            # OSError must not replace the one-sentence error.
            with contextlib.suppress(OSError):
                self._file.close()
            raise _write_error(self.path, err) from err
        try:
            self._file.close()
        except OSError as err:
            raise _write_error(self.path, err) from err

    @property
    def file_size(self) -> int:
        try:
            return os.path.getsize(self.path)
        except OSError:
            return 0

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _looks_like_error(text: str) -> bool:
    return text.startswith("Traceback") or "Error:" in text or text.startswith("  File ")


def _write_error(path: Path, err: OSError) -> TiltlogError:
    import errno

    if err.errno == errno.ENOSPC:
        return DiskFullError(
            f"The disk is full; recording stopped and {path} holds everything up to the last "
            "second before it filled. Free some space before recording again."
        )
    return TiltlogError(f"Writing {path} failed: {err.strerror or err}.")
