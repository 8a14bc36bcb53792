"""The recording layout: every topic, schema and metadata name of a tiltlog MCAP file.

Everything that writes or reads a recording takes its names from here; docs/recording.md
describes the same layout and tests/recording/test_layout_doc.py checks the two agree.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

PROFILE = "tiltlog"
LIBRARY_PREFIX = "tiltlog"  # the MCAP header's library field: "tiltlog <version>"
FORMAT_VERSION = "1"  # of this layout; in the session metadata


@dataclass(frozen=True)
class Topic:
    """A channel of the recording: its topic and the JSON schema its messages follow."""

    topic: str
    schema: str  # schema name, also the file tiltlog/schema/<schema>.json
    description: str
    # Topics of another chunk group are written to chunks of their own
    # (tiltlog.recording.mcap_writer), so reading them decompresses nothing else.
    chunk_group: int = 0


IMU = Topic("/imu", "tiltlog.ImuSample", "every sample: raw counts as sent, g, °/s, °C")
TILT = Topic("/tilt", "tiltlog.TiltAngles", "every sample: accelerometer, gyro and board angles")
FRAMES = Topic(
    "/imu/frames",
    "tiltlog.FrameBatch",
    "lossless: the SAMPLE and TRUTH frames as received",
    chunk_group=1,  # replay loads only these: keep them out of the per-sample JSON chunks
)
TRUTH = Topic("/truth", "tiltlog.Truth", "simulator only: the true angle of every sample")
LINK = Topic(
    "/link",
    "tiltlog.LinkStats",
    "each whole second of device time (of wall time while the board is silent): frames ok, "
    "lost, CRC errors, resets",
)
BOARD_STATUS = Topic("/board/status", "tiltlog.BoardStatus", "the board's STATUS frames")
LOG = Topic("/log", "foxglove.Log", "board LOG frames, REPL text and tiltlog's own notes")
MARKERS = Topic("/markers", "tiltlog.Marker", "markers set from the keyboard while recording")
TRANSFORM = Topic("/tf", "foxglove.FrameTransform", "the board's tilt for the 3D panel")
BOARD_SCENE = Topic(
    "/board/scene",
    "foxglove.SceneUpdate",
    "the board for the 3D panel: a box with its axes in the board frame, once a second",
)
REPLAY_PREFIX = "/replay/"  # /replay/<label>: one topic per replayed configuration
REPLAY_SCHEMA = "tiltlog.ReplayAngle"

RECORDED_TOPICS = (IMU, TILT, FRAMES, TRUTH, LINK, BOARD_STATUS, LOG, MARKERS, TRANSFORM,
                   BOARD_SCENE)  # fmt: skip

# 3D view: the board frame rotates about x (the tilt axis) relative to the world frame.
WORLD_FRAME = "world"
BOARD_FRAME = "board"
TRANSFORM_RATE_HZ = 50  # enough for a smooth 3D view; /tilt keeps every sample

# Metadata records (name -> string map, MCAP Metadata)
META_DEVICE = "tiltlog.device"  # the board's HELLO, every field as text
# ... and where it applies: one record per boot (and again when a HELLO changes mid-boot, after
# SET_FILTER or CALIBRATE). It applies to the samples after the one stored last before it, whose
# device time (ns since the recording's first sample, as /imu/frames stores it) is DEVICE_AFTER_NS
# (-1: from the first sample). Older files lack both keys (tiltlog.recording.reader copes).
DEVICE_BOOT = "boot"
DEVICE_AFTER_NS = "applies_after_ns"
META_SESSION = "tiltlog.session"  # experiment, trial, note, reference angles, host, version …
META_LINK_SUMMARY = "tiltlog.link_summary"  # final link counters, written at close
# ... with what ended the recording ("the duration", "Ctrl-C", "SIGTERM", "the board
# disconnecting", "the end") and the duration asked for (absent: none), so a recording cut
# short is never taken for a whole one (tiltlog.replay warns).
LINK_STOPPED_BY = "stopped_by"
LINK_REQUESTED_S = "requested_duration_s"
# ... and in files written by `tiltlog recover`, three more keys: the file it was recovered
# from, how many samples it had lost, and one sentence on everything lost.
LINK_RECOVERED_FROM = "recovered_from"
LINK_SAMPLES_LOST = "samples_lost_to_damage"
LINK_LOST = "lost"
META_REPLAY = "tiltlog.replay"  # in replayed files: what was replayed, with which filters

# How often the recorder closes a zstd chunk and fsyncs: the most a crash can lose.
FLUSH_INTERVAL_S = 1.0
# SAMPLE frames per FrameBatch message; also closed at every flush.
FRAME_BATCH_MAX = 1000


def replay_topic(label: str) -> str:
    return REPLAY_PREFIX + label


_CHUNK_GROUPS = {t.topic: t.chunk_group for t in RECORDED_TOPICS}
# The replayed topics go to chunks of their own: a reader of /tilt or /imu/frames decompresses
# none of them.
REPLAY_CHUNK_GROUP = 1 + max(_CHUNK_GROUPS.values())


def chunk_group(topic: str) -> int:
    """The chunk group a topic's messages are written to (in recordings, replayed and
    recovered files alike); any other topic goes to group 0."""
    if topic.startswith(REPLAY_PREFIX):
        return REPLAY_CHUNK_GROUP
    return _CHUNK_GROUPS.get(topic, 0)


@cache
def schema_bytes(name: str) -> bytes:
    """The JSON Schema text shipped as tiltlog/schema/<name>.json (package data)."""
    return resources.files("tiltlog.schema").joinpath(name + ".json").read_bytes()


def schema(name: str) -> dict:
    return json.loads(schema_bytes(name))


def schema_names() -> list[str]:
    files = resources.files("tiltlog.schema").iterdir()
    return sorted(f.name[: -len(".json")] for f in files if f.name.endswith(".json"))
