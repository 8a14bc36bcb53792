"""Bulk decoding of contiguous SAMPLE frames with one numpy structured dtype.

A SAMPLE frame has a fixed size (bp.SAMPLE_FRAME_SIZE), so a buffer of back-to-back SAMPLE
frames is an array of records: ``np.frombuffer`` views it without a Python loop per frame.

What is validated where:

* ``check_structure`` (vectorised): sync marker, LEN == bp.SAMPLE_SIZE and TYPE == bp.SAMPLE
  of every record. It cannot see a payload bit flip.
* ``check_crc`` (one ``binascii.crc32`` call per frame; CRC-32 has no vectorised form in
  numpy or binascii): the checksum of every record.
* ``decode_samples`` validates nothing: it is meant for frames the incremental decoder
  (tiltlog.wire.decoder) has already accepted, or that ``validate`` has approved.
"""

from __future__ import annotations

from binascii import crc32
from typing import NamedTuple

import numpy as np

from tiltlog.firmware import binary_protocol as bp

# The frame laid out as a record: header, SAMPLE_FMT's payload (t_us, 14 raw bytes as
# big-endian int16 exactly as the MPU6050 sends them, angle), CRC.
SAMPLE_DTYPE = np.dtype(
    [
        ("sync", f"V{len(bp.SYNC)}"),
        ("len", "u1"),
        ("type", "u1"),
        ("seq", "<u2"),
        ("t_us", "<u4"),
        ("raw", ">i2", (len(bp.RAW_FIELDS),)),
        ("angle", "<f4"),
        ("crc", "<u4"),
    ]
)
assert SAMPLE_DTYPE.itemsize == bp.SAMPLE_FRAME_SIZE, "SAMPLE_DTYPE disagrees with the protocol"

# The first four bytes every SAMPLE frame starts with, read as one little-endian u32.
SAMPLE_HEAD = bp.SYNC + bytes((bp.SAMPLE_SIZE, bp.SAMPLE))
_HEAD_U32 = int.from_bytes(SAMPLE_HEAD, "little")

# CRC-32 of a message followed by its own little-endian CRC is this constant for any message:
# checking crc32(LEN..CRC) == CRC_RESIDUE is the same test as crc32(LEN..payload) == CRC, in
# one call and without unpacking the stored CRC.
CRC_RESIDUE = 0x2144DF1C


class SampleColumns(NamedTuple):
    """Decoded SAMPLE frames, one row per frame, as contiguous native-endian arrays."""

    seq: np.ndarray  # uint16
    t_us: np.ndarray  # uint32, device ticks_us() (wraps)
    raw: np.ndarray  # int16, shape (n, 7): ax, ay, az, temp, gx, gy, gz (bp.RAW_FIELDS)
    angle: np.ndarray  # float32, on-board Kalman angle, degrees


def records(buf: bytes | bytearray | memoryview) -> np.ndarray:
    """The SAMPLE_DTYPE record view of buf (no copy); its length must be a whole number."""
    if len(buf) % bp.SAMPLE_FRAME_SIZE:
        raise ValueError(
            f"a buffer of {len(buf)} bytes is not a whole number of "
            f"{bp.SAMPLE_FRAME_SIZE}-byte SAMPLE frames"
        )
    return np.frombuffer(buf, dtype=SAMPLE_DTYPE)


def decode_samples(buf: bytes | bytearray | memoryview) -> SampleColumns:
    """Columns of a buffer of already-validated contiguous SAMPLE frames."""
    rec = records(buf)
    return SampleColumns(
        seq=np.ascontiguousarray(rec["seq"], dtype=np.uint16),
        t_us=np.ascontiguousarray(rec["t_us"], dtype=np.uint32),
        raw=np.ascontiguousarray(rec["raw"], dtype=np.int16),
        angle=np.ascontiguousarray(rec["angle"], dtype=np.float32),
    )


def check_structure(buf: bytes | bytearray | memoryview) -> np.ndarray:
    """Per frame: True when sync, LEN and TYPE are those of a SAMPLE frame (vectorised)."""
    head = np.frombuffer(buf, dtype=np.dtype([("head", "<u4"), ("rest", "V28")]))
    return head["head"] == _HEAD_U32


def check_crc(buf: bytes | bytearray | memoryview) -> np.ndarray:
    """Per frame: True when the CRC-32 matches (one crc32 call per frame, not vectorised)."""
    size = bp.SAMPLE_FRAME_SIZE
    if len(buf) % size:
        raise ValueError(f"a buffer of {len(buf)} bytes is not a whole number of SAMPLE frames")
    mv = memoryview(buf)
    residues = [crc32(mv[o : o + size - 2]) for o in range(2, len(buf), size)]
    return np.array(residues, dtype=np.uint32) == CRC_RESIDUE


def validate(buf: bytes | bytearray | memoryview) -> np.ndarray:
    """Per frame: True when the record is a whole valid SAMPLE frame (structure and CRC)."""
    return check_structure(buf) & check_crc(buf)
