"""The real-client harness itself: it runs the real programs, and it can fail."""

from __future__ import annotations

import binascii
import json
import struct
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from tests.helpers import realclients
from tests.helpers.realclients import check_mcap, run_micropython

# ---------------------------------------------------------------------------------------------
# MicroPython

# (format, values): every struct code the firmware may use, little-endian as on the wire.
STRUCT_CASES = [
    ("<bBhH", (-5, 250, -30000, 65000)),
    ("<iIlL", (-(2**31), 2**32 - 1, -7, 7)),
    ("<qQ", (-(2**63), 2**64 - 1)),
    ("<fd", (0.1, -1.0 / 3.0)),  # f rounds 0.1 to float32; must match CPython bit for bit
    ("<4s2s", (b"ab", b"xyz")),  # s pads with NUL / truncates, like CPython
    (">HI", (0x1234, 0xDEADBEEF)),
]
CRC_INPUT = bytes(range(256)) * 3


def test_micropython_struct_and_crc32_match_cpython():
    driver = f"""
import sys, struct, binascii
assert sys.implementation.name == "micropython", sys.implementation
out = bytearray()
for fmt, vals in {STRUCT_CASES!r}:
    out += struct.pack(fmt, *vals)
crc = binascii.crc32({CRC_INPUT!r})
out += struct.pack("<I", crc)
with open("/out.bin", "wb") as f:
    f.write(out)
print("crc", crc)
"""
    res = run_micropython([], driver)
    want = b"".join(struct.pack(fmt, *vals) for fmt, vals in STRUCT_CASES)
    crc = binascii.crc32(CRC_INPUT)
    assert res.out_bytes == want + struct.pack("<I", crc)
    assert res.stdout == f"crc {crc}\n"


def test_micropython_binary_channel_is_byte_exact_and_imports_given_files(tmp_path):
    pkg = tmp_path / "fw"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "framing.py").write_text("def frame(b):\n    return b'\\xaa\\x55' + b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "leaf.py").write_text("VALUE = 7\n")
    single = tmp_path / "single.py"
    single.write_text("NAME = 'single'\n")
    driver = """
import framing, single
from sub import leaf
with open("/out.bin", "wb") as f:
    f.write(framing.frame(bytes(range(256))))
print(single.NAME, leaf.VALUE)
"""
    res = run_micropython([pkg, single], driver)
    assert res.out_bytes == b"\xaa\x55" + bytes(range(256))
    assert res.stdout == "single 7\n"


def test_micropython_without_out_file_returns_empty_bytes():
    assert run_micropython([], "print('hi')").out_bytes == b""


def test_micropython_exception_fails_with_its_traceback(tmp_path):
    mod = tmp_path / "broken.py"
    mod.write_text("def go():\n    return 1 // 0\n")
    with pytest.raises(AssertionError) as exc:
        run_micropython([mod], "import broken\nprint('before')\nbroken.go()\n")
    msg = str(exc.value)
    assert "ZeroDivisionError" in msg
    assert 'File "broken.py", line 2, in go' in msg
    assert 'File "driver.py", line 3' in msg
    assert "before" in msg  # stdout up to the failure is kept for debugging


@pytest.mark.parametrize(("code", "fails"), [("0", False), ("None", False), ("3", True)])
def test_micropython_sys_exit_status(code, fails):
    driver = f"import sys\nsys.exit({code})\n"
    if fails:
        with pytest.raises(AssertionError, match=r"exit 3"):
            run_micropython([], driver)
    else:
        run_micropython([], driver)


def test_micropython_rejects_what_only_cpython_accepts():
    # A CPython-ism the firmware must not use: proves this is not CPython in disguise.
    with pytest.raises(AssertionError, match="has no attribute 'Struct'"):
        run_micropython([], "import struct\nstruct.Struct('<H')\n")


def test_micropython_build_facts_in_readme():
    """The facts tests/js/README.md states about this build; if an upgrade changes one, the
    README (and any firmware test relying on it) must be revisited."""
    driver = """
import sys, time, struct, json
facts = {
    "float64": 1.0 + 2**-30 != 1.0,
    "ticks_period": time.ticks_add(0, -1) + 1,
    "maxsize": sys.maxsize,
    "s": struct.pack("<3s", b"abcdef") + struct.pack("<3s", b"a"),
}
try:
    import machine
    facts["machine"] = True
except ImportError:
    facts["machine"] = False
facts["s"] = facts["s"].hex()
print(json.dumps(facts))
"""
    facts = json.loads(run_micropython([], driver).stdout)
    assert facts == {
        "float64": True,  # NOT like the RP2040 port, whose floats are float32
        "ticks_period": 2**30,  # same as rp2
        "maxsize": 2**31 - 1,  # 32-bit like the RP2040
        "s": b"abca\x00\x00".hex(),
        "machine": False,
    }


# ---------------------------------------------------------------------------------------------
# MCAP as Foxglove reads it

SAMPLE_SCHEMA_2020 = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "properties": {"seq": {"type": "integer"}, "pitch_deg": {"type": "number"}},
    "required": ["seq", "pitch_deg"],
    "additionalProperties": False,
}
SAMPLE_SCHEMA_07 = {**SAMPLE_SCHEMA_2020, "$schema": "http://json-schema.org/draft-07/schema#"}
# What a writer might embed for foxglove.Log: permissive, so only the official schema can object.
LOOSE_SCHEMA = {"type": "object"}
GOOD_LOG = {
    "timestamp": {"sec": 1, "nsec": 5},
    "level": 2,
    "message": "started",
    "name": "tiltlog",
    "file": "recorder.py",
    "line": 1,
}


