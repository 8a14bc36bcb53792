"""Host → board command frames (docs/protocol.md, "Commands").

The board leaves its loop for the REPL on two consecutive 0x03 bytes while not streaming, so
no command frame may contain `03 03`: when one would, the next sequence number is used.
"""

from __future__ import annotations

from tiltlog.firmware import binary_protocol as bp


class CommandEncoder:
    def __init__(self) -> None:
        self._encoder = bp.Encoder()

    def encode(self, cmd_type: int, fmt: str | None = None, *values) -> tuple[int, bytes]:
        """(seq, frame bytes) of a command; the seq is what the board's ACK/ERROR echoes."""
        while True:
            seq = self._encoder.seq
            frame = bytes(self._encoder.command(cmd_type, fmt, *values))
            if bp.after_ctrl_c_twice(frame, -1) < 0:
                return seq, frame

    def start(self):
        return self.encode(bp.CMD_START)

    def stop(self):
        return self.encode(bp.CMD_STOP)

    def get_info(self):
        return self.encode(bp.CMD_GET_INFO)

    def set_rate(self, rate_hz: int):
        return self.encode(bp.CMD_SET_RATE, bp.SET_RATE_FMT, rate_hz)

    def set_filter(self, q_angle: float, q_bias: float, r_measure: float):
        return self.encode(bp.CMD_SET_FILTER, bp.SET_FILTER_FMT, q_angle, q_bias, r_measure)

    def calibrate(self, samples: int):
        return self.encode(bp.CMD_CALIBRATE, bp.CALIBRATE_FMT, samples)

    def exit_to_repl(self):
        return self.encode(bp.CMD_EXIT)
