"""What a board told us about itself (its HELLO frame), as a typed record, and which samples
each such record describes.

The recorder stores it as the `tiltlog.device` metadata record (every field as text, exactly
reversible), once per boot and again when the board's parameters change; replay, export, info
and tune read them back and convert every sample with the record of its own stretch
(device_spans): a reset board recalibrates its gyro, so one boot's bias is wrong for another.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from tiltlog.errors import BoardError, RecordingError
from tiltlog.firmware import binary_protocol as bp

AXES = "xyz"


@dataclass(frozen=True)
class DeviceInfo:
    protocol_version: int
    fw_major: int
    fw_minor: int
    fw_patch: int
    uid: bytes
    sample_rate_hz: int
    accel_range_g: int
    gyro_range_dps: int
    dlpf_cfg: int
    accel_lsb_per_g: int
    gyro_lsb_per_dps: float
    acc_num_axis: int
    acc_den_axis: int
    gyro_axis: int
    gyro_sign: int
    gyro_bias_x: float
    gyro_bias_y: float
    gyro_bias_z: float
    q_angle: float
    q_bias: float
    r_measure: float
    ticks_period: int

    @classmethod
    def from_hello(cls, hello: dict) -> DeviceInfo:
        """From binary_protocol.unpack_hello()'s dict; refuses a protocol newer than ours."""
        version = hello["protocol_version"]
        if version > bp.PROTOCOL_VERSION:
            raise BoardError(
                f"The board speaks tiltlog protocol version {version}, newer than this "
                f"tiltlog's version {bp.PROTOCOL_VERSION}; upgrade tiltlog "
                "(pip install -U tiltlog) or flash the matching firmware."
            )
        return cls(**{f.name: hello[f.name] for f in fields(cls)})

    @property
    def firmware_version(self) -> str:
        return f"{self.fw_major}.{self.fw_minor}.{self.fw_patch}"

    @property
    def gyro_bias_counts(self) -> tuple[float, float, float]:
        return (self.gyro_bias_x, self.gyro_bias_y, self.gyro_bias_z)

    def tilt_axes_text(self) -> str:
        sign = "-" if self.gyro_sign < 0 else "+"
        num, den = AXES[self.acc_num_axis], AXES[self.acc_den_axis]
        return f"angle_acc = atan2(a_{num}, a_{den}); gyro {sign}{AXES[self.gyro_axis]}"

    def to_metadata(self) -> dict[str, str]:
        out = {}
        for name, value in asdict(self).items():
            # repr() of a float round-trips exactly; the uid is hex.
            out[name] = value.hex() if isinstance(value, bytes) else repr(value)
        out["firmware_version"] = self.firmware_version
        out["tilt_axes"] = self.tilt_axes_text()
        return out

    @classmethod
    def from_metadata(cls, meta: dict[str, str]) -> DeviceInfo:
        values = {}
        try:
            for f in fields(cls):
                text = meta[f.name]
                if f.name == "uid":
                    values[f.name] = bytes.fromhex(text)
                elif f.type == "float":
                    values[f.name] = float(text)
                else:
                    values[f.name] = int(text)
        except (KeyError, ValueError) as err:
            raise RecordingError(
                f"The recording's device metadata is incomplete or damaged ({err}); "
                "it was not written by tiltlog record, or the file is corrupt."
            ) from err
        return cls(**values)


@dataclass(frozen=True)
class DeviceRecord:
    """One tiltlog.device record: the device, its boot, and the stored time after which it
    applies (None in files written before the recorder stored them)."""

    device: DeviceInfo
    boot: int | None
    after_ns: int | None


@dataclass(frozen=True)
class DeviceSpan:
    """Samples lo..hi (one boot, one device record): convert and filter them with ``device``.

    ``own`` is False when no HELLO arrived for this boot (it was lost on the link): the
    previous boot's parameters are used, and its gyro bias is probably wrong.
    """

    lo: int
    hi: int
    boot: int
    device: DeviceInfo
    own: bool


def device_spans(
    records: Sequence[DeviceRecord], boot: np.ndarray, device_time_ns: np.ndarray
) -> tuple[DeviceSpan, ...]:
    """Cuts a recording's samples where the board reset or its device record changed.

    Each record applies from the first sample stored after it (its ``after_ns``); in older
    files, which do not say, the k-th distinct record belongs to the k-th boot when there is one
    per boot, else the last record applies to every sample (what tiltlog did then). There is
    always at least one span, possibly empty, so callers can concatenate per-span results.
    """
    unique: list[DeviceRecord] = []
    for record in records:  # the recorder repeats the last one at close
        if not unique or record != unique[-1]:
            unique.append(record)
    if not unique:
        return ()
    boot = np.asarray(boot)
    n = len(boot)
    boot_starts = [0] + (np.flatnonzero(np.diff(boot)) + 1).tolist()
    if all(r.after_ns is not None for r in unique):
        times = np.asarray(device_time_ns, dtype=np.int64)
        starts = [int(np.searchsorted(times, r.after_ns, side="right")) for r in unique]
        starts[0] = 0
    elif len(unique) == len(boot_starts):
        starts = boot_starts
    else:
        unique, starts = unique[-1:], [0]
    if n == 0:
        return (DeviceSpan(0, 0, 0, unique[-1].device, True),)
    cuts = sorted(set(boot_starts) | {s for s in starts if s < n})
    spans = []
    for lo, hi in zip(cuts, cuts[1:] + [n]):
        record = unique[max(i for i, s in enumerate(starts) if s <= lo)]
        b = int(boot[lo])
        own = record.boot is None or record.boot == b
        spans.append(DeviceSpan(lo, hi, b, record.device, own))
    return tuple(spans)
