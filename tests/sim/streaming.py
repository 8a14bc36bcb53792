"""Helpers for the simulated-device tests: open sim:// through pyserial, send commands, and
decode what comes back with the host's own decoder (tiltlog.wire.decoder)."""

from __future__ import annotations

import numpy as np
import serial

from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording.ports import register_url_handlers
from tiltlog.wire.decoder import Hello, Reset, StreamDecoder, Truth


def open_sim(url: str, *, timeout: float | None = 0) -> serial.SerialBase:
    register_url_handlers()
    return serial.serial_for_url(url, timeout=timeout)


class Capture:
    """Everything decoded from one port: sample columns, records in order, the decoder."""

    def __init__(self, port, *, restart_after_reset: bool = True) -> None:
        self.port = port
        self.decoder = StreamDecoder()
        self.encoder = bp.Encoder()
        self.blocks = []
        self.events = []  # records in stream order
        self.restart_after_reset = restart_after_reset

    def command(self, cmd_type: int, fmt: str | None = None, *values) -> int:
        frame = self.encoder.command(cmd_type, fmt, *values)
        seq = self.encoder.seq - 1 if self.encoder.seq else 0xFFFF
        self.port.write(bytes(frame))
        return seq

    def feed(self, data: bytes) -> None:
        batch = self.decoder.feed(data)
        if len(batch.samples):
            self.blocks.append(batch.samples)
        for _, record in batch.in_order():  # TRUTH frames among the rest, in stream order
            self.events.append(record)
            # A reset board idles until told to stream again, like the real one.
            if isinstance(record, Reset) and self.restart_after_reset:
                self.command(bp.CMD_START)

    def pump(self, *, seconds: float, chunk: int = 65536) -> None:
        """Read until the device has run ``seconds`` more of virtual time (or goes idle)."""
        device = self.port.device
        end = device.virtual_time_s + seconds
        while device.virtual_time_s < end:
            data = self.port.read(chunk)
            self.feed(data)
            if not data and device.waiting_for_host:
                return  # idle at max speed: no time passes until the host asks for something

    def start(self) -> None:
        self.command(bp.CMD_START)

    @property
    def stats(self):
        return self.decoder.stats

    def column(self, name: str) -> np.ndarray:
        return np.concatenate([getattr(b, name) for b in self.blocks])

    def of(self, kind) -> list:
        return [r for r in self.events if isinstance(r, kind)]

    def hello(self) -> Hello:
        return self.of(Hello)[-1]

    def truths(self) -> list[Truth]:
        return self.of(Truth)


def capture(url: str, seconds: float, *, drain: bool = False) -> Capture:
    """Opens url, takes the boot bytes, starts streaming and pumps `seconds` of virtual time;
    with drain, also what the last slice left in the port."""
    port = open_sim(url)
    cap = Capture(port)
    cap.feed(port.read(4096))
    cap.start()
    cap.pump(seconds=seconds)
    if drain:
        cap.feed(port.read(65536))
    return cap


def acc_angle_deg(raw: np.ndarray, hello: Hello) -> np.ndarray:
    """The accelerometer angle as the board computes it, with the axes HELLO names."""
    num, den = hello.info["acc_num_axis"], hello.info["acc_den_axis"]
    return np.degrees(np.arctan2(raw[:, num].astype(float), raw[:, den].astype(float)))
