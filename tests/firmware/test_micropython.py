"""The firmware under the real MicroPython interpreter (wasm build, via tests.helpers.realclients).

The same scenario (tests/firmware/scenario.py) with the same fakes (tests/firmware/fakes.py)
runs under MicroPython and under CPython; the board's bytes must be identical and must decode
to exactly the values the fake sensor produced.
"""

from __future__ import annotations

import struct
from functools import cache
from pathlib import Path

from tests.firmware import fakes, scenario, streams
from tests.helpers.realclients import run_micropython
from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware import main

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
FILES = [REPO / "firmware", HERE / "fakes.py", HERE / "scenario.py"]

DRIVER = """
import main, binary_protocol as bp, fakes, scenario
out, counters, served = scenario.run(main, bp, fakes)
print("COUNTERS", repr(counters))
print("SERVED", repr(served))
times, overruns = scenario.run_loop(main, fakes, 40)
print("LOOP", repr(times), overruns)
with open("/out.bin", "wb") as f:
    f.write(out)
"""


@cache
def micropython_session():
    result = run_micropython(FILES, DRIVER, timeout=120)
    lines = dict(line.split(" ", 1) for line in result.stdout.splitlines() if " " in line)
    return result.out_bytes, lines


@cache
def cpython_session():
    return scenario.run(main, bp, fakes)


def test_micropython_bytes_are_identical_to_cpython():
    mp_out, lines = micropython_session()
    cp_out, counters, served = cpython_session()
    assert len(mp_out) > 300 * bp.SAMPLE_FRAME_SIZE
    assert mp_out == cp_out
    assert lines["COUNTERS"] == repr(counters)
    assert lines["SERVED"] == repr(served)


def test_micropython_stream_decodes_to_the_fake_sensor_values():
    mp_out, _ = micropython_session()
    _, _, served = cpython_session()
    frames = streams.split_frames(mp_out)
    # HELLO first with seq 0, then every frame numbered one after another.
    assert frames[0][0] == bp.HELLO and frames[0][1] == 0
    assert [seq for _, seq, _ in frames] == list(range(len(frames)))
    hello = bp.unpack_hello(frames[0][2])
    assert hello["uid"] == b"tiltlog!" and hello["sample_rate_hz"] == 200
    samples = [bp.unpack_sample(p) for _, _, p in streams.of_type(frames, bp.SAMPLE)]
    # The calibration reads come first (scenario.CALIB, then 16 more later): every SAMPLE is
    # exactly one served read, in order, and no failed read produced a sample.
    sample_reads = [k for k in served if k >= scenario.CALIB]
    calib2 = [k for k in sample_reads if fakes.raw_values(k) not in [s[1] for s in samples]]
    assert len(calib2) == 16  # CMD_CALIBRATE 16
    expected = [fakes.raw_values(k) for k in sample_reads if k not in calib2]
    assert [raw for _, raw, _ in samples] == expected
    assert not set(scenario.FAIL_READS) & set(served)
    # Kalman angles: the board's f32 output is the literal equations' result, exactly.
    pairs = streams.replay_angles(frames)
    assert len(pairs) == len(samples)
    assert all(board == mine for board, mine in pairs)


