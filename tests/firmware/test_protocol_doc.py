"""docs/protocol.md against firmware/binary_protocol.py: the tables can't drift from the code."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from tiltlog.firmware import binary_protocol as bp

DOC = (Path(__file__).resolve().parents[2] / "docs" / "protocol.md").read_text()

STRUCT_TYPES = {"B": "u8", "b": "i8", "H": "u16", "h": "i16", "I": "u32", "i": "i32", "f": "f32"}
LAYOUTS = {
    "HELLO": (bp.HELLO_FMT, bp.HELLO_FIELDS, bp.HELLO_SIZE, bp.HELLO),
    "SAMPLE": (bp.SAMPLE_FMT, ("t_us", "raw", "angle"), bp.SAMPLE_SIZE, bp.SAMPLE),
    "STATUS": (bp.STATUS_FMT, bp.STATUS_FIELDS, bp.STATUS_SIZE, bp.STATUS),
    "TRUTH": (bp.TRUTH_FMT, bp.TRUTH_FIELDS, bp.TRUTH_SIZE, bp.TRUTH),
}


def table_rows(name: str) -> list[list[str]]:
    m = re.search(rf"<!-- fields:{name} -->\n(.*?)<!-- /fields:{name} -->", DOC, re.S)
    assert m, f"docs/protocol.md has no fields:{name} table"
    rows = [
        [cell.strip() for cell in line.strip().strip("|").split("|")]
        for line in m.group(1).strip().splitlines()
    ]
    return [r for r in rows[2:]]  # after the header and the |---| line


def expected_rows(fmt: str) -> list[tuple[int, str]]:
    """(offset, doc type) per field of a little-endian struct format."""
    rows = []
    offset = 0
    for count, code in re.findall(r"(\d*)([a-zA-Z])", fmt.lstrip("<")):
        n = int(count or 1)
        if code == "s":
            rows.append((offset, f"{n} bytes"))
            offset += n
            continue
        for _ in range(n):
            rows.append((offset, STRUCT_TYPES[code]))
            offset += struct.calcsize("<" + code)
    return rows


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_field_table_matches_the_format(name):
    fmt, fields, size, _ = LAYOUTS[name]
    rows = table_rows(name)
    assert [r[2] for r in rows] == list(fields), "field names / order"
    expected = expected_rows(fmt)
    assert [int(r[0]) for r in rows] == [off for off, _ in expected], "offsets"
    doc_types = [r[1] for r in rows]
    if name == "SAMPLE":  # the raw block is documented as what it holds: 7 big-endian int16
        assert doc_types[1] == "7 × i16 **big-endian**" and bp.RAW_FMT == ">7h"
        doc_types[1] = "14 bytes"
    assert doc_types == [t for _, t in expected], "types"
    assert struct.calcsize(fmt) == size


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_heading_states_type_code_and_size(name):
    _, _, size, code = LAYOUTS[name]
    assert re.search(rf"^### {name} \(0x{code:02X}\), {size} bytes", DOC, re.M), name


def test_sample_frame_size_in_the_heading():
    assert f"{bp.SAMPLE_SIZE} bytes ({bp.SAMPLE_FRAME_SIZE}-byte frame)" in DOC
    assert bp.SAMPLE_FRAME_SIZE == bp.OVERHEAD + bp.SAMPLE_SIZE


def type_table(header: str) -> dict[str, int]:
    """name -> code from the table whose header line is `header`."""
    lines = DOC.splitlines()
    start = lines.index(header) + 2
    out = {}
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        out[cells[1]] = int(cells[0], 16)
    return out


def test_frame_type_tables_match_the_constants():
    board = type_table("| type | name | payload |")
    assert board == {n: getattr(bp, n) for n in board}
    assert set(board) == {"HELLO", "SAMPLE", "STATUS", "ACK", "ERROR", "LOG", "TRUTH"}
    cmds = type_table("| type | name | payload | effect |")
    assert cmds == {n: getattr(bp, n) for n in cmds}
    assert len(cmds) == 7 and all(n.startswith("CMD_") for n in cmds)
    assert all(bp.FRAME_NAMES[code] == name for name, code in {**board, **cmds}.items())


def test_framing_numbers_match():
    assert "`A5 5A`" in DOC and bp.SYNC == b"\xa5\x5a"
    assert f"Overhead is {bp.OVERHEAD} bytes; the largest frame is {bp.MAX_FRAME} bytes" in DOC
    assert bp.MAX_FRAME == bp.OVERHEAD + bp.MAX_PAYLOAD == 265


def test_ack_error_log_layouts_and_codes_match():
    assert struct.calcsize(bp.ACK_FMT) == bp.ACK_SIZE == 3
    assert struct.calcsize(bp.ERROR_FMT) == bp.ERROR_SIZE == 4
    assert "ACK (0x04), 3 bytes; ERROR (0x05), 4 bytes + text; LOG (0x06), 1 byte + text" in DOC
    codes = (
        "(1 unknown command, 2 payload of the wrong length, 3 value out of range, 4 sensor error)"
    )
    assert codes in " ".join(DOC.split())
    assert (bp.ERR_UNKNOWN_COMMAND, bp.ERR_BAD_PAYLOAD, bp.ERR_BAD_VALUE, bp.ERR_SENSOR) == (
        1,
        2,
        3,
        4,
    )
    levels = "1 debug, 2 info, 3 warning, 4 error"
    assert levels in DOC
    assert (bp.LOG_DEBUG, bp.LOG_INFO, bp.LOG_WARNING, bp.LOG_ERROR) == (1, 2, 3, 4)


def test_command_payloads_match():
    assert "| 0x83 | CMD_SET_RATE | u16 Hz, 1–1000 |" in DOC and bp.SET_RATE_FMT == "<H"
    assert (bp.MIN_RATE_HZ, bp.MAX_RATE_HZ) == (1, 1000)
    assert "| 0x84 | CMD_SET_FILTER | 3 × f32" in DOC and bp.SET_FILTER_FMT == "<fff"
    assert "| 0x85 | CMD_CALIBRATE | u16 samples |" in DOC and bp.CALIBRATE_FMT == "<H"
