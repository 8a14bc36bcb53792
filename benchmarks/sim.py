"""Simulated device speed: simulated seconds per wall second at speed=max, 100 Hz and 1 kHz.

Beside it, in the same run, the firmware loop alone: the same Firmware.step() driven the same
way in virtual time, but on a trivial bus that returns a constant 14-byte buffer and a port
that swallows every frame (no sensor model, no emulated chip, no TRUTH frames, no buffering).
The device's figure is the whole chain the recorder reads through sim://: firmware loop +
emulated MPU6050 + truth + frame encoding (target: >= 100x real time at 1 kHz). CPU seconds are
printed too: on a shared machine they vary less than wall seconds.

    .venv/bin/python benchmarks/sim.py [virtual seconds per run, default 20]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.firmware.main import Firmware  # noqa: E402
from tiltlog.sim.clock import VirtualClock  # noqa: E402
from tiltlog.sim.device import SimulatedDevice  # noqa: E402
from tiltlog.sim.url import parse_sim_url  # noqa: E402

REPEATS = 3


class ConstantBus:
    """An MPU6050 that answers WHO_AM_I and keeps its registers; data reads are constant."""

    def __init__(self) -> None:
        self.regs = bytearray(128)
        self.regs[0x75] = 0x68
        self.data = bytes([0, 10, 1, 0, 63, 255, 240, 0, 255, 200, 0, 30, 0, 12])

    def readfrom_mem_into(self, addr, memaddr, buf):
        buf[:] = self.data if len(buf) == 14 else self.regs[memaddr : memaddr + len(buf)]

    def writeto_mem(self, addr, memaddr, buf):
        self.regs[memaddr : memaddr + len(buf)] = buf


class NullPort:
    def write(self, buf):
        return len(buf)

    def read(self):
        return None


def firmware_alone(rate: int, seconds: float) -> tuple[float, float]:
    """(wall s, cpu s) for `seconds` of virtual time of the bare firmware loop."""
    clock = VirtualClock()
    fw = Firmware(ConstantBus(), clock, NullPort(), config={"sample_rate_hz": rate})
    fw.start()
    fw._command(bp.CMD_START, 0, b"", clock.ticks_us())
    end = clock.now_ns() + round(seconds * 1e9)
    step, ticks_us, ticks_diff, sleep_us = fw.step, clock.ticks_us, clock.ticks_diff, clock.sleep_us
    wall, cpu = time.perf_counter(), time.process_time()
    while clock.now_ns() < end:
        wait = ticks_diff(step(), ticks_us())
        if wait > 0:
            sleep_us(wait)
    return time.perf_counter() - wall, time.process_time() - cpu


def device(rate: int, seconds: float) -> tuple[float, float]:
    """(wall s, cpu s) for `seconds` of virtual time read through the SimulatedDevice."""
    dev = SimulatedDevice(parse_sim_url(f"sim://static?rate={rate}&duration={seconds + 10:g}"))
    dev.read(4096, timeout=0)
    dev.write(bytes(bp.Encoder().command(bp.CMD_START)))
    end = dev.virtual_time_s + seconds
    wall, cpu = time.perf_counter(), time.process_time()
    while dev.virtual_time_s < end:
        dev.read(65536, timeout=0)
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    print(
        f"simulated seconds per wall second (CPU second), best of {REPEATS}, "
        f"{seconds:g} s of virtual time per run"
    )
    print(f"{'rate':>6}  {'firmware loop alone':>22}  {'device (sim://)':>22}  {'µs/sample':>9}")
    for rate in (100, 1000):
        alone = min(firmware_alone(rate, seconds) for _ in range(REPEATS))
        full = min(device(rate, seconds) for _ in range(REPEATS))
        per_sample = full[0] / (seconds * rate) * 1e6
        print(
            f"{rate:>4} Hz  {seconds / alone[0]:>10.0f}x ({seconds / alone[1]:>7.0f}x)  "
            f"{seconds / full[0]:>10.0f}x ({seconds / full[1]:>7.0f}x)  {per_sample:>9.2f}"
        )


if __name__ == "__main__":
    main()
