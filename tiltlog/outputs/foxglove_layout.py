"""`tiltlog layout`: a Foxglove layout for tiltlog recordings (docs/foxglove.md).

Built with foxglove-sdk's `foxglove.layouts` (imported by the functions that use it, so the
command line starts without it) and returned as JSON text; the command writes it. Two forms
of the same layout: the SDK's own (`{"version": 1, "content": …}`), which the SDK's notebook
and embedded viewers load, and the form the Foxglove app exports and imports (Layouts →
Import from file…: `configById` and a binary split tree), converted from the first by
app_layout(), because the app's importer reads only its own. Every topic
comes from tiltlog.recording.layout, and every plotted message path is checked against its
topic's JSON schema as the layout is built: a renamed field fails here, not silently in
Foxglove's Plot panel.

Foxglove's message paths cannot name topics by a pattern, so the replayed configurations
(/replay/<label>, one topic each) are plotted one series per topic: those of a replayed file
given to `--replay`, or else the one topic `tiltlog replay -o` writes for its default, one
Kalman configuration.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tiltlog.errors import RecordingError
from tiltlog.recording import layout
from tiltlog.recording.layout import Topic

# What `tiltlog replay -o` names the topic of one Kalman configuration, its default
# (tiltlog.outputs.replay_mcap.replay_topics); tests/outputs/test_foxglove_layout.py replays a
# recording and finds it there.
DEFAULT_REPLAY_TOPIC = layout.replay_topic("kalman")
REPLAY_FIELD = "angle_deg"

# The 3D view: the board is 51 mm long (tiltlog.recording.messages.BOARD_SIZE_M), so the
# camera starts a quarter of a metre away, with a near plane close enough not to cut it
# (Foxglove's default, 0.5 m, would hide the whole board).
CAMERA_DISTANCE_M = 0.25
CAMERA_NEAR_M = 0.005
GRID_SIZE_M = 0.2  # 20 cm of 2 cm squares in the world frame: the level the board tilts from
FRAME_AXIS_SIZE_M = 0.01  # /tf's own frame axes, kept shorter than the board's arrows


@dataclass(frozen=True)
class Series:
    """One plotted line: a message path and its legend."""

    path: str
    label: str
    dashed: bool = False
    step: bool = False  # held until the next message: a reference angle holds until the next


def message_path(topic: str, schema_name: str, field: str) -> str:
    """`/topic.field`, once the schema says field is a number (or null) in every message."""
    prop = layout.schema(schema_name).get("properties", {}).get(field)
    kinds = prop.get("type") if prop else None
    kinds = {kinds} if isinstance(kinds, str) else set(kinds or ())
    if not kinds & {"number", "integer"} or kinds - {"number", "integer", "null"}:
        raise ValueError(f"{schema_name} has no numeric field {field!r} to plot from {topic}.")
    return f"{topic}.{field}"


def _path(topic: Topic, field: str) -> str:
    return message_path(topic.topic, topic.schema, field)


def estimate_series() -> list[Series]:
    """/tilt's three estimates, the simulator's truth and the markers' reference angles."""
    return [
        Series(_path(layout.TILT, "angle_acc_deg"), "accelerometer"),
        Series(_path(layout.TILT, "angle_gyro_deg"), "gyro (integrated)"),
        Series(_path(layout.TILT, "angle_board_kalman_deg"), "board Kalman"),
        Series(_path(layout.TRUTH, "angle_deg"), "truth (simulator)", dashed=True),
        Series(_path(layout.MARKERS, "reference_angle_deg"), "reference (markers)", step=True),
    ]


def link_series() -> list[Series]:
    """/link's counters of what the link lost or rejected (all zero on a healthy link)."""
    labels = {
        "loss_percent": "loss %",
        "frames_lost": "frames lost",
        "crc_errors": "CRC errors",
        "resets": "board resets",
        "bytes_discarded": "bytes discarded",
    }
    return [Series(_path(layout.LINK, field), label) for field, label in labels.items()]


def replay_series(topics: Sequence[tuple[str, str]] | None = None) -> list[Series]:
    """One series per replayed (topic, label) — by default the one topic of a default replay
    — with the board's Kalman and the truth to compare against."""
    if topics is None:
        topics = [(DEFAULT_REPLAY_TOPIC, "replayed Kalman (default configuration)")]
    series = [Series(message_path(t, layout.REPLAY_SCHEMA, REPLAY_FIELD), label)
              for t, label in topics]  # fmt: skip
    return series + [
        Series(_path(layout.TILT, "angle_board_kalman_deg"), "board Kalman", dashed=True),
        Series(_path(layout.TRUTH, "angle_deg"), "truth (simulator)", dashed=True),
    ]


def replayed_topics(path: Path | str) -> list[tuple[str, str]]:
    """(topic, label) of every /replay/ topic of a replayed file, the label its filter and
    configuration (the channel's metadata); RecordingError if it has none."""
    from tiltlog.recording.reader import open_recording

    recording = open_recording(path)
    scan = recording.scan
    topics = []
    for channel in sorted(scan.channels.values(), key=lambda c: c.topic):
        schema = scan.schemas.get(channel.schema_id)
        replayed = channel.topic.startswith(layout.REPLAY_PREFIX)
        if not replayed or schema is None or schema.name != layout.REPLAY_SCHEMA:
            continue
        meta = dict(channel.metadata)
        label = " ".join(v for v in (meta.get("filter"), meta.get("config")) if v)
        topics.append((channel.topic, label or channel.topic))
    if not topics:
        raise RecordingError(
            f"{recording.path} has no {layout.REPLAY_PREFIX} topics to plot; give --replay a "
            "file that `tiltlog replay FILE -o OUT.mcap` wrote."
        )
    return topics


