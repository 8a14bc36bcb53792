"""Reading tiltlog recordings: metadata and the lossless sample columns, checked, fast.

The samples are loaded from the `/imu/frames` topic (the SAMPLE frames exactly as received,
batched; see docs/recording.md), never from the per-sample JSON topics: the recorder writes that
topic to chunks of its own, so only those few chunks are decompressed, and the frames are decoded
with one numpy structured dtype.

Nothing read is trusted unchecked (tiltlog.recording.mcap_scan): every chunk's CRC, every
metadata record's CRC, and every stored frame's own CRC-32. What fails is skipped and counted,
and ``Recording.problems()`` says in one sentence each what was lost: how many samples and
where (each batch says how many samples came before it, so the samples of a lost batch are
counted exactly), or that the file was never finished and where it ends.
"""

from __future__ import annotations

import binascii
import json
import re
import zlib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from tiltlog.errors import RecordingError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import base64_bulk, layout, mcap_scan
from tiltlog.recording.base64_bulk import Decode
from tiltlog.wire import columns
from tiltlog.wire.columns import Samples, TruthColumns
from tiltlog.wire.device_info import DeviceInfo, DeviceRecord, DeviceSpan, device_spans


@dataclass(frozen=True)
class Marker:
    device_time_s: float
    label: str
    reference_angle_deg: float | None


@dataclass(frozen=True)
class SampleLoss:
    """Samples the file held once and no longer does (damage), between two that survive."""

    count: int | None  # None: not known (a file written before batches counted their samples)
    after_s: float | None  # device time of the last sample before them (None: the start)
    before_s: float | None  # of the first sample after them (None: the end of the file)
    why: str  # "damaged chunk", "failed CRC-32"


@dataclass(frozen=True)
class _FrameBatch:
    log_time: int
    boot: int
    first_sample: int | None
    count: int  # as stored, before frames failing their CRC are dropped
    frames: bytes
    time_ns: np.ndarray
    truth_count: int
    truth_b64: tuple[str, str]  # frames, device times: decoded only by load_truth (JSON path)
    payload: bool = True  # False: frames and truth dropped, time_ns only the first and last
    truth_decoded: tuple[bytes, bytes] | None = None  # the written form's, decoded as it is read

    def without_payload(self) -> _FrameBatch:
        """This batch as the losses and the time offset read it (counts, first and last
        device time), without its frames: what a recording keeps once they are loaded."""
        ends = self.time_ns[[0, -1]] if len(self.time_ns) else self.time_ns
        return _FrameBatch(self.log_time, self.boot, self.first_sample, self.count, b"",
                           np.array(ends), self.truth_count, ("", ""), payload=False)  # fmt: skip

    def truth(self, decode: Decode = binascii.a2b_base64) -> tuple[bytes, np.ndarray] | None:
        """(TRUTH frames, their device times), or None when they do not decode to their count."""
        try:
            frames, times = self.truth_decoded or tuple(decode(text) for text in self.truth_b64)
        except (binascii.Error, ValueError):
            return None
        if len(frames) != self.truth_count * columns.TRUTH_FRAME_SIZE or len(times) != (
            self.truth_count * 8
        ):
            return None
        return frames, np.frombuffer(times, "<i8")


