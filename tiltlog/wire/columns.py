"""SAMPLE and TRUTH frames as numpy columns, decoded and encoded in bulk.

Both frame types have a fixed size, so a buffer of back-to-back frames of one type is an array
of records: ``np.frombuffer`` views it without a Python loop per frame. The record layouts are
derived from the protocol's own struct formats (firmware/binary_protocol.py), so they cannot
drift from the frames the board sends.

What is validated where:

* ``check_structure`` (vectorised): sync marker, LEN == bp.SAMPLE_SIZE and TYPE == bp.SAMPLE
  of every record. It cannot see a payload bit flip.
* ``check_crc`` (one ``binascii.crc32`` call per frame; CRC-32 has no vectorised form in
  numpy or binascii): the checksum of every record.
* ``records`` and ``Samples.from_records`` validate nothing: they are meant for frames the
  incremental decoder (tiltlog.wire.decoder) has already accepted, or that ``validate`` approved.
"""

from __future__ import annotations

import re
import struct
from binascii import crc32
from dataclasses import dataclass

import numpy as np

from tiltlog.firmware import binary_protocol as bp

# struct format codes the protocol uses, as numpy types (the byte order is the format's).
_NUMPY_CODES = {"B": "u1", "b": "i1", "H": "u2", "h": "i2", "I": "u4", "i": "i4", "f": "f4"}


def _struct_fields(fmt: str, names: tuple[str, ...], **overrides) -> list[tuple]:
    """numpy record fields for a struct format: one per field, named in order; ``overrides``
    gives the numpy type of a field whose struct code is plain bytes (``14s``)."""
    order = fmt[0]
    fields = []
    for (count, code), name in zip(re.findall(r"(\d*)([a-zA-Z])", fmt[1:]), names, strict=True):
        if name in overrides:
            fields.append((name, *overrides[name]))
        elif code == "s":
            fields.append((name, f"V{count}"))
        else:
            fields.append((name, order + _NUMPY_CODES[code]))
    return fields


def _frame_dtype(payload_fmt: str, payload_names: tuple[str, ...], **overrides) -> np.dtype:
    """A whole frame as a record: sync, the header of bp.HEADER_FMT, the payload, the CRC."""
    return np.dtype(
        [("sync", f"V{len(bp.SYNC)}")]
        + _struct_fields(bp.HEADER_FMT, ("len", "type", "seq"))
        + _struct_fields(payload_fmt, payload_names, **overrides)
        + [("crc", f"<u{bp.CRC_SIZE}")]
    )


# SAMPLE: t_us, the 14 register bytes as big-endian int16 exactly as the MPU6050 sends them
# (bp.RAW_FMT), the board's angle.
SAMPLE_DTYPE = _frame_dtype(
    bp.SAMPLE_FMT,
    ("t_us", "raw", "board_angle"),
    raw=(bp.RAW_FMT[0] + _NUMPY_CODES[bp.RAW_FMT[-1]], (struct.calcsize(bp.RAW_FMT) // 2,)),
)
TRUTH_DTYPE = _frame_dtype(bp.TRUTH_FMT, bp.TRUTH_FIELDS)
TRUTH_FRAME_SIZE = bp.OVERHEAD + bp.TRUTH_SIZE

# The first four bytes every SAMPLE frame starts with, read as one little-endian u32.
SAMPLE_HEAD = bp.SYNC + bytes((bp.SAMPLE_SIZE, bp.SAMPLE))
_HEAD_U32 = int.from_bytes(SAMPLE_HEAD, "little")

# CRC-32 of a message followed by its own little-endian CRC is this constant for any message:
# checking crc32(LEN..CRC) == CRC_RESIDUE is the same test as crc32(LEN..payload) == CRC, in
# one call and without unpacking the stored CRC.
CRC_RESIDUE = 0x2144DF1C


@dataclass(frozen=True, slots=True)
class Samples:
    """SAMPLE frames as columns, one row per frame: what the decoder hands the recorder and
    what the reader loads from a recording (contiguous, native-endian arrays)."""

    seq: np.ndarray  # uint16
    t_us: np.ndarray  # uint32: the board's own ticks_us() (wraps)
    raw: np.ndarray  # int16 (n, 7): ax, ay, az, temp, gx, gy, gz as read (bp.RAW_FIELDS)
    board_angle: np.ndarray  # float32: the on-board filter's angle, degrees
    # int64: unwrapped device time, monotonic across board resets (tiltlog.wire.clock); in a
    # recording it counts from the recording's first sample
    device_time_ns: np.ndarray
    boot: np.ndarray  # int32: which board boot each sample belongs to

    def __len__(self) -> int:
        return len(self.seq)

    @property
    def time_s(self) -> np.ndarray:
        """Device time in seconds, correctly rounded (the nearest double to each ns count)."""
        return self.device_time_ns / 1e9

    @classmethod
    def from_records(cls, rec: np.ndarray, device_time_ns, boot) -> Samples:
        """From SAMPLE_DTYPE records (see records()) and each frame's device time and boot."""
        return cls(
            seq=np.ascontiguousarray(rec["seq"], dtype=np.uint16),
            t_us=np.ascontiguousarray(rec["t_us"], dtype=np.uint32),
            raw=np.ascontiguousarray(rec["raw"], dtype=np.int16),
            board_angle=np.ascontiguousarray(rec["board_angle"], dtype=np.float32),
            device_time_ns=np.ascontiguousarray(device_time_ns, dtype=np.int64),
            boot=np.ascontiguousarray(boot, dtype=np.int32),
        )

    @classmethod
    def concatenate(cls, parts: list[Samples]) -> Samples:
        """One block from consecutive blocks."""
        names = ("seq", "t_us", "raw", "board_angle", "device_time_ns", "boot")
        return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in names))


