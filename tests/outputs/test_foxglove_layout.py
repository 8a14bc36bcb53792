"""`tiltlog layout`: everything the Foxglove layout names is in the files it is for — topics
with the schemas its panels need, message paths that resolve to numbers in the messages —
and the file is the layout JSON foxglove-sdk documents."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.recordings import HOST_T0
from tests.helpers.streams import board_stream
from tiltlog.outputs import foxglove_layout
from tiltlog.recording import layout
from tiltlog.recording.session import Session
from tiltlog.recording.writer import RecordingWriter
from tiltlog.wire.decoder import StreamDecoder

# The 3D panel's topics and the Foxglove types it draws them as.
THREE_D_SCHEMAS = {
    layout.BOARD_SCENE.topic: "foxglove.SceneUpdate",
    layout.TRANSFORM.topic: "foxglove.FrameTransform",
}


def _cli(*args: str) -> None:
    done = run(*args)
    assert done.returncode == 0, done.stderr


def _record_with_a_marker(path: Path) -> None:
    """A recording through the real writer with what a simulated one lacks: a marker with a
    reference angle (a key press while recording)."""
    data, _ = board_stream(400, truth=True)
    decoder = StreamDecoder()
    with RecordingWriter(path, Session(experiment="angles", ref_angles=(30.0,))) as writer:
        host = HOST_T0
        for k, i in enumerate(range(0, len(data), 4000)):
            writer.handle(decoder.feed(data[i : i + 4000]), host)
            if k == 1:
                writer.marker("hold", 30.0, host)
            host += 1_000_000_000
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A simulated recording and one from the writer with a marker, each replayed
    by `tiltlog replay -o` (the default configuration), and a replayed sweep of two."""
    d = tmp_path_factory.mktemp("layout")
    out = {"simulated": d / "sim.mcap", "written": d / "written.mcap"}
    _cli("simulate", "static", "-o", str(out["simulated"]), "--duration", "3")
    _record_with_a_marker(out["written"])
    for name in ("simulated", "written"):
        out[f"{name}, replayed"] = d / f"{name}-replayed.mcap"
        _cli("replay", str(out[name]), "-o", str(out[f"{name}, replayed"]))
    out["sweep"] = d / "sweep.mcap"
    _cli("replay", str(out["written"]), "--q", "0.001,0.01", "-o", str(out["sweep"]))
    return out