@dataclass
class Recording:
    """An opened recording. Cheap: columns are loaded on demand with load_samples()."""

    path: Path
    device: DeviceInfo | None  # the latest device record's (for a summary; convert per span)
    device_records: tuple[DeviceRecord, ...]  # every tiltlog.device record, in file order
    metadata_records: tuple[tuple[str, dict[str, str]], ...]  # every Metadata record, in order
    session: dict[str, str]
    link_summary: dict[str, str]
    start_ns: int
    end_ns: int
    recovered: bool  # True when the file had no intact summary and was read record by record
    scan: mcap_scan.McapScan = field(repr=False)
    _batches: list[_FrameBatch] | None = field(default=None, repr=False)
    _frame_losses: list[SampleLoss] = field(default_factory=list, repr=False)
    _bad_json: dict[str, int] = field(default_factory=dict, repr=False)

    def require_device(self) -> DeviceInfo:
        if self.device is None:
            raise RecordingError(
                f"{self.path} has no tiltlog.device metadata, so its raw counts cannot be "
                "converted; it was not recorded by tiltlog record"
                + (", or that record is damaged." if self._metadata_damaged() else ".")
            )
        return self.device

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages per topic as the file's indexes state them (damaged chunks included; see
        readable_topic_counts)."""
        counts = self.scan.channel_message_counts
        if counts is None:
            counts = {}
            for chunk in self.scan.chunks:
                for cid, n in (chunk.message_counts or {}).items():
                    counts[cid] = counts.get(cid, 0) + n
        out = {ch.topic: 0 for ch in self.scan.channels.values()}
        for cid, n in counts.items():
            if cid in self.scan.channels:
                out[self.scan.channels[cid].topic] += n
        return out

    def readable_topic_counts(self) -> dict[str, int]:
        """Messages per topic in the chunks that pass their checks (reads every chunk)."""
        out = {ch.topic: 0 for ch in self.scan.channels.values()}
        for cid, n in self.scan.readable_message_counts().items():
            if cid in self.scan.channels:
                out[self.scan.channels[cid].topic] += n
        return out

    def device_spans(self, samples: Samples) -> tuple[DeviceSpan, ...]:
        """Where each boot and device record applies (tiltlog.wire.device_info.device_spans)."""
        self.require_device()
        return device_spans(self.device_records, samples.boot, samples.device_time_ns)

    def _frame_batches(self, *, payload: bool = True) -> list[_FrameBatch]:
        """The /imu/frames batches, read once; with their frames when ``payload`` (read again
        after release_payload() dropped them)."""
        if self._batches is None or (payload and self._batches and not self._batches[0].payload):
            batches, bad = [], 0
            bodies = self._topic_bodies(layout.FRAMES.topic)
            chars = sum(len(data) for _log_time, data in bodies)
            decode = base64_bulk.decoder_for(chars)
            strict = base64_bulk.strict_decoder_for(chars)
            for log_time, data in bodies:
                batch = _written_frame_batch(log_time, data, strict)
                if batch is _NOT_WRITTEN:
                    batch = _frame_batch(log_time, _json_object(data), decode)
                if batch is None:
                    bad += 1
                else:
                    batches.append(batch)
            if bad:  # (set, not added: a second read finds the same)
                self._bad_json[layout.FRAMES.topic] = bad
            if self._batches is None:
                self._frame_losses = _losses(batches, self._stored_total())
            self._batches = batches
        return self._batches

    def release_payload(self) -> None:
        """Drops the frames read for load_samples and load_truth (a third of the columns' size
        again, held for nothing once a caller has its columns); what was lost and the time
        offset stay known, and a later load reads the file again."""
        if self._batches is not None:
            self._batches = [b.without_payload() for b in self._batches]

    def _stored_total(self) -> int | None:
        """How many samples the recorder stored, from the link summary written at close."""
        try:
            return int(self.link_summary["samples"])
        except (KeyError, ValueError):
            return None

    def log_time_offset_ns(self) -> int:
        """log_time − device time of the samples (docs/recording.md, Timing)."""
        for batch in self._frame_batches(payload=False):
            if len(batch.time_ns):
                return int(batch.log_time) - int(batch.time_ns[0])
        return self.start_ns

    def load_samples(self) -> Samples:
        batches = self._frame_batches()
        good = [_valid_frames(b) for b in batches]
        dropped = [(b, ok) for b, ok in zip(batches, good) if not ok.all()]
        self._frame_losses = _losses(batches, self._stored_total()) + [
            _crc_loss(b, ok) for b, ok in dropped
        ]
        count = sum(int(ok.sum()) for ok in good)
        if count == 0:
            raise RecordingError(self._no_samples())
        frames = b"".join(
            b.frames if ok.all() else columns.records(b.frames)[ok].tobytes()
            for b, ok in zip(batches, good)
        )
        return Samples.from_records(
            columns.records(frames),
            np.concatenate([b.time_ns[ok] for b, ok in zip(batches, good)]),
            np.concatenate(
                [np.full(int(ok.sum()), b.boot, np.int32) for b, ok in zip(batches, good)]
            ),
        )

    def _no_samples(self) -> str:
        frames_channels = self.scan.channel_ids([layout.FRAMES.topic])
        if not frames_channels:
            return f"{self.path} has no {layout.FRAMES.topic} topic; it is not a tiltlog recording."
        damaged = [d for d in self.scan.damaged_chunks() if _holds(d, frames_channels)]
        if damaged:
            return (
                f"{self.path} is damaged: none of its samples could be read ({len(damaged)} "
                f"chunk{'s' if len(damaged) != 1 else ''} of {layout.FRAMES.topic} failed "
                "their checks)."
            )
        if self.scan.cut is not None:
            return (
                f"{self.path} was cut before its first second of samples was written, so it "
                "holds no samples; it is an unfinished recording (power cut, kill, or a copy "
                "that did not finish)."
            )
        return (
            f"{self.path} holds no samples: nothing was received while it recorded (see "
            "tiltlog info)."
        )

    def load_truth(self) -> TruthColumns | None:
        """The simulator's ground truth, or None for a recording of real hardware."""
        batches = [b for b in self._frame_batches() if b.truth_count]
        decode = base64_bulk.decoder_for(sum(len(b.truth_b64[0]) for b in batches))
        decoded = [b.truth(decode) for b in batches]
        decoded = [d for d in decoded if d is not None]  # (a damaged one: its truth is lost)
        if not decoded:
            return None
        raw = b"".join(frames for frames, _ in decoded)
        times = np.concatenate([t for _, t in decoded])
        ok = _valid_truth(raw, len(times))
        records = columns.records(raw, columns.TRUTH_DTYPE)
        if not ok.all():  # (a copy of every record otherwise, for nothing)
            records, times = records[ok], times[ok]
        return TruthColumns.from_records(records, times)

    def load_markers(self) -> list[Marker]:
        markers = []
        for _log_time, m in self._topic_messages(layout.MARKERS.topic):
            try:
                markers.append(
                    Marker(float(m["device_time_s"]), str(m["label"]), m.get("reference_angle_deg"))
                )
            except (KeyError, TypeError, ValueError):
                self._bad_json[layout.MARKERS.topic] = (
                    self._bad_json.get(layout.MARKERS.topic, 0) + 1
                )
        return markers

    def _topic_messages(self, topic: str, *, count_bad: bool = True):
        """(log_time, JSON object) of one topic in log-time order, from the chunks that pass
        their checks; a message that is not a JSON object is counted (when ``count_bad``) and
        skipped."""
        out = []
        for log_time, data in self._topic_bodies(topic):
            value = _json_object(data)
            if value is not None or not count_bad:
                out.append((log_time, value))
            else:
                self._bad_json[topic] = self._bad_json.get(topic, 0) + 1
        return out

    def _topic_bodies(self, topic: str) -> list[tuple[int, bytes]]:
        """(log_time, message body) of one topic in log-time order, from the chunks that pass
        their checks."""
        ids = self.scan.channel_ids([topic])
        if not ids:
            return []
        out = [(message.log_time, message.data) for message in self.scan.messages(ids)]
        out.sort(key=lambda item: item[0])
        return out

    # ---- what was lost ----
    def sample_losses(self) -> list[SampleLoss]:
        """Samples lost to damage among those read so far (load_samples reads them all)."""
        self._frame_batches(payload=False)
        return list(self._frame_losses)

    def problems(self, *, hint_recover: bool = True) -> list[str]:
        """One sentence per kind of damage found so far, for the user (empty: none)."""
        sentences = []
        frames = self.scan.channel_ids([layout.FRAMES.topic])
        losses = self.sample_losses()
        frame_chunks = [d for d in self.scan.damaged_chunks() if _holds(d, frames)]
        recovered = self._recovered_note()
        if recovered is not None:
            sentences.append(recovered[0])
            if sum(x.count or 0 for x in losses) == recovered[1]:
                losses = []  # the loss that note describes, not new damage
        if losses:
            sentences.append(_loss_sentence(self.path, losses))
        elif frame_chunks or self._bad_json.get(layout.FRAMES.topic):
            sentences.append(
                f"{self.path} is damaged: {len(frame_chunks)} chunk"
                f"{'s' if len(frame_chunks) != 1 else ''} of samples failed their checks and "
                "were skipped (the file is older than the sample counts that would say how "
                "many samples they held); every other sample was read and checked."
            )
        other: dict[str, int] = {}
        for damage in self.scan.damaged_chunks():
            for cid, n in (damage.lost_messages or {}).items():
                if cid not in frames and cid in self.scan.channels:
                    topic = self.scan.channels[cid].topic
                    other[topic] = other.get(topic, 0) + n
        for topic, n in self._bad_json.items():
            if topic != layout.FRAMES.topic:
                other[topic] = other.get(topic, 0) + n
        if other:
            listed = ", ".join(f"{n} on {topic}" for topic, n in sorted(other.items()))
            consequence = (
                "markers set while recording may be missing"
                if layout.MARKERS.topic in other
                else "the samples do not depend on them"
            )
            sentences.append(f"{self.path} also lost messages to damage ({listed}); {consequence}.")
        skipped = [d for d in self.scan.damage if d.kind == "record"]
        if skipped:
            sentences.append(
                f"{self.path} has {len(skipped)} unreadable stretch"
                f"{'es' if len(skipped) != 1 else ''} of bytes, skipped"
                + ("." if losses else "; what they held is not known.")
            )
        metadata = [d for d in self.scan.damage if d.kind == "metadata"]
        if metadata:
            sentences.append(
                f"{self.path} has {len(metadata)} damaged metadata record"
                f"{'s' if len(metadata) != 1 else ''} ({metadata[0].reason}), ignored."
            )
        if self.scan.cut is not None:
            sentences.append(self._cut_sentence(hint_recover))
        short = self._cut_short()
        if short is not None:
            sentences.append(short)
        return sentences

    def _cut_short(self) -> str | None:
        """A recording that was asked for a duration and stopped before it (Ctrl-C, SIGTERM, a
        pulled cable): whole on disk, but shorter than planned, which must be said."""
        stopped_by = self.link_summary.get(layout.LINK_STOPPED_BY)
        requested = self.link_summary.get(layout.LINK_REQUESTED_S)
        if requested is None or stopped_by in (None, "the duration", "the end"):
            return None
        duration = self.link_summary.get("duration_s", "?")
        try:
            duration = f"{float(duration):.1f}"
        except ValueError:
            pass
        return (
            f"{self.path} was stopped by {stopped_by} after {duration} s of the "
            f"{float(requested):g} s asked for: it is shorter than planned."
        )

    def _recovered_note(self) -> tuple[str, int] | None:
        """(sentence, samples lost) for a file written by tiltlog recover."""
        source = self.link_summary.get(layout.LINK_RECOVERED_FROM)
        if source is None:
            return None
        try:
            lost = int(self.link_summary.get(layout.LINK_SAMPLES_LOST, "0"))
        except ValueError:
            lost = -1
        what = self.link_summary.get(layout.LINK_LOST, "")
        if what in ("", "nothing"):
            return None
        return (
            f"{self.path} was recovered by tiltlog recover from {source}, and lacks what that "
            f"file had lost: {what}",
            lost,
        )

    def _cut_sentence(self, hint_recover: bool) -> str:
        ends = ""
        batches = [b for b in self._frame_batches(payload=False) if len(b.time_ns)]
        if batches:
            ends = f" it holds the samples up to {batches[-1].time_ns[-1] / 1e9:.2f} s, and"
        hint = (
            "; `tiltlog recover` writes a complete, indexed copy that every MCAP reader opens"
            if hint_recover
            else ""
        )
        return (
            f"{self.path} was never finished (the recorder was killed, the power was cut, or "
            f"the copy is incomplete):{ends} whatever was recorded after its last complete "
            f"second is not in it{hint}."
        )

    def _metadata_damaged(self) -> bool:
        return any(d.kind == "metadata" for d in self.scan.damage)