def test_micropython_answers_commands_fed_through_the_port():
    mp_out, _ = micropython_session()
    frames = streams.split_frames(mp_out)
    acks = [struct.unpack(bp.ACK_FMT, p) for _, _, p in streams.of_type(frames, bp.ACK)]
    errors = [
        (struct.unpack_from(bp.ERROR_FMT, p), bp.unpack_text(p, bp.ERROR_SIZE))
        for _, _, p in streams.of_type(frames, bp.ERROR)
    ]
    host_seqs = {}
    for _, cmds in scenario.commands(bp):
        for c in cmds:
            c = c[c.index(bp.SYNC) :]
            host_seqs[struct.unpack_from("<H", c, 4)[0]] = c[3]
    assert [a[0] for a in acks] == [
        bp.CMD_START,
        bp.CMD_SET_RATE,
        bp.CMD_SET_FILTER,
        bp.CMD_GET_INFO,
        bp.CMD_CALIBRATE,
        bp.CMD_SET_RATE,
        bp.CMD_STOP,
        bp.CMD_EXIT,
    ]
    assert all(host_seqs[seq] == ftype for ftype, seq in acks)  # each ACK echoes its command
    codes = [(e[0][0], e[0][2]) for e in errors]
    assert codes == [
        (bp.CMD_SET_RATE, bp.ERR_BAD_PAYLOAD),
        (bp.CMD_SET_RATE, bp.ERR_BAD_VALUE),
        (0x99, bp.ERR_UNKNOWN_COMMAND),
        (bp.CMD_SET_FILTER, bp.ERR_BAD_VALUE),
    ]
    assert "2-byte payload, got 1" in errors[0][1]
    # SET_RATE is followed by a HELLO with the new rate; the SAMPLE clock then ticks at it.
    rates = [bp.unpack_hello(p)["sample_rate_hz"] for _, _, p in streams.of_type(frames, bp.HELLO)]
    assert rates == [
        200,
        500,
        500,
        500,
        500,
        1000,
    ]  # start, SET_RATE, SET_FILTER, INFO, CAL, SET_RATE
    logs = [bp.unpack_text(p, 1) for _, _, p in streams.of_type(frames, bp.LOG)]
    assert logs == [
        "I2C read failed (errno 5): 1 failed reads so far",
        "I2C read failed (errno 5): 4 failed reads so far",
    ]


def test_micropython_run_loop_keeps_a_fixed_rate():
    _, lines = micropython_session()
    times, overruns = scenario.run_loop(main, fakes, 40)
    assert lines["LOOP"] == f"{times!r} {overruns}"
    diffs = {b - a for a, b in zip(times, times[1:])}
    assert diffs == {1000} and overruns == 0 and len(times) == 40


def test_micropython_fake_clock_matches_the_real_ticks_arithmetic():
    driver = """
import time, fakes
c = fakes.FakeClock()
P = 1 << 30
cases = [(0, 1), (1, 0), (0, P - 1), (P - 1, 0), (5, P // 2 + 5), (P // 2, 0), (123, 456)]
for a, b in cases:
    assert c.ticks_diff(a, b) == time.ticks_diff(a, b), (a, b)
    for d in (-1, 1, P // 2 - 1, -(P // 2) + 1):
        assert c.ticks_add(a, d) == time.ticks_add(a, d), (a, d)
print("ok", time.ticks_add(0, -1) + 1)
"""
    result = run_micropython([HERE / "fakes.py"], driver)
    assert result.stdout.split() == ["ok", str(fakes.TICKS_PERIOD)]


def test_micropython_finds_ctrl_c_twice_in_bytes_and_bytearrays_as_cpython_does():
    # MicroPython's bytearray has no `int in`: the rule must be a plain loop to run there.
    cases = [(b"ab\x03\x03cd", -1), (b"\x03x", 3), (b"x\x03", 3), (b"", 3), (b"\x03\x03", -1)]
    driver = "import binary_protocol as bp\n" + "".join(
        f"print(bp.after_ctrl_c_twice({data!r}, {prev}),"
        f" bp.after_ctrl_c_twice(bytearray({data!r}), {prev}))\n"
        for data, prev in cases
    )
    result = run_micropython([REPO / "firmware" / "binary_protocol.py"], driver)
    expected = [f"{bp.after_ctrl_c_twice(d, p)} {bp.after_ctrl_c_twice(d, p)}" for d, p in cases]
    assert result.stdout.splitlines() == expected