def _read(path: Path) -> tuple[dict[str, str], dict[str, list[dict]]]:
    """(topic -> schema name, topic -> every message decoded), with the official reader."""
    schemas: dict[str, str] = {}
    bodies: dict[str, list[dict]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schemas[channel.topic] = summary.schemas[channel.schema_id].name
            bodies[channel.topic] = []
        for _, channel, message in reader.iter_messages():
            bodies[channel.topic].append(json.loads(message.data))
    return schemas, bodies


def _panels(node: dict) -> list[dict]:
    """Every panel of the SDK's layout tree (split, tabs and stack containers, panels)."""
    kind = node["type"]
    if kind == "panel":
        assert {"panelType", "config", "version"} <= node.keys()
        return [node]
    if kind == "split":
        assert node["direction"] in ("row", "column")
        return [p for item in node["items"] for p in _panels(item["content"])]
    if kind == "tabs":
        return [p for tab in node["tabs"] for p in _panels(tab["content"])]
    assert kind == "stack", kind
    return [p for item in node["panels"] for p in _panels(item["panel"])]


def _plotted(doc: dict) -> list[str]:
    return [
        series["value"]
        for panel in _panels(doc["content"])
        if panel["panelType"] == "Plot"
        for series in panel["config"]["paths"]
    ]


def _split(path: str) -> tuple[str, list[str]]:
    """A message path's topic and fields: the topic runs to the first '.' (Foxglove's syntax;
    no tiltlog topic has a dot)."""
    topic, _, fields = path.partition(".")
    return topic, fields.split(".")


def _walk(message: dict, fields: list[str]):
    for name in fields:
        message = message[name]
    return message


def _assert_paths_resolve(path: Path, paths: list[str], *, may_be_empty=frozenset()) -> None:
    """Every path's topic is in the file, and every message of it gives the path a number (or
    null, where its schema allows it): at least one does, unless the topic may be empty."""
    schemas, bodies = _read(path)
    for p in paths:
        topic, fields = _split(p)
        assert topic in schemas, (path.name, p)
        schema = layout.schema(schemas[topic])
        nullable = "null" in schema["properties"][fields[0]]["type"]
        values = [_walk(m, fields) for m in bodies[topic]]
        for v in values:
            number = isinstance(v, (int, float)) and not isinstance(v, bool)
            assert number or (nullable and v is None), (path.name, p, v)
        if topic not in may_be_empty:
            assert any(v is not None for v in values), (path.name, p)


def test_the_sdk_form_is_the_layout_json_foxglove_sdk_documents(tmp_path):
    out = tmp_path / "tiltlog-layout.json"
    _cli("layout", "-o", str(out), "--format", "sdk")
    doc = json.loads(out.read_text())
    assert out.read_text() == foxglove_layout.layout_json(form="sdk")  # the library's text
    # foxglove.layouts.Layout: {"version": 1, "variables", "userScripts", "content"}, the
    # ones that are None left out
    assert doc.keys() == {"version", "content"} and doc["version"] == 1
    panels = _panels(doc["content"])
    kinds = sorted(p["panelType"] for p in panels)
    assert kinds == ["Log", "Plot", "Plot", "Plot", "Table", "ThreeDee"]
    assert all(p["version"] == 1 and p.get("title") for p in panels)


@pytest.mark.parametrize(
    "name", ["simulated", "written", "simulated, replayed", "written, replayed"]
)
def test_every_topic_and_path_of_the_layout_is_in_recorded_and_replayed_files(files, name):
    doc = foxglove_layout.layout_dict()
    schemas, bodies = _read(files[name])
    # Every path gives numbers; a simulated recording has the /markers channel, no markers.
    written = name.startswith("written")
    replay_paths = {s.path for s in foxglove_layout.replay_series()}
    plotted = [p for p in _plotted(doc) if "replayed" in name or p not in replay_paths]
    empty = frozenset() if written else {layout.MARKERS.topic}
    _assert_paths_resolve(files[name], plotted, may_be_empty=empty)
    if "replayed" in name:  # the default replay's topic is the one the layout plots
        assert schemas[foxglove_layout.DEFAULT_REPLAY_TOPIC] == layout.REPLAY_SCHEMA
    else:
        assert foxglove_layout.DEFAULT_REPLAY_TOPIC not in schemas

    by_type = {p["panelType"]: p["config"] for p in _panels(doc["content"])}
    three_d = by_type["ThreeDee"]
    assert three_d["followTf"] == layout.BOARD_FRAME
    assert three_d["followMode"] == "follow-position"  # the board turns on screen
    assert {t: schemas[t] for t in three_d["topics"]} == THREE_D_SCHEMAS
    assert {m["child_frame_id"] for m in bodies[layout.TRANSFORM.topic]} == {three_d["followTf"]}
    frames = {e["frame_id"] for m in bodies[layout.BOARD_SCENE.topic] for e in m["entities"]}
    assert frames == {three_d["followTf"]}
    assert schemas[by_type["Log"]["topicToRender"]] == "foxglove.Log"
    assert bodies[by_type["Log"]["topicToRender"]]
    markers = by_type["Table"]["topicPath"]
    assert schemas[markers] == layout.MARKERS.schema
    if written:
        assert [m["reference_angle_deg"] for m in bodies[markers]] == [30.0]


def test_replay_plots_each_replayed_topic_of_the_file_given(files, tmp_path):
    out = tmp_path / "sweep-layout.json"
    _cli("layout", "-o", str(out), "--replay", str(files["sweep"]), "--format", "sdk")
    doc = json.loads(out.read_text())
    (plot,) = [p for p in _panels(doc["content"]) if p["title"] == "Replayed configurations"]
    replayed = [s for s in plot["config"]["paths"] if s["value"].startswith(layout.REPLAY_PREFIX)]
    schemas, _ = _read(files["sweep"])
    topics = sorted(t for t in schemas if t.startswith(layout.REPLAY_PREFIX))
    assert [_split(s["value"])[0] for s in replayed] == topics
    assert len(topics) == 2
    assert ["q=0.001" in replayed[0]["label"], "q=0.01" in replayed[1]["label"]] == [True, True]
    _assert_paths_resolve(files["sweep"], _plotted(doc))


def _leaves(node) -> list[str]:
    """The panel ids of the app's split tree, left to right, checking each split."""
    if isinstance(node, str):
        return [node]
    assert node.keys() == {"first", "second", "direction", "splitPercentage"}
    assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
    return _leaves(node["first"]) + _leaves(node["second"])


def _width(node, panel_id: str, direction: str) -> float:
    """The share of the whole layout a panel gets along `direction` (1 where it is alone)."""
    if isinstance(node, str):
        return 1.0
    for side, share in (("first", node["splitPercentage"] / 100), ("second", None)):
        if panel_id in _leaves(node[side]):
            share = share if side == "first" else 1 - node["splitPercentage"] / 100
            scale = share if node["direction"] == direction else 1.0
            return scale * _width(node[side], panel_id, direction)
    raise AssertionError(panel_id)


def test_the_default_file_is_the_form_foxglove_imports_with_the_same_panels(tmp_path):
    out = tmp_path / "tiltlog-layout.json"
    _cli("layout", "-o", str(out))
    doc = json.loads(out.read_text())
    assert out.read_text() == foxglove_layout.layout_json()
    # What the app's Layouts → Import from file… reads (and its Export writes).
    assert doc.keys() == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    ids = _leaves(doc["layout"])
    assert sorted(ids) == sorted(doc["configById"]) and len(set(ids)) == len(ids)
    sdk = _panels(foxglove_layout.layout_dict()["content"])
    app_types = {"ThreeDee": "3D", "Log": "RosOut"}
    assert [i.split("!")[0] for i in ids] == [app_types.get(p["panelType"], p["panelType"])
                                              for p in sdk]  # fmt: skip
    for panel_id, panel in zip(ids, sdk):
        config = dict(doc["configById"][panel_id])
        assert config.pop("foxglovePanelTitle") == panel["title"]
        if panel["panelType"] == "Plot":
            assert all(series.pop("enabled") is True for series in config["paths"])
        assert config == panel["config"]
    # The SDK's proportions survive the binary splits: the plots take 3/5 of the width, and
    # the three plots a third of the height each.
    by_title = {doc["configById"][i]["foxglovePanelTitle"]: i for i in ids}
    assert _width(doc["layout"], by_title["Tilt estimates"], "row") == pytest.approx(0.6)
    for title in ("Tilt estimates", "Replayed configurations", "Link health"):
        assert _width(doc["layout"], by_title[title], "column") == pytest.approx(1 / 3, abs=1e-4)
    assert _width(doc["layout"], by_title["Board"], "column") == pytest.approx(0.5)


def test_a_plotted_path_must_be_a_number_of_its_schema():
    assert foxglove_layout.message_path("/link", "tiltlog.LinkStats", "crc_errors") == (
        "/link.crc_errors"
    )
    with pytest.raises(ValueError, match="no numeric field 'label'"):
        foxglove_layout.message_path("/markers", "tiltlog.Marker", "label")
    with pytest.raises(ValueError, match="no numeric field 'angle'"):
        foxglove_layout.message_path("/tilt", "tiltlog.TiltAngles", "angle")


def test_errors_are_one_sentence_and_leave_the_output_as_it_was(files, tmp_path):
    out = tmp_path / "layout.json"
    out.write_text("mine")
    assert_one_sentence_error(run("layout", "-o", str(out)), str(out), "already exists", "--force")
    assert out.read_text() == "mine"
    _cli("layout", "-o", str(out), "--force")
    assert "configById" in json.loads(out.read_text())
    done = run("layout", "-o", str(tmp_path / "x.json"), "--format", "studio")
    assert_one_sentence_error(done, "--format must be app or sdk")
    missing = tmp_path / "nowhere" / "layout.json"
    assert_one_sentence_error(run("layout", "-o", str(missing)), "does not exist")
    unreplayed = files["simulated"]
    done = run("layout", "-o", str(tmp_path / "x.json"), "--replay", str(unreplayed))
    assert_one_sentence_error(done, str(unreplayed), "no /replay/ topics", "tiltlog replay")
    done = run("layout", "-o", str(tmp_path / "x.json"), "--replay", str(tmp_path / "no.mcap"))
    assert_one_sentence_error(done, "does not exist")
    assert not (tmp_path / "x.json").exists()


def test_the_command_line_starts_without_foxglove():
    code = "import sys, tiltlog.cli.app; print('foxglove' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "False", done.stderr
    listed = re.findall(r"^\s{2}(\w+)\s", run("--help").stdout, flags=re.M)
    assert "layout" in listed