def write_mcap(
    path: Path,
    samples: list[dict],
    logs: list[dict],
    sample_schema: dict = SAMPLE_SCHEMA_2020,
    use_chunking: bool = True,
) -> Path:
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, use_chunking=use_chunking)
        w.start(profile="", library="tiltlog-test")
        sid = w.register_schema("tiltlog.Sample", "jsonschema", json.dumps(sample_schema).encode())
        samples_ch = w.register_channel("/imu/sample", "json", sid)
        lid = w.register_schema("foxglove.Log", "jsonschema", json.dumps(LOOSE_SCHEMA).encode())
        log_ch = w.register_channel("/log", "json", lid)
        for i, s in enumerate(samples):
            t = 1_000_000_000 + i * 10_000_000
            w.add_message(samples_ch, log_time=t, publish_time=t, data=json.dumps(s).encode())
        for i, m in enumerate(logs):
            t = 1_000_000_000 + i
            w.add_message(log_ch, log_time=t, publish_time=t, data=json.dumps(m).encode())
        w.add_metadata("experiment", {"operator": "ada", "rate_hz": "100"})
        w.add_attachment(0, 0, "cal.json", "application/json", b"{}")
        w.finish()
    return path


@pytest.mark.parametrize("schema", [SAMPLE_SCHEMA_2020, SAMPLE_SCHEMA_07], ids=["2020-12", "07"])
def test_check_mcap_reads_zstd_chunks_channels_and_metadata(tmp_path, schema):
    samples = [{"seq": i, "pitch_deg": i * 0.5} for i in range(50)]
    path = write_mcap(tmp_path / "ok.mcap", samples, [GOOD_LOG], sample_schema=schema)
    with path.open("rb") as f:  # the fixture really is what the test claims: zstd chunks
        chunks = make_reader(f).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {"zstd"}

    report = check_mcap(path)
    assert report["errors"] == []
    assert report["library"] == "tiltlog-test"
    assert report["messageCount"] == 51
    by_topic = {c["topic"]: c for c in report["channels"]}
    assert by_topic["/imu/sample"] == {
        "id": by_topic["/imu/sample"]["id"],
        "topic": "/imu/sample",
        "messageEncoding": "json",
        "schemaName": "tiltlog.Sample",
        "schemaEncoding": "jsonschema",
        "count": 50,
    }
    assert by_topic["/log"]["count"] == 1
    assert report["metadata"] == [
        {"name": "experiment", "metadata": {"operator": "ada", "rate_hz": "100"}}
    ]
    assert report["attachments"] == 1
    assert report["statistics"]["messageCount"] == 51
    assert report["statistics"]["messageStartTime"] == 1_000_000_000


def test_check_mcap_reports_schema_violation(tmp_path):
    samples = [{"seq": 0, "pitch_deg": 1.0}, {"seq": "one", "pitch_deg": 2.0}]
    path = write_mcap(tmp_path / "bad.mcap", samples, [])
    with pytest.raises(AssertionError) as exc:
        check_mcap(path)
    msg = str(exc.value)
    assert "1 error(s)" in msg
    assert "/imu/sample" in msg and "/seq must be integer" in msg
    assert "1010000000" in msg  # log time of the offending message


def test_check_mcap_checks_official_foxglove_schema(tmp_path):
    bad_log = {**GOOD_LOG, "level": 9}  # fine for the loose embedded schema, not for Foxglove
    del bad_log["file"]
    path = write_mcap(tmp_path / "badlog.mcap", [], [bad_log])
    assert check_mcap(path, foxglove_schemas=False)["errors"] == []
    with pytest.raises(AssertionError) as exc:
        check_mcap(path, foxglove_schemas=True)
    msg = str(exc.value)
    assert '"source": "foxglove"' in msg
    assert "must have required property 'file'" in msg
    assert "/level must be equal to constant" in msg


def test_check_mcap_rejects_truncated_file(tmp_path):
    path = write_mcap(tmp_path / "t.mcap", [{"seq": 1, "pitch_deg": 0.0}], [GOOD_LOG])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])
    with pytest.raises(AssertionError, match='"source": "reader"'):
        check_mcap(path)


def test_check_mcap_flags_file_without_chunk_index(tmp_path):
    # Unchunked: the summary counts the messages but the indexed reader finds none of them,
    # so Foxglove would show an empty recording.
    samples = [{"seq": i, "pitch_deg": 0.0} for i in range(3)]
    path = write_mcap(tmp_path / "flat.mcap", samples, [], use_chunking=False)
    with pytest.raises(AssertionError, match="statistics say 3 messages, read 0"):
        check_mcap(path)


def test_missing_node_modules_fails_with_install_hint(monkeypatch, tmp_path):
    monkeypatch.setattr(realclients, "NODE_MODULES", tmp_path / "node_modules")
    with pytest.raises(AssertionError, match="run scripts/install_js.sh"):
        run_micropython([], "print(1)")
