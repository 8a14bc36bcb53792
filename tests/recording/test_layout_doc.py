"""docs/recording.md's tables are generated from tiltlog.recording.layout and the schemas:
no drift."""

from pathlib import Path

from tiltlog.recording import layout
from tiltlog.recording.layout_doc import fields_table, missing_sections, render, topics_table

DOC = Path(__file__).resolve().parents[2] / "docs" / "recording.md"


def test_recording_doc_matches_the_code():
    doc = DOC.read_text()
    assert missing_sections(doc) == []
    stale = "docs/recording.md is stale: run python -m tiltlog.recording.layout_doc"
    assert render(doc) == doc, stale
    assert topics_table() in doc
    assert fields_table("tiltlog.ImuSample") in doc
    assert "`/imu/frames` | `tiltlog.FrameBatch`" in doc


def test_every_recorded_topic_has_a_shipped_schema():
    names = set(layout.schema_names())
    for topic in layout.RECORDED_TOPICS:
        assert topic.schema in names
        assert layout.schema(topic.schema)["title"] == topic.schema
    assert layout.REPLAY_SCHEMA in names