@dataclass(frozen=True, slots=True)
class TruthColumns:
    """A simulated recording's TRUTH frames as columns: the true angle of each sample."""

    device_time_ns: np.ndarray  # int64: the time of the SAMPLE each describes
    angle_deg: np.ndarray  # float64 (sent as float32)
    rate_dps: np.ndarray

    @classmethod
    def from_records(cls, rec: np.ndarray, device_time_ns) -> TruthColumns:
        """From TRUTH_DTYPE records and the device time of each one's sample."""
        return cls(
            np.ascontiguousarray(device_time_ns, dtype=np.int64),
            rec["angle_deg"].astype(np.float64),
            rec["rate_dps"].astype(np.float64),
        )

    def aligned_to(self, device_time_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angle, rate) of each sample (matched by device time), NaN where its TRUTH frame
        was lost."""
        times = np.asarray(device_time_ns)
        if np.array_equal(self.device_time_ns, times) and bool(np.all(times[1:] > times[:-1])):
            # one TRUTH frame for each sample, in order: what the matching below comes to
            return self.angle_deg.copy(), self.rate_dps.copy()
        angle = np.full(len(device_time_ns), np.nan)
        rate = np.full(len(device_time_ns), np.nan)
        if not len(self.device_time_ns):
            return angle, rate
        idx = np.searchsorted(device_time_ns, self.device_time_ns)
        ok = idx < len(device_time_ns)
        ok[ok] = device_time_ns[idx[ok]] == self.device_time_ns[ok]
        angle[idx[ok]] = self.angle_deg[ok]
        rate[idx[ok]] = self.rate_dps[ok]
        return angle, rate


def records(buf: bytes | bytearray | memoryview, dtype: np.dtype = SAMPLE_DTYPE) -> np.ndarray:
    """The record view of buf (no copy); its length must be a whole number of frames."""
    if len(buf) % dtype.itemsize:
        raise ValueError(
            f"a buffer of {len(buf)} bytes is not a whole number of {dtype.itemsize}-byte frames"
        )
    return np.frombuffer(buf, dtype=dtype)


def check_structure(buf: bytes | bytearray | memoryview) -> np.ndarray:
    """Per frame: True when sync, LEN and TYPE are those of a SAMPLE frame (vectorised)."""
    rest = bp.SAMPLE_FRAME_SIZE - len(SAMPLE_HEAD)
    head = np.frombuffer(buf, dtype=np.dtype([("head", "<u4"), ("rest", f"V{rest}")]))
    return head["head"] == _HEAD_U32


def check_crc(
    buf: bytes | bytearray | memoryview, frame_size: int = bp.SAMPLE_FRAME_SIZE
) -> np.ndarray:
    """Per frame: True when the CRC-32 matches (one crc32 call per frame, not vectorised)."""
    if len(buf) % frame_size:
        raise ValueError(f"a buffer of {len(buf)} bytes is not a whole number of frames")
    mv = memoryview(buf)
    residues = [crc32(mv[o : o + frame_size - 2]) for o in range(2, len(buf), frame_size)]
    return np.array(residues, dtype=np.uint32) == CRC_RESIDUE


def validate(buf: bytes | bytearray | memoryview) -> np.ndarray:
    """Per frame: True when the record is a whole valid SAMPLE frame (structure and CRC)."""
    return check_structure(buf) & check_crc(buf)


def pack_truth_frames(seq, t_us, angle_deg, rate_dps) -> bytes:
    """TRUTH frames for the given columns, back to back: the bytes bp.Encoder().truth() makes
    one at a time, built as numpy rows (one Encoder call per sample would cost the simulator a
    quarter of its loop)."""
    rows = np.empty(len(seq), dtype=TRUTH_DTYPE)
    rows["sync"] = np.frombuffer(bp.SYNC, dtype=TRUTH_DTYPE["sync"])[0]
    rows["len"] = bp.TRUTH_SIZE
    rows["type"] = bp.TRUTH
    rows["seq"] = seq
    rows["t_us"] = t_us
    rows["angle_deg"] = angle_deg
    rows["rate_dps"] = rate_dps
    view = memoryview(rows.tobytes())
    size = TRUTH_FRAME_SIZE
    rows["crc"] = [crc32(view[i + 2 : i + size - bp.CRC_SIZE]) for i in range(0, len(view), size)]
    return rows.tobytes()