# ---- opening ----
def open_recording(path: Path | str) -> Recording:
    """Opens a recording and reads its summary and metadata (not its samples)."""
    path = Path(path)
    try:
        if not mcap_scan.looks_like_mcap(path):
            raise RecordingError(
                f"{path} is not an MCAP file (it does not start with the MCAP magic)."
            )
        scan = mcap_scan.scan(path)
    except FileNotFoundError as err:
        raise RecordingError(f"{path} does not exist.") from err
    except IsADirectoryError as err:
        raise RecordingError(f"{path} is a folder, not an MCAP recording.") from err
    except PermissionError as err:
        raise RecordingError(f"{path} cannot be read: permission denied.") from err
    metadata = [(m.name, m.metadata) for m in scan.metadata]
    latest = dict(metadata)
    devices = tuple(_device_record(m) for name, m in metadata if name == layout.META_DEVICE)
    starts = [c.start_ns for c in scan.chunks]
    ends = [c.end_ns for c in scan.chunks]
    return Recording(
        path=path,
        device=devices[-1].device if devices else None,
        device_records=devices,
        metadata_records=tuple(metadata),
        session=latest.get(layout.META_SESSION, {}),
        link_summary=latest.get(layout.META_LINK_SUMMARY, {}),
        start_ns=min(starts) if starts else 0,
        end_ns=max(ends) if ends else 0,
        recovered=not scan.complete,
        scan=scan,
    )


