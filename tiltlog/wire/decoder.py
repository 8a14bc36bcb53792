"""Incremental decoder of the board's byte stream: frames, REPL text, counters, device time.

Feed it whatever the port returned; each ``feed()`` returns a ``Batch``:

* ``batch.samples`` — every valid SAMPLE frame of the chunk as numpy columns (``Samples``:
  seq, t_us, raw counts, the board's angle, unwrapped ``device_time_ns``, ``boot`` index),
  decoded in bulk (tiltlog.wire.columns), never one Python object per sample, and
  ``batch.frames``, those frames' bytes;
* ``batch.events`` — the rest but TRUTH frames, in stream order, as ``(index, record)`` pairs:
  ``index`` is the number of this batch's samples that came before the record. Records are
  ``Hello``, ``Status``, ``Ack``, ``Error``, ``Log``, ``TextLine``, ``Reset`` and ``Frame``
  (a CRC-valid frame of unknown type or with a payload too short for its type), all in
  tiltlog.wire.records;
* ``batch.truths`` — the TRUTH frames (a simulated board's, one per sample) as columns
  (``Truths``), each placed in the stream by the samples and the events before it;
  ``batch.in_order()`` gives them back as ``Truth`` records among the events;
* ``batch.stats`` — a ``LinkStats`` snapshot of the running counters.

A recorder's loop::

    dec = StreamDecoder()
    while running:
        batch = dec.feed(port.read(port.in_waiting or 1), now_ns=time.monotonic_ns())
        s = batch.samples                       # s.device_time_ns, s.raw[:, 0], s.boot ...
        write_samples(s)                        # whole columns at once
        for index, rec in batch.events:         # index: samples of this batch before rec
            if isinstance(rec, TextLine):
                write_log(rec.text)
            elif isinstance(rec, Reset):
                note_reset(rec.boot, host_ns=time.monotonic_ns())
    final = dec.finish()                        # then handle it like any batch

Framing (docs/protocol.md): find ``A5 5A`` with ``bytes.find``, wait for the whole frame
(at most bp.MAX_FRAME bytes, so a corrupt LEN can never make us buffer more), check the CRC.
On a CRC failure the search restarts at the byte after the rejected ``A5``, so a valid frame
that begins inside a corrupt one is never skipped. Runs of SAMPLE frames, and runs of SAMPLE
frames each followed by its TRUTH frame (a simulated board), take a fast path: header bytes
checked with strided slices, one crc32 per frame, frames copied out in one slice.

Text: bytes outside valid frames are split at ``\n`` (a trailing ``\r`` dropped). A partial
line is ended by a valid frame, by a gap of ``line_timeout_ns`` between the ``now_ns`` of two
calls (pass ``now_ns`` to get this; ``poll()`` when the port had nothing), by reaching
``max_line`` bytes, and by ``finish()``. A line is kept as a ``TextLine`` if it is valid
UTF-8 without control bytes other than BS, TAB, CR, ESC and Ctrl-D (raw REPL); otherwise its
bytes are counted as discarded garbage. A line that shares bytes with a corrupt frame is
therefore usually discarded whole.

Sequence: every frame but TRUTH advances the board's u16 seq; a jump counts one gap and
``(seq - expected) mod 65536`` frames lost.

Boots and device time (tiltlog.wire.clock): a board reset shows as a HELLO with seq 0 (unless
that seq was exactly the one expected: a HELLO answering CMD_GET_INFO at the wrap), or, when
that HELLO was lost, as a SAMPLE/STATUS whose seq is below ``RESTART_SEQ_WINDOW`` while the
device clock stepped backwards (ticks_diff < 0); the frames of the new boot before it
(0 .. seq-1) count as lost. Each reset emits a ``Reset`` event, bumps ``boot`` and restarts
the clock unwrap; the unwrapped ``device_time_ns`` keeps increasing across boots (the new boot
starts after the previous boot's last time by its own first t_us), so a recording can use
``device_time_ns`` as one monotonic axis and ``boot`` to tell stretches apart; to map onto
wall-clock time, pair ``Reset`` events with the host time of the batch they came in. The
first HELLO of a decoder that has seen no frame yet starts boot 0 and is not a reset. Not
detectable: a reset whose HELLO was lost and whose clock happens to look forward (the old
boot ran close to a ticks wrap); it shows as a sequence gap.

``feed()`` never raises on any input. ``finish()`` ends the stream: bytes still waiting to
complete a frame are re-examined as if no more will come.
"""

