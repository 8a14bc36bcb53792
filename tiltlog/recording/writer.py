"""Writes a tiltlog recording: decoder batches in, the layout's topics and metadata out.

Timing (docs/recording.md): the device clock is the timing truth. Each message's log_time is
the sample's unwrapped device time mapped onto host UTC by one offset, fixed when the first
sample arrives (host receive time of that sample minus its device time), so USB batching
jitter never shows in plots; publish_time is the host time the bytes were received (by the
latest read of the batch: the recorder writes a real-time stream's reads together, up to
tiltlog.record.WRITE_EVERY_S of them).

Durability: flush() closes the current zstd chunk and fsyncs; the recorder calls it every
layout.FLUSH_INTERVAL_S, so a crash loses at most about a second. close() (also on Ctrl-C,
SIGTERM, a pulled cable) writes the link summary and the indexed summary section.

/link is written by device time, at each whole second of it, and once more at close with the
link summary's counters. Every message goes through one method, which also hands it, as
written, to an optional listener (tiltlog.recording.live_view serves a live Foxglove view).
"""

from __future__ import annotations

import contextlib
import os
from bisect import bisect_left
from pathlib import Path

import numpy as np

from tiltlog import __version__
from tiltlog.errors import DiskFullError, OutputError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import layout, messages
from tiltlog.recording.mcap_writer import McapWriter
from tiltlog.recording.session import Session
from tiltlog.wire import units
from tiltlog.wire.clock import boot_spans
from tiltlog.wire.columns import pack_truth_frames
from tiltlog.wire.device_info import DeviceInfo
from tiltlog.wire.records import (
    Batch,
    Error,
    Hello,
    LinkStats,
    Log,
    Reset,
    Status,
    TextLine,
    Truth,
    Truths,
)

# The decoder's counters each file keeps, under the decoder's own names.
SUMMARY_COUNTERS = (
    "frames_ok",
    "frames_lost",
    "sequence_gaps",
    "crc_errors",
    "frames_truncated",
    "frames_malformed",
    "bytes_received",
    "bytes_discarded",
    "text_lines",
    "resets",
)
LINK_COUNTERS = (
    "frames_ok",
    "frames_lost",
    "crc_errors",
    "bytes_discarded",
    "text_lines",
    "resets",
    "bytes_received",
)  # fmt: skip  (the /link topic, once a device second)


def link_summary(
    stats: LinkStats,
    samples: int,
    duration_s: float,
    stopped_by: str | None = None,
    requested_s: float | None = None,
) -> dict[str, str]:
    """The link counters as the tiltlog.link_summary metadata record (all text)."""
    summary = {
        "samples": str(samples),
        "duration_s": repr(duration_s),  # device time from the first to the last sample
        "loss_percent": f"{stats.loss_percent:.4f}",
    }
    if stopped_by is not None:
        summary[layout.LINK_STOPPED_BY] = stopped_by
    if requested_s is not None:
        summary[layout.LINK_REQUESTED_S] = repr(float(requested_s))
    summary.update((name, str(getattr(stats, name))) for name in SUMMARY_COUNTERS)
    return summary


# zstd level 1, not 3: on a recording's chunks (a second of /imu, /tilt, /truth JSON) it is
# both faster, by about a third, and 8-11 % smaller (measured on the simulated experiments);
# compression was the largest cost per sample after formatting the JSON.
ZSTD_LEVEL = 1
_FLUSH_INTERVAL_NS = round(layout.FLUSH_INTERVAL_S * 1e9)
_LINK_INTERVAL_NS = 1_000_000_000  # /link: one at each whole second of device time