def _device_record(meta: dict[str, str]) -> DeviceRecord:
    def optional_int(key: str) -> int | None:
        if key not in meta:
            return None  # written before the recorder stored it
        try:
            return int(meta[key])
        except ValueError as err:
            raise RecordingError(
                f"The recording's device metadata has a damaged {key!r} ({meta[key]!r}); the "
                "file is corrupt."
            ) from err

    return DeviceRecord(
        DeviceInfo.from_metadata(meta),
        optional_int(layout.DEVICE_BOOT),
        optional_int(layout.DEVICE_AFTER_NS),
    )


# ---- frame batches ----
def _json_object(data: bytes) -> dict | None:
    """The JSON object of a message body; None when it is not one."""
    try:
        value = json.loads(data)
    except ValueError:  # (UnicodeDecodeError too): possible only where a chunk has no CRC
        return None
    return value if isinstance(value, dict) else None


# A FrameBatch body as frame_batch_message writes it: these literals around its eight values
# (json.dumps of its dict, keys in order, no spaces), and what each value may be.
_WRITTEN = (b'{"boot":', b',"first_sample":', b',"sample_count":', b',"sample_frames":"',
            b'","sample_device_time_ns":"', b'","truth_count":', b',"truth_frames":"',
            b'","truth_device_time_ns":"', b'"}')  # fmt: skip