HEAP_DRIVER = """
import gc, main, fakes, scenario
for rate, jitter, warmup in ((100, 0, 1500), (1000, 0, 10000), (1000, 5, 2000)):
    heap = scenario.heap_per_sample(main, fakes, gc, 1000, warmup, rate, jitter)
    print("HEAP", rate, jitter, heap)
"""


@cache
def heap_per_sample():
    """{(rate Hz, jitter us): heap bytes per SAMPLE} under real MicroPython (wasm build)."""
    result = run_micropython(FILES, HEAP_DRIVER, timeout=300)
    heap = {}
    for line in result.stdout.splitlines():
        _, rate, jitter, value = line.split()
        heap[int(rate), int(jitter)] = float(value)
    return heap


def test_micropython_step_allocates_at_most_200_bytes_per_sample_at_a_fixed_rate():
    # The wasm build is 32-bit like the RP2040, with the same 16-byte heap blocks: a float is
    # one block in both. The firmware before issue 13 allocated 723-726 B per sample here (a
    # float per operation of the filter, a 7-tuple per read, views and long ints per frame).
    # At a fixed rate (dt repeats: the simulator, and a board sampling on the tick) the
    # filter's covariance settles and update() reuses it; what is left is the measurement
    # update's 8 floats, the accelerometer angle's 2 and the CRC's long int.
    heap = heap_per_sample()
    assert heap[100, 0] <= 200
    assert heap[1000, 0] <= 200


def test_micropython_step_allocates_less_than_before_when_dt_varies():
    # 0-5 us of wake-up lateness, as run() has on the board, makes dt differ from sample to
    # sample, so the covariance never repeats: its 21 float operations allocate every sample
    # (535 B measured, 722 B before: the rest of the savings hold). Below this needs the
    # covariance in compiled code: bytecode boxes every float result on the heap.
    assert heap_per_sample()[1000, 5] <= 560


PORT_DRIVER = """
import gc, io, select, main

class Stream(io.IOBase):
    # A stream select.poll() can watch (ioctl MP_STREAM_POLL), like the board's USB stdio.
    def __init__(self, data=b""):
        self.data = data
        self.pos = 0
        self.writable = True
        self.written = 0

    def ioctl(self, req, arg):
        if req != 3:
            return 0
        ready = 0
        if self.pos < len(self.data):
            ready |= arg & select.POLLIN
        if self.writable:
            ready |= arg & select.POLLOUT
        return ready

    def read(self, n):
        chunk = self.data[self.pos : self.pos + n]
        self.pos += len(chunk)
        return chunk

    def write(self, buf):
        self.written += len(buf)
        return len(buf)

def per_call(f, n=100):
    gc.collect()
    gc.disable()
    before = gc.mem_alloc()
    for _ in range(n):
        f()
    used = gc.mem_alloc() - before
    gc.enable()
    return used / n

stdin = Stream(b"ab\\x03\\x03\\x01rest")
stdout = Stream()
port = main.BoardPort(stdin, stdout)
frame = bytearray(32)
print("WRITE", port.write(frame), per_call(lambda: port.write(frame)), stdout.written)
stdout.writable = False
print("BLOCKED", port.write(frame), per_call(lambda: port.write(frame)))
print("READ", port.read(), port.read(), port.read())
print("IDLE", per_call(port.read))
"""


def test_micropython_board_port_polls_without_allocating():
    result = run_micropython([REPO / "firmware"], PORT_DRIVER)
    lines = dict(line.split(" ", 1) for line in result.stdout.splitlines())
    # Written while the host reads, 0 bytes of heap per write; None (dropped) when it would block.
    assert lines["WRITE"] == f"32 0.0 {32 * 101}"
    assert lines["BLOCKED"] == "None 0.0"
    # Input stops right after Ctrl-C twice, leaving the rest for the REPL; then nothing.
    assert lines["READ"] == "b'ab\\x03\\x03' b'\\x01rest' None"
    assert lines["IDLE"] == "0.0"  # an idle read, every loop iteration: no heap either
