"""/board/scene: the board drawn in the board frame for Foxglove's 3D panel — its message, its
schema (Foxglove's own), and when the writer writes it."""

from __future__ import annotations

import json
import math

import pytest
from mcap.reader import make_reader

from tests.helpers import realclients
from tests.helpers.cli import run
from tests.helpers.realclients import check_mcap
from tests.helpers.recordings import HOST_T0
from tests.helpers.streams import board_stream
from tiltlog.recording import layout, messages
from tiltlog.recording.session import Session
from tiltlog.recording.writer import RecordingWriter
from tiltlog.wire.decoder import StreamDecoder

T_NS = 1_765_000_012_250_000_000


def _rotate_x_axis(q: dict) -> tuple[float, float, float]:
    """Where the quaternion q turns +x (an arrow's direction at identity, in Foxglove)."""
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))


def test_the_scene_is_one_frame_locked_board_sized_box_with_its_axes():
    update = json.loads(messages.board_scene_message(T_NS, layout.BOARD_FRAME))
    assert update["deletions"] == []
    (entity,) = update["entities"]
    assert entity["frame_id"] == layout.BOARD_FRAME == "board"
    assert entity["frame_locked"] is True  # follows /tf as the board tilts
    assert entity["lifetime"] == {"sec": 0, "nsec": 0}  # kept until the next one replaces it
    assert entity["timestamp"] == {"sec": 1_765_000_012, "nsec": 250_000_000}
    (box,) = entity["cubes"]
    size_mm = [box["size"][k] * 1000 for k in "xyz"]
    assert size_mm == pytest.approx([51, 21, 4])  # a Raspberry Pi Pico's outline, in metres
    assert box["pose"]["position"] == {"x": 0.0, "y": 0.0, "z": 0.0}  # centred on the frame

    arrows = entity["arrows"]
    assert len(arrows) == 3
    directions = [_rotate_x_axis(a["pose"]["orientation"]) for a in arrows]
    for direction, axis in zip(directions, ((1, 0, 0), (0, 1, 0), (0, 0, 1))):
        assert direction == pytest.approx(axis, abs=1e-9)
    for k, arrow in enumerate(arrows):  # x red, y green, z blue: the dominant channel
        rgb = [arrow["color"][c] for c in "rgb"]
        assert rgb.index(max(rgb)) == k
        length = arrow["shaft_length"] + arrow["head_length"]
        assert length > box["size"]["xyz"[k]] / 2  # sticks out of the box
    lengths = [a["shaft_length"] + a["head_length"] for a in arrows]
    assert lengths[0] > max(lengths[1:])  # the tilt axis stands out

    (label,) = entity["texts"]
    assert label["text"] == "tilt axis x"
    position = label["pose"]["position"]
    assert position["x"] > lengths[0] and position["y"] == position["z"] == 0  # past its tip


def test_the_shipped_schema_is_foxglove_s_own():
    """tiltlog/schema/foxglove.SceneUpdate.json is @foxglove/schemas' SceneUpdate (plus the
    $schema line every shipped schema has), so Foxglove reads what the schema promises."""
    script = (
        "process.stdout.write(JSON.stringify("
        "require('@foxglove/schemas/jsonschema.js').SceneUpdate))"
    )
    done = realclients._run(["-e", script], timeout=30)
    assert done.returncode == 0, done.stderr.decode()
    official = json.loads(done.stdout)
    shipped = layout.schema(layout.BOARD_SCENE.schema)
    assert shipped.pop("$schema") == "http://json-schema.org/draft-07/schema#"
    regenerate = (
        'node -e \'const s=require("@foxglove/schemas/jsonschema.js").SceneUpdate; '
        'console.log(JSON.stringify({"$schema":"http://json-schema.org/draft-07/schema#",...s}))'
        "' > tiltlog/schema/foxglove.SceneUpdate.json (from tests/js)"
    )
    assert shipped == official, f"stale: {regenerate}"


def test_a_simulated_recording_passes_foxglove_s_schema_with_a_scene_every_second(tmp_path):
    path = tmp_path / "static.mcap"
    done = run("simulate", "static", "-o", str(path), "--duration", "3")
    assert done.returncode == 0, done.stderr
    report = check_mcap(path, foxglove_schemas=True)
    assert report["errorCount"] == 0
    channels = {c["topic"]: c for c in report["channels"]}
    scene = channels[layout.BOARD_SCENE.topic]
    assert scene["schemaName"] == "foxglove.SceneUpdate" and scene["count"] > 0

    with path.open("rb") as f:
        times = {layout.BOARD_SCENE.topic: [], layout.TILT.topic: []}
        for _, channel, message in make_reader(f).iter_messages(topics=list(times)):
            times[channel.topic].append(message.log_time)
    scenes, samples = sorted(times[layout.BOARD_SCENE.topic]), times[layout.TILT.topic]
    assert scenes[0] == min(samples)  # from the first sample on, on the device clock
    gaps = [b - a for a, b in zip([*scenes], [*scenes[1:], max(samples)])]
    assert max(gaps) <= 1.5e9  # a seek anywhere finds one within about a second


def test_a_flush_without_new_samples_writes_no_second_scene(tmp_path):
    data, _ = board_stream(150)
    decoder = StreamDecoder()
    path = tmp_path / "r.mcap"
    with RecordingWriter(path, Session(experiment="static")) as writer:
        writer.handle(decoder.feed(data), HOST_T0)
        writer.flush()
        writer.flush()  # (a stalled board: the recorder still flushes every second)
        writer.close(decoder.stats)
    with path.open("rb") as f:
        scenes = [
            m.log_time
            for _, _, m in make_reader(f).iter_messages(topics=[layout.BOARD_SCENE.topic])
        ]
    # one at the first sample, one at the first flush (the last sample, 1.49 s later)
    assert [t - HOST_T0 for t in scenes] == [0, 1_490_000_000]
    assert math.isclose(writer.duration_s, 1.49)