from __future__ import annotations

import re
import struct
from binascii import crc32
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from tiltlog.firmware import binary_protocol as bp
from tiltlog.wire import columns
from tiltlog.wire.clock import DeviceClock
from tiltlog.wire.columns import Samples
from tiltlog.wire.records import (
    NO_TRUTHS,
    Ack,
    Batch,
    Error,
    Frame,
    Hello,
    LinkStats,
    Log,
    Record,
    Reset,
    Status,
    TextLine,
    Truth,
    Truths,
)

RESTART_SEQ_WINDOW = 1024  # a sequence "restarted near 0" after a reset whose HELLO was lost
DEFAULT_MAX_LINE = 1024  # bytes; a longer run without \n is cut into lines of this size
DEFAULT_LINE_TIMEOUT_NS = 500_000_000  # a partial line older than this is flushed

_SYNC = bp.SYNC
_SAMPLE_HEAD = columns.SAMPLE_HEAD
_RESIDUE = columns.CRC_RESIDUE
_SFS = bp.SAMPLE_FRAME_SIZE
_SEQ_MOD = bp.SEQ_MODULO
# Fast path block sizes, in SAMPLE frames: headers are checked _HEAD_BLOCK at a time (C-level
# slices, cheap), CRCs _CRC_BLOCK at a time (so few are computed past a corrupt frame).
_HEAD_BLOCK = 512
_CRC_BLOCK = 24
# A SAMPLE frame followed by a TRUTH frame: what a simulated board sends for every sample.
_TFS = columns.TRUTH_FRAME_SIZE
_PAIR = _SFS + _TFS
_PAIR_HEAD = (
    _SAMPLE_HEAD + bytes(_SFS - len(_SAMPLE_HEAD)) + bp.SYNC + bytes((bp.TRUTH_SIZE, bp.TRUTH))
)
_PAIR_HEAD_AT = (0, 1, 2, 3, _SFS, _SFS + 1, _SFS + 2, _SFS + 3)
_TRUTH_HEAD = _PAIR_HEAD[_SFS:]
_TRUTH_RUN = -1  # a scratch record: the TRUTH frames of a run of pairs (see _scan)
# Bytes that never occur in REPL text (BS, TAB, CR, ESC and Ctrl-D do; \n is the separator).
_NOT_TEXT = re.compile(rb"[\x00-\x03\x05-\x07\x0a-\x0c\x0e-\x1a\x1c-\x1f\x7f]")


# ---------------------------------------------------------------------------- decoder


@dataclass
class _Counters:
    bytes_received: int = 0
    bytes_frames: int = 0
    bytes_text: int = 0
    bytes_discarded: int = 0
    crc_errors: int = 0
    frames_truncated: int = 0
    frames_malformed: int = 0
    text_lines: int = 0
    lines_discarded: int = 0
    sequence_gaps: int = 0
    frames_lost: int = 0
    resets: int = 0
    by_type: dict[int, int] = field(default_factory=dict)


