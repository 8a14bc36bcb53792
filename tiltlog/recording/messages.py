"""JSON message bodies of the recording's topics (tiltlog/schema), built in bulk.

Pure functions: numpy columns in, lists of UTF-8 JSON bytes out. Per-sample topics are
formatted with one %-template per row over `.tolist()` columns — about 1–2 µs a message,
several times cheaper than building a dict and calling json.dumps.

The recorder's /imu and /tilt go through SampleText, which gives the same bytes with every value
that depends on one raw count (converted accel, gyro, temperature, the tilt rate) formatted
once per count rather than once per sample.

Floats are written with %.9g (float32-exact for the board's angle; the raw counts, which are
the lossless record, are integers). Non-finite values become null, as JSON has no NaN.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Callable
from functools import partial

import numpy as np

_IMU = (
    '{"device_time_s":%.6f,"seq":%d,"boot":%d,"t_us":%d,'
    '"raw":{"ax":%d,"ay":%d,"az":%d,"temp":%d,"gx":%d,"gy":%d,"gz":%d},'
    '"accel_g":{"x":%.7g,"y":%.7g,"z":%.7g},'
    '"gyro_dps":{"x":%.7g,"y":%.7g,"z":%.7g},"temperature_c":%.5g}'
)
_TILT = (
    '{"device_time_s":%.6f,"angle_acc_deg":%.9g,"angle_gyro_deg":%.9g,'
    '"angle_board_kalman_deg":%.9g,"gyro_rate_dps":%.9g}'
)
_TRUTH = '{"device_time_s":%.6f,"angle_deg":%.9g,"rate_dps":%.9g}'
# The same templates with the values a CountText makes as text fields (%s).
_IMU_TEXT = _IMU.replace("%.7g", "%s").replace("%.5g", "%s")
_TILT_TEXT = _TILT.replace('"gyro_rate_dps":%.9g', '"gyro_rate_dps":%s')


def _finite(*columns: np.ndarray) -> bool:
    return all(bool(np.isfinite(c).all()) for c in columns)


def _rows(template: str, columns: list) -> list[bytes]:
    return [(template % row).encode() for row in zip(*columns)]


def _json_rows(keys: tuple[str, ...], columns: list) -> list[bytes]:
    """Slow path for rows with NaN/inf: real JSON with null."""
    out = []
    for row in zip(*columns):
        out.append(
            json.dumps(
                {
                    k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in zip(keys, row)
                }
            ).encode()
        )
    return out


def imu_messages(time_s, seq, boot, t_us, raw, accel_g, gyro_dps, temperature_c) -> list[bytes]:
    """tiltlog.ImuSample bodies; raw is (n, 7) int16, accel_g and gyro_dps (n, 3)."""
    cols = [time_s.tolist(), seq.tolist(), boot.tolist(), t_us.tolist()]
    cols += [raw[:, k].tolist() for k in range(7)]
    cols += [accel_g[:, k].tolist() for k in range(3)]
    cols += [gyro_dps[:, k].tolist() for k in range(3)]
    cols.append(temperature_c.tolist())
    return _rows(_IMU, cols)  # every value is finite: it comes from int16 counts


class CountText(dict):
    """The text of a value that depends on one raw count alone (an int16 of the sample), keyed
    by that count and made the first time it comes: a board's counts take a few hundred
    values at rest and never more than 65536, so each is formatted once, not once a sample.
    values(counts) gives the numbers of an int16 array of counts (vectorised: the counts new
    to a batch are converted together), template (the message's own, "%.7g") their text."""

    def __init__(self, values: Callable[[np.ndarray], np.ndarray], template: str) -> None:
        super().__init__()
        self._values = values
        self._template = template

    def texts(self, counts: list[int]) -> list[str]:
        out = list(map(self.get, counts))
        if None in out:
            new = sorted({c for c, text in zip(counts, out) if text is None})
            numbers = self._values(np.array(new, dtype=np.int16)).tolist()
            template = self._template
            self.update((c, template % x) for c, x in zip(new, numbers))
            out = list(map(self.__getitem__, counts))
        return out


class SampleText:
    """The /imu and /tilt bodies of one device's samples, byte for byte those imu_messages and
    tilt_messages make, with every value that depends on one raw count (the converted accel,
    gyro and temperature, the tilt rate) formatted once per count (CountText). (Not the
    accelerometer angle, of two counts: in the simulated experiments most of its values come
    once, so keeping them cost more than it saved.)

    Each values function maps an int16 array of counts to the values imu_messages or
    tilt_messages is given for samples with those counts: accel(axis, counts) for axis 0..2 (x,
    y, z), gyro(axis, counts), temperature(counts), rate(counts), the rate's raw column
    rate_column (4..6)."""

    def __init__(self, accel, gyro, temperature, rate, rate_column: int) -> None:
        # (raw column, its text) in the order of the template's %s fields
        self._imu = [(k, CountText(partial(accel, k), "%.7g")) for k in range(3)]
        self._imu += [(4 + k, CountText(partial(gyro, k), "%.7g")) for k in range(3)]
        self._imu.append((3, CountText(temperature, "%.5g")))
        self._rate = CountText(rate, "%.9g")
        self._rate_column = rate_column

    def bodies(
        self, time_s, seq, boot, t_us, raw, angle_acc, angle_gyro, angle_board, rate
    ) -> tuple[list[bytes], list[bytes]]:
        """(imu, tilt) bodies; the arguments are imu_messages' and tilt_messages' (accel_g,
        gyro_dps and temperature_c aside: they are made from raw)."""
        t = time_s.tolist()
        counts = [raw[:, k].tolist() for k in range(7)]
        cols = [t, seq.tolist(), boot.tolist(), t_us.tolist(), *counts]
        cols += [text.texts(counts[k]) for k, text in self._imu]
        imu = _rows(_IMU_TEXT, cols)
        numbers = [angle_acc, angle_gyro, angle_board, rate]
        if not _finite(*numbers):  # (nulls: the general path)
            return imu, tilt_messages(time_s, *numbers)
        tilt = _rows(
            _TILT_TEXT,
            [
                t,
                np.asarray(angle_acc, dtype=np.float64).tolist(),
                np.asarray(angle_gyro, dtype=np.float64).tolist(),
                np.asarray(angle_board, dtype=np.float64).tolist(),
                self._rate.texts(counts[self._rate_column]),
            ],
        )
        return imu, tilt


def tilt_messages(time_s, angle_acc, angle_gyro, angle_board, rate) -> list[bytes]:
    """tiltlog.TiltAngles bodies."""
    columns = [time_s, angle_acc, angle_gyro, angle_board, rate]
    lists = [np.asarray(c, dtype=np.float64).tolist() for c in columns]
    if _finite(*columns[1:]):
        return _rows(_TILT, lists)
    keys = (
        "device_time_s",
        "angle_acc_deg",
        "angle_gyro_deg",
        "angle_board_kalman_deg",
        "gyro_rate_dps",
    )
    return _json_rows(keys, lists)


def truth_messages(time_s, angle, rate) -> list[bytes]:
    lists = [np.asarray(c, dtype=np.float64).tolist() for c in (time_s, angle, rate)]
    if _finite(angle, rate):
        return _rows(_TRUTH, lists)
    return _json_rows(("device_time_s", "angle_deg", "rate_dps"), lists)


def replay_messages(time_s, angle, bias, filter_name: str, config: str) -> list[bytes]:
    """tiltlog.ReplayAngle bodies; bias is None for filters that estimate none."""
    names = ',"filter":%s,"config":%s}' % (json.dumps(filter_name), json.dumps(config))
    tail = names.replace("%", "%%")  # the names are data, not template fields
    t = np.asarray(time_s, dtype=np.float64).tolist()
    a = np.asarray(angle, dtype=np.float64).tolist()
    if bias is None:
        return _rows('{"device_time_s":%.6f,"angle_deg":%.9g,"bias_dps":null' + tail, [t, a])
    b = np.asarray(bias, dtype=np.float64).tolist()
    return _rows('{"device_time_s":%.6f,"angle_deg":%.9g,"bias_dps":%.9g' + tail, [t, a, b])


def frame_batch_message(
    boot, first_sample, sample_frames, sample_time_ns, truth_frames, truth_time_ns
) -> bytes:
    """tiltlog.FrameBatch: the frames exactly as received, base64, with their device times."""
    return json.dumps(
        {
            "boot": int(boot),
            "first_sample": int(first_sample),
            "sample_count": len(sample_time_ns),
            "sample_frames": base64.b64encode(sample_frames).decode(),
            "sample_device_time_ns": base64.b64encode(
                np.asarray(sample_time_ns, dtype="<i8").tobytes()
            ).decode(),
            "truth_count": len(truth_time_ns),
            "truth_frames": base64.b64encode(truth_frames).decode(),
            "truth_device_time_ns": base64.b64encode(
                np.asarray(truth_time_ns, dtype="<i8").tobytes()
            ).decode(),
        },
        separators=(",", ":"),
    ).encode()


def log_message(time_ns: int, level: int, message: str, name: str) -> bytes:
    """foxglove.Log."""
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    return json.dumps(
        {
            "timestamp": {"sec": sec, "nsec": nsec},
            "level": int(level),
            "message": message,
            "name": name,
            "file": "",
            "line": 0,
        },
        ensure_ascii=False,
    ).encode()


def transform_message(time_ns: int, angle_deg: float, parent: str, child: str) -> bytes:
    """foxglove.FrameTransform: a rotation of the board about x by the tilt angle."""
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    half = math.radians(angle_deg) / 2 if math.isfinite(angle_deg) else 0.0
    return (
        '{"timestamp":{"sec":%d,"nsec":%d},"parent_frame_id":%s,"child_frame_id":%s,'
        '"translation":{"x":0,"y":0,"z":0},"rotation":{"x":%.9g,"y":0,"z":0,"w":%.9g}}'
        % (sec, nsec, json.dumps(parent), json.dumps(child), math.sin(half), math.cos(half))
    ).encode()


def plain_message(values: dict) -> bytes:
    """Any small message (link stats, board status, markers) via json.dumps."""
    return json.dumps(values, separators=(",", ":")).encode()


# The board as the 3D panel draws it, in metres (Foxglove's unit), x along its length (how the
# breakout sits on the board is not recorded: the sensor's axes are taken as the board's). The
# outline is the Raspberry Pi Pico's, 51 × 21 mm (the mechanical drawing of its datasheet), the
# RP2040 board the firmware targets; the GY-521 MPU6050 breakout (about 21 × 16 mm) fits within
# it. 4 mm is the 1 mm board with its parts, roughly. The box is centred on the board frame's
# origin, which /tf turns about x by the tilt.
BOARD_SIZE_M = (0.051, 0.021, 0.004)
BOARD_COLOR = (0.05, 0.45, 0.25, 0.85)  # PCB green, a little see-through so the axes show
# Each axis arrow from the origin: x (the tilt axis) longer than the others and labelled, so it
# reads as the axis the board turns about; each one reaches out of the box.
AXIS_COLORS = {"x": (1.0, 0.0, 0.0, 1.0), "y": (0.0, 0.8, 0.0, 1.0), "z": (0.0, 0.3, 1.0, 1.0)}
AXIS_SHAFT_M = {"x": 0.06, "y": 0.03, "z": 0.03}
ARROW_HEAD_M = 0.008
TILT_AXIS_LABEL = "tilt axis x"
_S = math.sqrt(0.5)
# An arrow points along +x of its pose: the rotations that turn +x onto each axis.
_AXIS_ORIENTATION = {
    "x": (0.0, 0.0, 0.0, 1.0),
    "y": (0.0, 0.0, _S, _S),  # +90° about z
    "z": (0.0, -_S, 0.0, _S),  # -90° about y
}


def _pose(x: float = 0.0, orientation=(0.0, 0.0, 0.0, 1.0)) -> dict:
    qx, qy, qz, qw = orientation
    return {
        "position": {"x": x, "y": 0.0, "z": 0.0},
        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


def _color(rgba) -> dict:
    return dict(zip("rgba", rgba))


def _arrow(axis: str) -> dict:
    return {
        "pose": _pose(orientation=_AXIS_ORIENTATION[axis]),
        "shaft_length": AXIS_SHAFT_M[axis],
        "shaft_diameter": 0.0015,
        "head_length": ARROW_HEAD_M,
        "head_diameter": 0.004,
        "color": _color(AXIS_COLORS[axis]),
    }


def board_scene_message(time_ns: int, frame_id: str) -> bytes:
    """foxglove.SceneUpdate: one entity in frame_id — the board as a box with its x (red, the
    tilt axis, longer and labelled), y (green) and z (blue) arrows — frame-locked, so it turns
    with the frame's transform, and kept until replaced (lifetime zero)."""
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    sx, sy, sz = BOARD_SIZE_M
    label_x = round(AXIS_SHAFT_M["x"] + ARROW_HEAD_M + 0.01, 6)  # just past the x arrow's head
    entity = {
        "timestamp": {"sec": sec, "nsec": nsec},
        "frame_id": frame_id,
        "id": "board",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": True,
        "metadata": [{"key": "size_mm", "value": "%g x %g x %g" % (sx * 1e3, sy * 1e3, sz * 1e3)}],
        "arrows": [_arrow(axis) for axis in "xyz"],
        "cubes": [
            {"pose": _pose(), "size": {"x": sx, "y": sy, "z": sz}, "color": _color(BOARD_COLOR)}
        ],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [
            {
                "pose": _pose(x=label_x),
                "billboard": True,
                "font_size": 14.0,
                "scale_invariant": True,  # pixels: readable at any zoom
                "color": _color(AXIS_COLORS["x"]),
                "text": TILT_AXIS_LABEL,
            }
        ],
        "models": [],
    }
    return json.dumps({"deletions": [], "entities": [entity]}, separators=(",", ":")).encode()