_JSON_INT = re.compile(rb"-?(?:0|[1-9][0-9]*)")
_NOT_WRITTEN = object()  # (not in the written form: read as JSON)


def _written_frame_batch(log_time: int, data: bytes, strict: base64_bulk.Strict):
    """A FrameBatch body in the form the recorder writes, read without a JSON parser (which
    takes a quarter of a millisecond a batch, the time of all the rest of it): the values
    between the form's literals, each string strictly base64 (`strict`: nothing but the
    alphabet and its padding), so that it is what JSON would read there. The batch
    _frame_batch would make of its JSON, or None where that makes none; _NOT_WRITTEN for a
    body in any other form (JSON then reads it)."""
    values = _written_values(data)
    if values is None:
        return _NOT_WRITTEN
    boot, first, count, *texts = values
    truth_count = texts.pop(2)
    ints = [boot, count, truth_count] + ([] if first == b"null" else [first])
    if not all(_JSON_INT.fullmatch(v) for v in ints):
        return _NOT_WRITTEN
    decoded = [strict(text) for text in texts]
    if any(d is None for d in decoded):
        return _NOT_WRITTEN
    frames, times, *truth = decoded
    first_sample = None if first == b"null" else int(first)
    return _shaped_batch(log_time, int(boot), first_sample, int(count), frames, times,
                         int(truth_count), ("", ""), tuple(truth))  # fmt: skip