class StreamDecoder:
    """Bytes in, in any chunking; ``Batch`` of samples, records and counters out."""

    def __init__(
        self,
        *,
        ticks_period: int = bp.TICKS_PERIOD_RP2040,
        max_line: int = DEFAULT_MAX_LINE,
        line_timeout_ns: int = DEFAULT_LINE_TIMEOUT_NS,
    ) -> None:
        self._max_line = max(1, int(max_line))
        self._line_timeout_ns = line_timeout_ns
        self._pending = b""  # from the first byte that may still begin a frame
        self._line = bytearray()  # non-frame bytes since the last line end
        self._last_data_ns: int | None = None
        self._c = _Counters()
        self._clock = DeviceClock(ticks_period)
        self._expected: int | None = None  # next seq; None before the first frame of a boot
        self._seen_frame = False
        self.hello: MappingProxyType | None = None  # the latest HELLO's fields
        # per-batch scratch, filled by the scan and consumed by _batch()
        self._out = bytearray()  # validated SAMPLE frames
        self._raw: list[tuple] = []  # (sample index, type or None, seq, payload or text)

    # -- public ---------------------------------------------------------------

    def feed(self, data: bytes | bytearray | memoryview, now_ns: int | None = None) -> Batch:
        """Decode a chunk. now_ns (host monotonic ns, optional) enables the line timeout."""
        if not isinstance(data, (bytes, bytearray)):
            data = bytes(data)
        if now_ns is not None:
            last = self._last_data_ns
            if self._line and last is not None and now_ns - last >= self._line_timeout_ns:
                self._end_line(terminated=False)
            if data:
                self._last_data_ns = now_ns
        if data:
            self._c.bytes_received += len(data)
            self._scan(self._pending + data if self._pending else data, final=False)
        return self._batch()

    def poll(self, now_ns: int) -> Batch:
        """No bytes arrived by now_ns: flush a partial line that has waited too long."""
        return self.feed(b"", now_ns)

    def finish(self) -> Batch:
        """End of stream: examine held-back bytes as if nothing more will come."""
        if self._pending:
            self._scan(self._pending, final=True)
        if self._line:
            self._end_line(terminated=False)
        return self._batch()

    @property
    def stats(self) -> LinkStats:
        c = self._c
        return LinkStats(
            bytes_received=c.bytes_received,
            bytes_frames=c.bytes_frames,
            bytes_text=c.bytes_text,
            bytes_discarded=c.bytes_discarded,
            bytes_pending=len(self._pending) + len(self._line),
            frames_ok=sum(c.by_type.values()),
            frames_by_type=MappingProxyType(dict(c.by_type)),
            crc_errors=c.crc_errors,
            frames_truncated=c.frames_truncated,
            frames_malformed=c.frames_malformed,
            text_lines=c.text_lines,
            lines_discarded=c.lines_discarded,
            sequence_gaps=c.sequence_gaps,
            frames_lost=c.frames_lost,
            resets=c.resets,
            boot=self._clock.boot,
            ticks_period=self._clock.period,
        )

    @property
    def buffered_bytes(self) -> int:
        """Bytes held between feeds (bounded by bp.MAX_FRAME - 1 + max_line)."""
        return len(self._pending) + len(self._line)

    # -- framing (the hot path) ----------------------------------------------

    def _scan(self, buf: bytes | bytearray, final: bool) -> None:
        mv = memoryview(buf)
        n = len(buf)
        find = buf.find
        out = self._out
        c = self._c
        pos = 0  # where to look for the next sync
        mark = 0  # first byte not yet given to a frame or to the text
        wait = -1  # start of a candidate frame still incomplete
        while True:
            p = find(_SYNC, pos)
            if p < 0:
                break
            if buf.startswith(_SAMPLE_HEAD, p) and buf.startswith(_TRUTH_HEAD, p + _SFS):
                # Fastest path: SAMPLE, TRUTH, SAMPLE, TRUTH… each whole and valid. The
                # samples join the others; the truths are kept as one scratch record, placed
                # by the samples before them.
                q = _pair_run(buf, mv, p, n)
                if q > p:
                    self._text_before_frame(mv, mark, p)
                    pairs = np.frombuffer(buf, np.uint8, q - p, p).reshape(-1, _PAIR)
                    self._raw.append((len(out) // _SFS, _TRUTH_RUN, 0, pairs[:, _SFS:].tobytes()))
                    out += pairs[:, :_SFS].tobytes()
                    c.bytes_frames += q - p
                    pos = mark = q
                    continue
            if buf.startswith(_SAMPLE_HEAD, p):
                # Fast path: a run of whole SAMPLE frames. The length of the run of SAMPLE
                # headers comes from C-level strided slices; then one crc32 per frame.
                q, bad = _sample_run(buf, mv, p, n)
                if q > p:
                    self._text_before_frame(mv, mark, p)
                    out += mv[p:q]
                    c.bytes_frames += q - p
                    pos = mark = q
                if bad:  # the frame at q has a SAMPLE header, is whole, and failed its CRC
                    c.crc_errors += 1
                    pos = q + 1
                    continue
                if q > p:
                    continue
            length = bp.OVERHEAD + buf[p + 2] if p + 3 <= n else bp.MAX_FRAME + 1
            if p + length > n:  # the candidate is not whole yet
                if not final:
                    wait = p
                    break
                c.frames_truncated += 1
                pos = p + 1
                continue
            if crc32(mv[p + 2 : p + length]) != _RESIDUE:
                c.crc_errors += 1
                pos = p + 1
                continue
            self._text_before_frame(mv, mark, p)
            ftype = buf[p + 3]
            if ftype == bp.SAMPLE and length == _SFS:  # (the fast path takes these first)
                out += mv[p : p + length]
            else:
                seq = buf[p + 4] | buf[p + 5] << 8
                payload = bytes(mv[p + bp.HEADER_SIZE : p + length - bp.CRC_SIZE])
                self._raw.append((len(out) // _SFS, ftype, seq, payload))
            c.bytes_frames += length
            pos = mark = p + length
        if wait < 0:
            # No candidate left open; a last lone A5 may still be the first half of a sync.
            wait = n - 1 if not final and n > mark and buf[n - 1] == bp.SYNC0 else n
        if mark < wait:
            self._text(mv[mark:wait])
        self._pending = bytes(mv[wait:])
        mv.release()

    # -- text ----------------------------------------------------------------

    def _text_before_frame(self, mv: memoryview, mark: int, p: int) -> None:
        """The bytes from mark up to a valid frame at p are text; the frame ends any line."""
        if mark < p:
            self._text(mv[mark:p])
        if self._line:
            self._end_line(terminated=False)

    def _text(self, seg: memoryview) -> None:
        """Non-frame bytes, in stream order: split into lines of at most max_line bytes."""
        data = bytes(seg)
        line = self._line
        most = self._max_line
        start = 0
        while True:
            i = data.find(b"\n", start)
            end = len(data) if i < 0 else i
            while end - start > most - len(line):
                take = most - len(line)
                line += data[start : start + take]
                start += take
                self._end_line(terminated=False)
            line += data[start:end]
            if i < 0:
                return
            start = i + 1
            self._end_line(terminated=True)

    def _end_line(self, terminated: bool) -> None:
        line = self._line
        c = self._c
        size = len(line) + terminated
        body = line[:-1] if line.endswith(b"\r") else line
        text = None
        if not _NOT_TEXT.search(body):
            try:
                text = body.decode("utf-8")
            except UnicodeDecodeError:
                text = None
        if text is None:
            c.bytes_discarded += size
            c.lines_discarded += 1
        else:
            c.bytes_text += size
            c.text_lines += 1
            self._raw.append((len(self._out) // _SFS, None, 0, text))
        line.clear()

    # -- records, sequence and clock (once per batch) -----------------------

    def _batch(self) -> Batch:
        frames = bytes(self._out)
        self._out.clear()
        raw_events, self._raw = self._raw, []
        rec = columns.records(frames)
        n = len(rec)
        seq = np.ascontiguousarray(rec["seq"], dtype=np.uint16)  # contiguous: faster to scan
        t = rec["t_us"].astype(np.int64)
        time_ns = np.empty(n, dtype=np.int64)
        boot = np.empty(n, dtype=np.int32)
        events: list[tuple[int, Record]] = []
        truths: list[Truths] = []
        done = 0
        for index, ftype, fseq, payload in raw_events:
            if index > done:
                self._clocked(seq, t, done, index, time_ns, boot, events)
                done = index
            if ftype is None:
                events.append((index, TextLine(payload)))
            elif ftype == _TRUTH_RUN:
                end = index + len(payload) // _TFS
                truths.append(self._truth_run(payload, seq, t, index, end, time_ns, boot, events))
                done = end
            else:
                self._c.by_type[ftype] = self._c.by_type.get(ftype, 0) + 1
                record = self._record(index, ftype, fseq, payload, events)
                if isinstance(record, Truth):
                    truths.append(Truths.from_record(record, index, len(events)))
                else:
                    events.append((index, record))
        if n > done:
            self._clocked(seq, t, done, n, time_ns, boot, events)
        if n:
            self._c.by_type[bp.SAMPLE] = self._c.by_type.get(bp.SAMPLE, 0) + n
        samples = Samples.from_records(rec, time_ns, boot)
        found = Truths.concatenate(truths) if truths else NO_TRUTHS
        return Batch(samples, frames, tuple(events), self.stats, found)

    def _truth_run(self, frames, seq, t, a, b, time_ns, boot, events) -> Truths:
        """The TRUTH frames of the pairs a..b (samples a..b-1 of the batch, each followed by its
        truth): the samples are clocked, then each truth is what _record makes of it, in bulk.
        Its device time is its sample's, moved by the short-way ticks difference (DeviceClock
        .peek, with that sample the last clocked frame); its event place counts the resets the
        clock found before it."""
        before = len(events)
        self._clocked(seq, t, a, b, time_ns, boot, events)
        rec = columns.records(frames, columns.TRUTH_DTYPE)
        period = self._clock.period
        delta = (rec["t_us"].astype(np.int64) - t[a:b]) % period
        delta[delta > period // 2] -= period
        resets = [i for i, _ in events[before:]]
        self._c.by_type[bp.TRUTH] = self._c.by_type.get(bp.TRUTH, 0) + (b - a)
        return Truths.of(
            np.arange(a + 1, b + 1),
            before + np.searchsorted(np.array(resets, dtype=np.int64), np.arange(a + 1, b + 1)),
            rec["seq"],
            rec["t_us"],
            time_ns[a:b] + delta * 1_000,
            boot[a:b],
            rec["angle_deg"],
            rec["rate_dps"],
        )

    def _record(self, index: int, ftype: int, seq: int, payload: bytes, events: list) -> Record:
        size = len(payload)
        if ftype == bp.TRUTH and size >= bp.TRUTH_SIZE:
            t_us, angle, rate = struct.unpack_from(bp.TRUTH_FMT, payload)
            return Truth(seq, t_us, self._clock.peek(t_us), self._clock.boot, angle, rate)
        if ftype == bp.STATUS and size >= bp.STATUS_SIZE:
            values = struct.unpack_from(bp.STATUS_FMT, payload)
            time_ns = np.empty(1, dtype=np.int64)
            boot = np.empty(1, dtype=np.int32)
            one = np.array([seq], dtype=np.uint16)
            self._clocked(
                one, np.array([values[0]], dtype=np.int64), 0, 1, time_ns, boot, events, index
            )
            return Status(seq, values[0], int(time_ns[0]), int(boot[0]), *values[1:])
        if ftype == bp.HELLO and size >= bp.HELLO_SIZE:
            info = bp.unpack_hello(payload)
            if seq == 0 and self._seen_frame and self._expected != 0:
                self._new_boot("hello", seq, index, events)
            self._seq_step(seq)
            self._clock.set_period(info["ticks_period"])
            self.hello = MappingProxyType(info)
            return Hello(seq, self.hello)
        if ftype == bp.TRUTH:  # too short: not in the sequence either
            self._c.frames_malformed += 1
            return Frame(ftype, seq, payload)
        self._seq_step(seq)
        if ftype == bp.ACK and size >= bp.ACK_SIZE:
            return Ack(seq, *struct.unpack_from(bp.ACK_FMT, payload))
        if ftype == bp.ERROR and size >= bp.ERROR_SIZE:
            cmd, cmd_seq, code = struct.unpack_from(bp.ERROR_FMT, payload)
            return Error(seq, cmd, cmd_seq, code, bp.unpack_text(payload, bp.ERROR_SIZE))
        if ftype == bp.LOG and size >= 1:
            return Log(seq, payload[0], bp.unpack_text(payload, 1))
        if ftype in bp.FRAME_NAMES:
            self._c.frames_malformed += 1
        return Frame(ftype, seq, payload)

    def _new_boot(self, reason: str, seq: int, index: int, events: list) -> None:
        self._clock.new_boot()
        self._c.resets += 1
        self._expected = None
        events.append((index, Reset(self._clock.boot, reason, seq)))

    def _seq_step(self, seq: int) -> None:
        expected = self._expected
        if expected is not None and seq != expected:
            self._c.sequence_gaps += 1
            self._c.frames_lost += (seq - expected) % _SEQ_MOD
        self._expected = (seq + 1) % _SEQ_MOD
        self._seen_frame = True

    def _clocked(self, seq, t, a, b, time_ns, boot, events, index0=None) -> None:
        """Sequence and clock of the clocked frames seq[a:b], t[a:b] (SAMPLE or STATUS).

        seq is uint16 (so np.diff wraps like the counter), t int64. Vectorised; split where a
        reset without HELLO shows (seq restarted near 0 while the device clock stepped
        backwards). index0 is the event index for a single STATUS.
        """
        clock = self._clock
        c = self._c
        while a < b:
            s = seq[a:b]
            r = b - a
            if (clock.last_t is not None or r > 1) and int(s.min()) < RESTART_SEQ_WINDOW:
                restart = clock.is_backwards(t[a:b]) & (s < RESTART_SEQ_WINDOW)
                if restart.any():
                    r = int(np.argmax(restart))
            first = int(s[0])
            if r == 0:
                # The first frame of a new boot whose HELLO was lost: frames 0 .. seq-1 of
                # that boot are gone, not the distance from the old boot's sequence.
                gap = self._expected is not None and first != self._expected
                self._new_boot("clock", first, a if index0 is None else index0, events)
                if gap and first:
                    c.sequence_gaps += 1
                    c.frames_lost += first
                self._expected = first
                continue
            end = a + r
            if self._expected is not None and first != self._expected:
                c.sequence_gaps += 1
                c.frames_lost += (first - self._expected) % _SEQ_MOD
            if r > 1:
                step = s[1:r] - s[: r - 1]  # uint16: 65535 -> 0 is a step of 1
                jumps = step != 1
                if jumps.any():
                    lost = step[jumps] - np.uint16(1)
                    c.sequence_gaps += len(lost)
                    c.frames_lost += int(lost.sum(dtype=np.int64))
            self._expected = (int(s[r - 1]) + 1) % _SEQ_MOD
            self._seen_frame = True
            time_ns[a:end] = clock.steps(t[a:end])
            boot[a:end] = clock.boot
            a = end

    def __repr__(self) -> str:
        s = self.stats
        return (
            f"StreamDecoder(frames_ok={s.frames_ok}, crc_errors={s.crc_errors}, "
            f"boot={s.boot}, buffered={self.buffered_bytes})"
        )


def _sample_run(buf: bytes | bytearray, mv: memoryview, p: int, n: int) -> tuple[int, bool]:
    """End of the run of valid SAMPLE frames from p, and whether the frame there failed its CRC.

    buf[p] starts a SAMPLE header. Strided slices pick the four header bytes of every whole
    32-byte slot (up to _HEAD_BLOCK of them), lstrip() counts how many in a row are right;
    then list comprehensions check their CRCs, _CRC_BLOCK at a time so that few CRCs are
    computed past a corrupt frame (crc32 of LEN..CRC equals the residue when the CRC matches).
    """
    k = min((n - p) // _SFS, _HEAD_BLOCK)
    end = p + k * _SFS
    for offset in range(4):
        column = buf[p + offset : end : _SFS]
        k = min(k, len(column) - len(column.lstrip(_SAMPLE_HEAD[offset : offset + 1])))
    end = p + k * _SFS
    q = p
    while q < end:
        stop = min(q + _CRC_BLOCK * _SFS, end)
        residues = [crc32(mv[o : o + _SFS - 2]) for o in range(q + 2, stop, _SFS)]
        if residues.count(_RESIDUE) != len(residues):
            for i, residue in enumerate(residues):
                if residue != _RESIDUE:
                    return q + i * _SFS, True
        q = stop
    return end, False


def _pair_run(buf: bytes | bytearray, mv: memoryview, p: int, n: int) -> int:
    """End of the run of valid SAMPLE + TRUTH pairs from p (p itself if the first is not one).

    As _sample_run, with a stride of one pair: the eight header bytes of both frames checked
    with strided slices, then two crc32 per pair. A pair that fails ends the run; the frames
    there are left to the other paths, which count the damage.
    """
    k = min((n - p) // _PAIR, _HEAD_BLOCK)
    end = p + k * _PAIR
    for offset in _PAIR_HEAD_AT:
        column = buf[p + offset : end : _PAIR]
        k = min(k, len(column) - len(column.lstrip(_PAIR_HEAD[offset : offset + 1])))
    end = p + k * _PAIR
    q = p
    while q < end:
        stop = min(q + _CRC_BLOCK * _PAIR, end)
        samples = [crc32(mv[o : o + _SFS - 2]) for o in range(q + 2, stop, _PAIR)]
        truths = [crc32(mv[o : o + _TFS - 2]) for o in range(q + _SFS + 2, stop, _PAIR)]
        if samples.count(_RESIDUE) + truths.count(_RESIDUE) != 2 * len(samples):
            for i, pair in enumerate(zip(samples, truths)):
                if pair != (_RESIDUE, _RESIDUE):
                    return q + i * _PAIR
        q = stop
    return end


def decode_all(data: bytes | bytearray | memoryview) -> Batch:
    """Decode a whole capture at once (feed + finish), e.g. for tests and tools."""
    dec = StreamDecoder()
    first = dec.feed(data)
    last = dec.finish()
    return merge_batches([first, last])


def merge_batches(batches: list[Batch]) -> Batch:
    """One batch from consecutive batches of one decoder (event indices shifted)."""
    events: list[tuple[int, Any]] = []
    offset = 0
    index_offsets, event_offsets = [], []
    for batch in batches:
        index_offsets.append(offset)
        event_offsets.append(len(events))
        events.extend((index + offset, rec) for index, rec in batch.events)
        offset += len(batch.samples)
    samples = Samples.concatenate([b.samples for b in batches])
    frames = b"".join(b.frames for b in batches)
    truths = Truths.concatenate([b.truths for b in batches], index_offsets, event_offsets)
    return Batch(samples, frames, tuple(events), batches[-1].stats, truths)
