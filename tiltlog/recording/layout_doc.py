"""docs/recording.md's generated tables: topics from tiltlog.recording.layout, fields from
the schemas.

`python -m tiltlog.recording.layout_doc` rewrites the marked sections of docs/recording.md in place;
tests/recording/test_layout_doc.py fails when the doc and the code disagree.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from tiltlog.recording import layout


def topics_table() -> str:
    rows = ["| topic | schema | what it holds |", "|---|---|---|"]
    for t in layout.RECORDED_TOPICS:
        rows.append(f"| `{t.topic}` | `{t.schema}` | {t.description} |")
    rows.append(
        f"| `{layout.REPLAY_PREFIX}<label>` | `{layout.REPLAY_SCHEMA}` | "
        "written by `tiltlog replay -o`: one topic per filter configuration |"
    )
    return "\n".join(rows)


def _type_of(prop: dict) -> str:
    t = prop.get("type", "")
    if isinstance(t, list):
        t = " or ".join(t)
    if prop.get("contentEncoding") == "base64":
        t = "string (base64)"
    if t == "object" and "properties" in prop:
        t = "object {" + ", ".join(prop["properties"]) + "}"
    return t or "see schema"


def fields_table(schema_name: str) -> str:
    schema = layout.schema(schema_name)
    rows = ["| field | type | meaning |", "|---|---|---|"]
    for name, prop in schema["properties"].items():
        rows.append(f"| `{name}` | {_type_of(prop)} | {prop.get('description', '')} |")
    return "\n".join(rows)


def _sections() -> dict[str, str]:
    out = {"topics": topics_table()}
    for name in layout.schema_names():
        if name.startswith("tiltlog."):
            out[f"fields:{name}"] = fields_table(name)
    return out


def render(doc: str) -> str:
    """The doc with every <!-- name --> … <!-- /name --> section regenerated."""
    for name, body in _sections().items():
        pattern = re.compile(
            rf"(<!-- {re.escape(name)} -->\n)(?:.*?\n)?(<!-- /{re.escape(name)} -->)", re.S
        )
        doc = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), doc)
    return doc


def missing_sections(doc: str) -> list[str]:
    return [name for name in _sections() if f"<!-- {name} -->" not in doc]


def main(path: str = "docs/recording.md") -> None:
    doc_path = Path(path)
    doc_path.write_text(render(doc_path.read_text()))
    print(f"rewrote the generated tables of {doc_path}", file=sys.stderr)


if __name__ == "__main__":
    main(*sys.argv[1:])