def _written_values(data: bytes) -> list[bytes] | None:
    """The raw text of the eight values between _WRITTEN's literals, or None."""
    if not data.startswith(_WRITTEN[0]):
        return None
    values, pos = [], len(_WRITTEN[0])
    for literal in _WRITTEN[1:]:
        # an integer ends at the comma, a string at the quote, that begins the next literal
        end = data.find(literal[:1], pos)
        if end < 0 or not data.startswith(literal, end):
            return None
        values.append(data[pos:end])
        pos = end + len(literal)
    return values if pos == len(data) else None


def _frame_batch(log_time: int, msg: dict | None, decode: Decode) -> _FrameBatch | None:
    """A FrameBatch message decoded (base64 by `decode`, binascii's or the same in bulk) and
    checked for shape; None when it is not one."""
    if msg is None:  # not a JSON object
        return None
    try:
        count = msg["sample_count"]
        truth_count = msg["truth_count"]
        first = msg.get("first_sample")
        boot = msg["boot"]
        if not all(isinstance(v, int) for v in (count, truth_count, boot)):
            return None
        if first is not None and not isinstance(first, int):  # (its sign: _shaped_batch)
            return None
        frames = decode(msg["sample_frames"])
        times = decode(msg["sample_device_time_ns"])
        truth = (msg["truth_frames"], msg["truth_device_time_ns"])
        if not all(isinstance(text, str) for text in truth):
            return None
    except (KeyError, TypeError, binascii.Error, ValueError):
        # (not validating the alphabet: a stray character changes the length or a frame's
        # CRC-32, both checked below and in _valid_frames, at a fifth of the cost)
        return None
    return _shaped_batch(log_time, boot, first, count, frames, times, truth_count, truth)


def _shaped_batch(log_time, boot, first, count, frames, times, truth_count, truth_b64,
                  truth_decoded=None) -> _FrameBatch | None:  # fmt: skip
    """The batch of these values, or None when their sizes do not fit their counts."""
    if first is not None and first < 0:
        return None
    if (
        min(count, truth_count) < 0
        or len(frames) != count * bp.SAMPLE_FRAME_SIZE
        or len(times) != count * 8
    ):
        return None
    return _FrameBatch(log_time, boot, first, count, frames, np.frombuffer(times, "<i8"),
                       truth_count, truth_b64, truth_decoded=truth_decoded)  # fmt: skip


@cache
def _valid_run_crc(frame_size: int, count: int, template: bytes) -> int:
    """zlib.crc32 of `count` valid frames back to back (see _all_valid)."""
    return zlib.crc32(template * count)


def _all_valid(buf: bytes, frame_size: int, count: int, template: bytes) -> bool:
    """Whether every frame of buf (sync included) passes its CRC-32, in one zlib.crc32 call.

    CRC-32 is affine: the CRC of two blocks back to back depends only on each block's CRC and
    the second one's length (zlib's crc32_combine). Every valid frame (the sync, then a
    message followed by its own CRC) has the same CRC, so any run of `count` valid frames has
    the CRC of `count` copies of one valid frame. A damaged frame changes that value (as any
    CRC-32 check would miss it: with probability 2^-32), and then the frames are checked one by
    one. The same test as columns.validate, at the speed of one crc32 over the buffer.
    """
    return zlib.crc32(buf) == _valid_run_crc(frame_size, count, template)


