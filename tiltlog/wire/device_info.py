"""What a board told us about itself (its HELLO frame), as a typed record.

The recorder stores it as the `tiltlog.device` metadata record (every field as text, exactly
reversible); replay and info read it back from there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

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