class RecordingWriter:
    """One recording file. Use as a context manager; close() is idempotent."""

    def __init__(self, path: Path, session: Session) -> None:
        self.path = Path(path)
        self.session = session
        try:
            self._file = self.path.open("wb")
        except OSError as err:
            raise OutputError(f"{self.path} cannot be written: {err.strerror}.") from err
        self._mcap = McapWriter(
            self._file,
            profile=layout.PROFILE,
            library=f"{layout.LIBRARY_PREFIX} {__version__}",
            level=ZSTD_LEVEL,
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
        self._gyro_angle = units.GyroAngle()  # /tilt's angle_gyro_deg, across batches
        self._last_time_ns: int | None = None
        self._next_tf_ns = 0
        self._scene_ns: int | None = None  # device time of the latest /board/scene
        self._pending_frames: list[bytes] = []
        self._pending_times: list[np.ndarray] = []
        self._pending_truth: list[bytes] = []
        self._pending_truth_times: list[int] = []
        self._pending_boot = 0
        self._pending_count = 0
        self._boot = 0  # the board's current boot (the decoder's Reset events)
        self._device_boot: int | None = None  # the boot of the latest tiltlog.device record
        self._device_metadata: dict[str, str] = {}  # that record
        self._text: messages.SampleText | None = None  # /imu and /tilt bodies, that device's
        self._closed = False
        # Chunks also close by device time (at most FLUSH_INTERVAL_S of samples each), not only
        # when the recorder's wall clock says so: a simulation at full speed runs a hundred
        # device seconds per wall second, and a cut file must still lose only about a second.
        self._next_flush_ns: int | None = None
        # The recording ends here (device seconds): later samples of the last read are not
        # part of it. None: no limit.
        self.limit_s: float | None = None
        self.seen_s = 0.0  # device seconds of the latest sample received, kept or not
        # Called as listener(topic, log_times, bodies) with every message the file gets, as
        # written (tiltlog.recording.live_view serves them); None: nobody listens.
        self.listener = None
        # /link is written at the first sample of every whole device second (_device_links),
        # so a full-speed simulation has one per second of data like a board's recording.
        self.started_ns: int | None = None  # host UTC ns the recording began (elapsed_s)
        self._last_host_ns = 0  # the latest host time handed in (the final /link's)
        self._next_link_ns: int | None = None  # device ns of the next whole second
        self._link_from: tuple[int, int] = (0, 0)  # (device ns, samples) of the latest /link
        self._last_link: dict | None = None  # its values, elapsed_s aside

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

    # ---- every message ----
    def _add(
        self, topic: str, log_times: list, bodies: list, publish_times: list, seqs=None
    ) -> None:
        """Writes messages of one topic; every message of the file goes through here, so a
        listener (the live view) gets exactly the file's bytes at the file's log_time."""
        self._mcap.add_messages(self._channels[topic], log_times, bodies, publish_times, seqs)
        if self.listener is None:
            return
        try:
            self.listener(topic, log_times, bodies)
        except Exception as err:  # a live view's failure must never cost the file a sample
            self.listener = None
            self.log(bp.LOG_WARNING, f"live view stopped: {err}", "tiltlog", publish_times[-1])

    # ---- batches ----
    def handle(self, batch: Batch, host_ns: int) -> None:
        """Everything one decoder batch holds, in stream order."""
        self._host_time(host_ns)
        samples = batch.samples
        truths = batch.truths
        start = 0
        # A TRUTH follows its SAMPLE: the truths before an event are written after the samples'
        # run up to it (splitting the run per TRUTH cost ~150 µs a sample), as columns.
        places = truths.event_pos
        written = 0
        for k, (index, record) in enumerate(batch.events):
            if index > start:
                self._samples(batch, start, index, host_ns)
                start = index
            if written < len(truths) and places[written] <= k:
                upto = int(np.searchsorted(places, k, side="right"))
                self._truths(truths, written, upto, host_ns)
                written = upto
            self._record(record, host_ns)
        if len(samples) > start:
            self._samples(batch, start, len(samples), host_ns)
        if written < len(truths):
            self._truths(truths, written, len(truths), host_ns)
        # Batches and chunks close here, after the batch's TRUTH frames: they stay in the
        # FrameBatch of their samples, so a batch lost to damage takes no other's truth.
        if self._pending_count >= layout.FRAME_BATCH_MAX:
            self._flush_frames()
        if self._next_flush_ns is not None and self._last_time_ns >= self._next_flush_ns:
            self.flush()

    def _record(self, record, host_ns: int) -> None:
        if isinstance(record, Hello):
            self._hello(record)
        elif isinstance(record, Truth):  # (a decoder's batches carry them as columns)
            self._truths(Truths.from_record(record), 0, 1, host_ns)
        elif isinstance(record, Status):
            self._status(record, host_ns)
        elif isinstance(record, Log):
            self.log(record.level, record.text, "board", host_ns)
        elif isinstance(record, TextLine):
            level = bp.LOG_ERROR if _looks_like_error(record.text) else bp.LOG_INFO
            self.log(level, record.text, "repl", host_ns)
        elif isinstance(record, Error):
            name = bp.FRAME_NAMES.get(record.cmd_type, hex(record.cmd_type))
            self.log(bp.LOG_ERROR, f"board refused {name}: {record.message}", "board", host_ns)
        elif isinstance(record, Reset):
            self._flush_frames()
            self._boot = record.boot
            self.log(
                bp.LOG_WARNING,
                f"board reset ({record.reason}); boot {record.boot} begins",
                "tiltlog",
                host_ns,
            )

    def _hello(self, record: Hello) -> None:
        """One tiltlog.device record per boot, and another when the board's parameters change
        (docs/recording.md): replay converts each sample with the record of its own stretch."""
        device = DeviceInfo.from_hello(dict(record.info))
        if device != self.device or self._boot != self._device_boot:
            self._flush_frames()  # the frames it does not apply to are stored before it
            self.device = device
            self._device_boot = self._boot
            self._device_metadata = self._device_record(device)
            self._mcap.add_metadata(layout.META_DEVICE, self._device_metadata)
            self._text = _sample_text(device)

    def _device_record(self, device: DeviceInfo) -> dict[str, str]:
        after = -1 if self._last_time_ns is None else self._last_time_ns - self._first_time_ns
        return {
            **device.to_metadata(),
            layout.DEVICE_BOOT: str(self._boot),
            layout.DEVICE_AFTER_NS: str(after),
        }

    def _samples(self, batch: Batch, lo: int, hi: int, host_ns: int) -> None:
        """Samples lo..hi of a batch (one boot's run): their topics and the lossless store."""
        if self.device is None:
            return  # cannot convert before a HELLO; the recorder never starts streaming first
        spans = boot_spans(batch.samples.boot[lo:hi])
        if len(spans) > 1:  # (a Reset event splits runs already; this keeps it so regardless)
            for a, b in spans:
                self._samples(batch, lo + a, lo + b, host_ns)
            return
        time_ns = batch.samples.device_time_ns[lo:hi]
        if self._offset_ns is None:
            self._first_time_ns = int(time_ns[0])
            self._offset_ns = host_ns
            self._next_flush_ns = self._first_time_ns + _FLUSH_INTERVAL_NS
            self._next_link_ns = self._first_time_ns + _LINK_INTERVAL_NS
            self._link_from = (self._first_time_ns, self.samples_written + 1)
            self._board_scene(self._first_time_ns)
        self.seen_s = float(self.device_seconds(time_ns[-1]))
        if self.limit_s is not None:  # later samples of the last read are past the end
            end = self._first_time_ns + self.limit_s * 1e9
            hi = lo + int(np.searchsorted(time_ns, end, side="right"))
            if hi == lo:
                return
        self._sample_topics(batch.samples, lo, hi, host_ns)
        self._store_frames(batch, lo, hi)
        self._device_links(batch.samples.device_time_ns[lo:hi], batch.stats, host_ns)

    def _sample_topics(self, block, lo: int, hi: int, host_ns: int) -> None:
        """/imu, /tilt (every sample) and /tf (at TRANSFORM_RATE_HZ) of samples lo..hi."""
        device = self.device
        time_ns, raw, boots = block.device_time_ns[lo:hi], block.raw[lo:hi], block.boot[lo:hi]
        board_angle = block.board_angle[lo:hi]
        t_s = self.device_seconds(time_ns)
        log_times = (time_ns - self._first_time_ns + self._offset_ns).tolist()
        publish = [host_ns] * len(log_times)
        acc_angle = units.acc_angle_deg(raw, device)
        rate = units.tilt_rate_dps(raw, device)
        seq = block.seq[lo:hi]
        gyro_angle = self._gyro_angle.extend(time_ns, boots, acc_angle, rate)
        imu, tilt = self._text.bodies(
            t_s, seq, boots, block.t_us[lo:hi], raw, acc_angle, gyro_angle, board_angle, rate
        )
        self._add(layout.IMU.topic, log_times, imu, publish, seq.tolist())
        self._add(layout.TILT.topic, log_times, tilt, publish)
        self._transforms(time_ns, board_angle, log_times, host_ns)
        self.last_acc_angle = float(acc_angle[-1])
        self.last_board_angle = float(board_angle[-1])

    def _store_frames(self, batch: Batch, lo: int, hi: int) -> None:
        """The lossless store: SAMPLE frames lo..hi as received, batched per boot."""
        time_ns = batch.samples.device_time_ns[lo:hi]
        boot = int(batch.samples.boot[lo])
        if boot != self._pending_boot:
            self._flush_frames()
        self._pending_boot = boot
        size = bp.SAMPLE_FRAME_SIZE
        self._pending_frames.append(batch.frames[lo * size : hi * size])
        self._pending_times.append(time_ns - self._first_time_ns)
        self._pending_count += hi - lo
        self.samples_written += hi - lo
        self._last_time_ns = int(time_ns[-1])

    def _transforms(self, time_ns, board_angle, log_times, host_ns) -> None:
        step = 1_000_000_000 // layout.TRANSFORM_RATE_HZ
        if int(time_ns[-1]) < self._next_tf_ns:
            return
        times = time_ns.tolist()
        picked = []  # the sample of each /tf: the first at or after the previous one + step
        idx = bisect_left(times, self._next_tf_ns)
        while idx < len(times):
            picked.append(idx)
            self._next_tf_ns = times[idx] + step
            idx = bisect_left(times, self._next_tf_ns)  # (np.searchsorted's own search)
        angles = board_angle[picked].tolist()
        lts = [log_times[i] for i in picked]
        bodies = [
            messages.transform_message(lt, angle, layout.WORLD_FRAME, layout.BOARD_FRAME)
            for lt, angle in zip(lts, angles)
        ]
        self._add(layout.TRANSFORM.topic, lts, bodies, [host_ns] * len(lts))

    def _board_scene(self, device_ns: int) -> None:
        """/board/scene at the first sample and at every flush (by wall or device time), so
        there is one in every second of the file and Foxglove shows the board soon after any
        seek; not again while no sample has arrived since (a stalled board's flushes)."""
        if device_ns == self._scene_ns:
            return
        self._scene_ns = device_ns
        lt = self._log_time(device_ns, 0)
        body = messages.board_scene_message(lt, layout.BOARD_FRAME)
        self._add(layout.BOARD_SCENE.topic, [lt], [body], [lt])

    def _truths(self, truths: Truths, lo: int, hi: int, host_ns: int) -> None:
        """/truth and the lossless store of the TRUTH frames lo..hi of a batch."""
        if self._first_time_ns is None:
            return
        time_ns = truths.device_time_ns[lo:hi]
        keep = slice(lo, hi)
        if self.limit_s is not None:  # like the samples: none past the end of the recording
            end = self._first_time_ns + self.limit_s * 1e9
            kept = time_ns <= end
            if not kept.all():
                keep = np.flatnonzero(kept) + lo
                time_ns = truths.device_time_ns[keep]
            if not len(time_ns):
                return
        angle, rate = truths.angle_deg[keep], truths.rate_dps[keep]
        self._add(
            layout.TRUTH.topic,
            (time_ns - self._first_time_ns + self._offset_ns).tolist(),
            messages.truth_messages(self.device_seconds(time_ns), angle, rate),
            [host_ns] * len(time_ns),
        )
        self._pending_truth.append(
            pack_truth_frames(truths.seq[keep], truths.t_us[keep], angle, rate)
        )
        self._pending_truth_times.extend((time_ns - self._first_time_ns).tolist())

    def _status(self, record: Status, host_ns: int) -> None:
        values = {"device_time_s": float(self.device_seconds(record.device_time_ns))}
        values.update({k: getattr(record, k) for k in bp.STATUS_FIELDS[1:]})
        self._write_plain(
            layout.BOARD_STATUS, self._log_time(record.device_time_ns, host_ns), values, host_ns
        )

    def _write_plain(self, topic, log_time: int, values: dict, host_ns: int) -> None:
        self._add(topic.topic, [log_time], [messages.plain_message(values)], [host_ns])

    # ---- host-side messages ----
    def log(self, level: int, text: str, name: str, host_ns: int) -> None:
        """A foxglove.Log line on /log (board LOG frames, REPL text, tiltlog's own notes)."""
        lt = self._host_log_time(host_ns)
        body = messages.log_message(lt, level, text, name)
        self._add(layout.LOG.topic, [lt], [body], [host_ns])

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

    # ---- /link ----
    def silent_link(self, stats: LinkStats, host_ns: int) -> None:
        """A /link at the latest sample with a rate of 0: the recorder writes one for each wall
        second in which no device time passed (a stalled or silent board), when no device
        second is crossed to bring one, so a stall shows in /link too."""
        self._host_time(host_ns)
        self._write_link(self._last_time_ns, self.samples_written, stats, host_ns, rate=0.0)

    def _device_links(self, time_ns: np.ndarray, stats: LinkStats, host_ns: int) -> None:
        """A /link at the first sample of each whole device second among time_ns (the samples
        just stored), with the samples up to it and the rate over the device time since the
        previous /link. The decoder's counters are those after the read that brought it: a
        board's reads are milliseconds apart, a full-speed simulation's a device second or more."""
        if self._next_link_ns is None or int(time_ns[-1]) < self._next_link_ns:
            return
        stored_before = self.samples_written - len(time_ns)
        idx = int(np.searchsorted(time_ns, self._next_link_ns))
        while idx < len(time_ns):
            t = int(time_ns[idx])
            self._write_link(t, stored_before + idx + 1, stats, host_ns)
            # (after a gap of several seconds, one /link: the next is at the next whole second)
            whole = (t - self._first_time_ns) // _LINK_INTERVAL_NS + 1
            self._next_link_ns = self._first_time_ns + whole * _LINK_INTERVAL_NS
            idx = int(np.searchsorted(time_ns, self._next_link_ns))

    def _write_link(
        self,
        device_ns: int | None,
        samples: int,
        stats: LinkStats,
        host_ns: int,
        *,
        rate: float | None = None,
        unless_unchanged: bool = False,
    ) -> None:
        """One /link message at device_ns (None: before the first sample). rate None: samples
        per device second since the previous /link (its rate again if no device time passed)."""
        from_ns, from_samples = self._link_from
        if device_ns is not None and device_ns > from_ns:
            if rate is None:
                rate = (samples - from_samples) / ((device_ns - from_ns) * 1e-9)
            self._link_from = (device_ns, samples)
        elif rate is None:
            rate = self._last_link["sample_rate_hz"] if self._last_link else 0.0
        started = host_ns if self.started_ns is None else self.started_ns
        values = {
            "device_time_s": 0.0 if device_ns is None else float(self.device_seconds(device_ns)),
            "elapsed_s": (host_ns - started) * 1e-9,
            "samples": samples,
            "sample_rate_hz": rate,
            **{name: getattr(stats, name) for name in LINK_COUNTERS},
            "loss_percent": stats.loss_percent,
        }
        unchanged = {k: v for k, v in values.items() if k != "elapsed_s"}
        if unless_unchanged and unchanged == self._last_link:
            return
        self._last_link = unchanged
        log_time = host_ns if device_ns is None else self._log_time(device_ns, host_ns)
        self._write_plain(layout.LINK, log_time, values, host_ns)

    def _host_time(self, host_ns: int) -> None:
        if self.started_ns is None:
            self.started_ns = host_ns
        self._last_host_ns = host_ns

    # ---- durability ----
    def _flush_frames(self) -> None:
        if not self._pending_count and not self._pending_truth:
            return
        times = (
            np.concatenate(self._pending_times) if self._pending_times else np.zeros(0, np.int64)
        )
        body = messages.frame_batch_message(
            self._pending_boot,
            self.samples_written - self._pending_count,
            b"".join(self._pending_frames),
            times,
            b"".join(self._pending_truth),
            self._pending_truth_times,
        )
        first = int(times[0]) if len(times) else (self._pending_truth_times[0])
        lt = first + (self._offset_ns or 0)
        self._add(layout.FRAMES.topic, [lt], [body], [lt])
        self._pending_frames, self._pending_times = [], []
        self._pending_truth, self._pending_truth_times = [], []
        self._pending_count = 0

    def flush(self) -> None:
        """Closes the chunk and fsyncs: everything handled so far survives a crash."""
        if self._last_time_ns is not None:
            self._next_flush_ns = self._last_time_ns + _FLUSH_INTERVAL_NS
            self._board_scene(self._last_time_ns)
        self._flush_frames()
        try:
            self._mcap.flush_chunk()
        except OSError as err:
            raise _write_error(self.path, err) from err

    def close(
        self,
        stats: LinkStats | None = None,
        *,
        stopped_by: str | None = None,
        requested_s: float | None = None,
    ) -> None:
        """Finishes the file; ``stopped_by`` and ``requested_s`` (what ended the recording,
        the duration asked for) go into the link summary with the counters."""
        if self._closed:
            return
        self._closed = True
        try:
            if stats is not None and self.started_ns is not None:
                # The last /link holds the link summary's counters (not again if it already
                # does: a recording that ended at a whole second).
                last = self._last_time_ns
                self._write_link(
                    last, self.samples_written, stats, self._last_host_ns, unless_unchanged=True
                )
            self._flush_frames()
            if self.device is not None:  # repeated unchanged: the reader keeps one of each
                self._mcap.add_metadata(layout.META_DEVICE, self._device_metadata)
            if stats is not None:
                self._mcap.add_metadata(
                    layout.META_LINK_SUMMARY,
                    link_summary(
                        stats, self.samples_written, self.duration_s, stopped_by, requested_s
                    ),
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


def _sample_text(device: DeviceInfo) -> messages.SampleText:
    """The /imu and /tilt bodies of this device's samples. The counts are converted by the very
    functions of tiltlog.wire.units that convert a batch (elementwise arithmetic: each value
    is the one a batch's would be), on a block whose every column holds them."""

    def block(counts: np.ndarray) -> np.ndarray:
        return np.repeat(counts[:, None], 7, axis=1)

    return messages.SampleText(
        accel=lambda axis, counts: units.accel_g(block(counts), device)[:, axis],
        gyro=lambda axis, counts: units.gyro_dps(block(counts), device)[:, axis],
        temperature=lambda counts: units.temperature_c(block(counts)),
        rate=lambda counts: units.tilt_rate_dps(block(counts), device),
        rate_column=units.GX + device.gyro_axis,
    )


def _looks_like_error(text: str) -> bool:
    return text.startswith("Traceback") or "Error:" in text or text.startswith("  File ")


def _write_error(path: Path, err: OSError) -> OutputError:
    import errno

    if err.errno == errno.ENOSPC:
        return DiskFullError(
            f"The disk is full; recording stopped and {path} holds everything up to the last "
            "second before it filled. Free some space before recording again."
        )
    return OutputError(f"Writing {path} failed: {err.strerror or err}.")
