"""Host → board command frames (tiltlog.wire.commands): the board's own parser reads each one
as sent, and none ever holds the 03 03 that would drop the board to the REPL."""

from __future__ import annotations

import struct

import pytest

from tiltlog.firmware import binary_protocol as bp
from tiltlog.wire.commands import CommandEncoder

COMMANDS = {
    "start": ((), bp.CMD_START, b""),
    "stop": ((), bp.CMD_STOP, b""),
    "get_info": ((), bp.CMD_GET_INFO, b""),
    "exit_to_repl": ((), bp.CMD_EXIT, b""),
    "set_rate": ((500,), bp.CMD_SET_RATE, struct.pack(bp.SET_RATE_FMT, 500)),
    "set_filter": (
        (0.002, 0.001, 0.05),
        bp.CMD_SET_FILTER,
        struct.pack(bp.SET_FILTER_FMT, 0.002, 0.001, 0.05),
    ),
    "calibrate": ((200,), bp.CMD_CALIBRATE, struct.pack(bp.CALIBRATE_FMT, 200)),
}


@pytest.mark.parametrize("name", COMMANDS)
def test_the_board_reads_each_command_as_sent(name):
    args, ftype, payload = COMMANDS[name]
    seq, frame = getattr(CommandEncoder(), name)(*args)
    assert bp.FrameReader().feed(frame) == [(ftype, seq, payload)]


def test_no_frame_holds_ctrl_c_twice_however_the_sequence_runs():
    encoder = CommandEncoder()
    seqs = []
    for _ in range(70_000):  # past the u16 wrap, through 0x0303
        seq, frame = encoder.start()
        assert bp.after_ctrl_c_twice(frame, -1) < 0
        seqs.append(seq)
    # 0x0303 is skipped, and the few whose CRC would hold 03 03; every other seq is used
    assert 0x0303 not in seqs and 65_500 < len(set(seqs)) < 65_535


@pytest.mark.parametrize(
    ("data", "prev", "end"),
    [(b"ab\x03\x03cd", -1, 4), (b"\x03x", 3, 1), (b"x\x03", 3, -1), (b"", 3, -1),
     (bytearray(b"\x03\x03"), -1, 2)],
)  # fmt: skip
def test_ctrl_c_twice_is_found_across_reads(data, prev, end):
    assert bp.after_ctrl_c_twice(data, prev) == end