def _template(frame_type: int, payload_size: int) -> bytes:
    frame = bytearray(bp.SYNC + bytes((payload_size, frame_type)) + bytes(2 + payload_size + 4))
    crc = zlib.crc32(bytes(frame[2 : 2 + 4 + payload_size]))
    frame[-4:] = crc.to_bytes(4, "little")
    return bytes(frame)


_SAMPLE_TEMPLATE = _template(bp.SAMPLE, bp.SAMPLE_SIZE)
_TRUTH_TEMPLATE = _template(bp.TRUTH, bp.TRUTH_SIZE)


def _valid_frames(batch: _FrameBatch) -> np.ndarray:
    """Per SAMPLE frame of the batch: True when it is a whole valid frame."""
    if _all_valid(batch.frames, bp.SAMPLE_FRAME_SIZE, batch.count, _SAMPLE_TEMPLATE):
        return np.ones(batch.count, bool)
    return columns.validate(batch.frames)


def _valid_truth(raw: bytes, count: int) -> np.ndarray:
    if _all_valid(raw, columns.TRUTH_FRAME_SIZE, count, _TRUTH_TEMPLATE):
        return np.ones(count, bool)
    records = columns.records(raw, columns.TRUTH_DTYPE)
    head = records["len"] == bp.TRUTH_SIZE
    head &= records["type"] == bp.TRUTH
    head &= np.frombuffer(records["sync"].tobytes(), "S2") == bp.SYNC
    return head & columns.check_crc(raw, columns.TRUTH_FRAME_SIZE)


# ---- counting what was lost ----
def _losses(batches: list[_FrameBatch], stored_total: int | None) -> list[SampleLoss]:
    """Samples missing between the batches that survive: each batch says how many samples the
    recorder had stored before it (first_sample), so a gap is counted exactly."""
    counted = [b for b in batches if b.first_sample is not None]
    if not counted:
        return []
    counted.sort(key=lambda b: b.first_sample)
    losses = []
    expected, after = 0, None
    for b in counted:
        if b.first_sample > expected:
            before = float(b.time_ns[0]) / 1e9 if len(b.time_ns) else None
            losses.append(SampleLoss(b.first_sample - expected, after, before, "damaged chunk"))
        expected = max(expected, b.first_sample + b.count)
        if len(b.time_ns):
            after = float(b.time_ns[-1]) / 1e9
    if stored_total is not None and stored_total > expected:
        losses.append(SampleLoss(stored_total - expected, after, None, "damaged chunk"))
    return losses


def _crc_loss(batch: _FrameBatch, ok: np.ndarray) -> SampleLoss:
    bad = np.flatnonzero(~ok)
    times = batch.time_ns
    after = float(times[bad[0] - 1]) / 1e9 if bad[0] > 0 else None
    before = float(times[bad[-1] + 1]) / 1e9 if bad[-1] + 1 < len(times) else None
    return SampleLoss(len(bad), after, before, "failed CRC-32")


def _holds(damage: mcap_scan.Damage, channel_ids: set[int]) -> bool:
    chunk = damage.chunk
    if chunk is None or chunk.channels is None:
        return True  # not known: it may have
    return bool(channel_ids & chunk.channels)


def _loss_sentence(path: Path, losses: list[SampleLoss]) -> str:
    known = [x.count for x in losses if x.count is not None]
    total = sum(known)
    spans = []
    for x in losses[:3]:
        a = "the start" if x.after_s is None else f"{x.after_s:.3f} s"
        b = "the end" if x.before_s is None else f"{x.before_s:.3f} s"
        spans.append(f"between {a} and {b}")
    more = f" and {len(losses) - 3} more stretches" if len(losses) > 3 else ""
    return (
        f"{path} is damaged: {total} sample{'s' if total != 1 else ''} "
        f"({', '.join(spans)}{more}) could not be read and are left out; every other sample "
        "was read and checked."
    )