def build_layout(replay_topics: Sequence[tuple[str, str]] | None = None):
    """The layout as a foxglove.layouts.Layout: the plots on the left (estimates, replayed
    configurations, link health, time-synced), the board in 3D, the log and the markers on
    the right."""
    import foxglove.layouts as fl

    def plot(title: str, series: list[Series], y_label: str):
        paths = [
            fl.PlotSeries(
                value=s.path,
                label=s.label,
                line_style="dashed" if s.dashed else None,
                line_interpolation="step" if s.step else None,
            )
            for s in series
        ]
        config = fl.PlotConfig(paths=paths, is_synced=True, show_legend=True, y_axis_label=y_label)
        return fl.PlotPanel(title=title, config=config)

    three_d = fl.ThreeDeePanel(
        title="Board",
        config=fl.ThreeDeeConfig(
            # follow-position keeps the camera on the board without turning with it: the board
            # tilts on screen (follow-pose would hold it still and tilt the world instead).
            follow_tf=layout.BOARD_FRAME,
            follow_mode="follow-position",
            fixed_frame=layout.WORLD_FRAME,
            camera_state=fl.ThreeDeeCameraState(
                distance=CAMERA_DISTANCE_M,
                near=CAMERA_NEAR_M,
                far=100.0,
                perspective=True,
                phi=60.0,
                theta_offset=30.0,
                fovy=45.0,
            ),
            topics={
                layout.BOARD_SCENE.topic: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                layout.TRANSFORM.topic: fl.BaseRendererBaseSettings(visible=True),
            },
            transforms={
                f"frame:{frame}": fl.BaseRendererLayerSettingsTransform(visible=True)
                for frame in (layout.WORLD_FRAME, layout.BOARD_FRAME)
            },
            layers={
                "grid": fl.BaseRendererGridLayerSettings(
                    instance_id="grid",
                    label="Grid",
                    visible=True,
                    frame_id=layout.WORLD_FRAME,
                    size=GRID_SIZE_M,
                    divisions=10,
                    line_width=1.0,
                )
            },
            scene=fl.BaseRendererSceneSettings(
                transforms=fl.BaseRendererTransforms(axis_size=FRAME_AXIS_SIZE_M)
            ),
        ),
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(content=plot("Tilt estimates", estimate_series(), "degrees")),
            fl.SplitItem(
                content=plot("Replayed configurations", replay_series(replay_topics), "degrees")
            ),
            fl.SplitItem(content=plot("Link health", link_series(), "count, %")),
        ],
    )
    side = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(proportion=2, content=three_d),
            fl.SplitItem(
                content=fl.LogPanel(
                    title="Log", config=fl.LogConfig(topic_to_render=layout.LOG.topic)
                )
            ),
            fl.SplitItem(
                content=fl.TablePanel(
                    title="Markers", config=fl.TableConfig(topic_path=layout.MARKERS.topic)
                )
            ),
        ],
    )
    content = fl.SplitContainer(
        direction="row",
        items=[fl.SplitItem(proportion=3, content=plots), fl.SplitItem(proportion=2, content=side)],
    )
    return fl.Layout(content=content)


def layout_dict(replay_topics: Sequence[tuple[str, str]] | None = None) -> dict:
    """The layout as the SDK serialises it: {"version": 1, "content": …}."""
    return json.loads(build_layout(replay_topics).to_json())


FORMATS = ("app", "sdk")  # app: what Foxglove's Import from file reads; sdk: foxglove.layouts'

# The app names two panel types differently from the SDK's layout schema.
_APP_PANEL_TYPES = {"ThreeDee": "3D", "Log": "RosOut"}


def app_layout(sdk: dict) -> dict:
    """The SDK's layout in the Foxglove app's own import/export form: every panel's config
    under an id "<Type>!<n>" in configById (its title as foxglovePanelTitle), and the splits
    as the app's binary tree (first, second, direction, splitPercentage): a split of n items
    becomes the first item beside a split of the other n - 1, sized by their proportions."""
    config_by_id: dict[str, dict] = {}

    def panel(node: dict) -> str:
        kind = _APP_PANEL_TYPES.get(node["panelType"], node["panelType"])
        panel_id = f"{kind}!tiltlog{len(config_by_id) + 1}"
        config = dict(node.get("config") or {})
        if node.get("title"):
            config["foxglovePanelTitle"] = node["title"]
        if node["panelType"] == "Plot":  # the app draws only the series marked enabled
            config["paths"] = [{"enabled": True, **series} for series in config["paths"]]
        config_by_id[panel_id] = config
        return panel_id

    def tree(node: dict):
        if node["type"] == "panel":
            return panel(node)
        if node["type"] != "split":
            raise ValueError(f"app_layout converts panels and splits, not {node['type']!r}.")
        return split(node["direction"], node["items"])

    def split(direction: str, items: list[dict]):
        if len(items) == 1:
            return tree(items[0]["content"])
        weights = [float(item.get("proportion", 1)) for item in items]
        return {
            "first": tree(items[0]["content"]),
            "second": split(direction, items[1:]),
            "direction": direction,
            "splitPercentage": round(100 * weights[0] / sum(weights), 3),
        }

    mosaic = tree(sdk["content"])
    return {
        "configById": config_by_id,
        "globalVariables": dict(sdk.get("variables") or {}),
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": mosaic,
    }


def layout_json(
    replay_topics: Sequence[tuple[str, str]] | None = None, *, form: str = "app"
) -> str:
    """The layout file's text (indented, for a person who opens it), in the app's form or
    the SDK's (FORMATS)."""
    if form not in FORMATS:
        raise ValueError(f"form must be one of {FORMATS}, not {form!r}.")
    doc = layout_dict(replay_topics)
    return json.dumps(app_layout(doc) if form == "app" else doc, indent=2) + "\n"
