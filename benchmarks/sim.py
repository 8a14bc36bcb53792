"""Simulated device speed at 1 kHz (and 100 Hz), as simulated seconds per wall second, each
beside its floor, timed in one process with benchmarks/harness.py (interleaved, the same
repeats, minimum and median, ratio of each).

The floor is the firmware loop alone: the same Firmware.step() driven the same way in virtual
time, but on a trivial bus that returns a constant 14-byte buffer and a port that swallows
every frame (no sensor model, no emulated chip, no TRUTH frames, no buffering). Beside it:

* the device: the whole chain the recorder reads through sim:// (firmware loop + emulated
  MPU6050 + truth + frame encoding), read in this process as the recorder reads it;
* ``tiltlog simulate long --rate 1000 --duration S`` as a user runs it, the whole process
  (start-up, the board in its own process, decode, convert, write, fsync every second, the
  rename at the end). Target: >= 100x real time at 1 kHz.

    .venv/bin/python benchmarks/sim.py [virtual seconds per run, default 20] [repeats, 5]
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import compare, print_comparison  # noqa: E402

from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.firmware.main import Firmware  # noqa: E402
from tiltlog.sim.clock import VirtualClock  # noqa: E402
from tiltlog.sim.device import SimulatedDevice  # noqa: E402
from tiltlog.sim.url import parse_sim_url  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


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


def firmware_alone(rate: int, seconds: float) -> None:
    """`seconds` of virtual time of the bare firmware loop."""
    clock = VirtualClock()
    fw = Firmware(ConstantBus(), clock, NullPort(), config={"sample_rate_hz": rate})
    fw.start()
    fw._command(bp.CMD_START, 0, b"", clock.ticks_us())
    end = clock.now_ns() + round(seconds * 1e9)
    step, ticks_us, ticks_diff, sleep_us = fw.step, clock.ticks_us, clock.ticks_diff, clock.sleep_us
    while clock.now_ns() < end:
        wait = ticks_diff(step(), ticks_us())
        if wait > 0:
            sleep_us(wait)


def device(rate: int, seconds: float) -> None:
    """`seconds` of virtual time read through the SimulatedDevice, as the recorder reads it."""
    dev = SimulatedDevice(parse_sim_url(f"sim://static?rate={rate}&duration={seconds + 10:g}"))
    dev.read(4096, timeout=0)
    dev.write(bytes(bp.Encoder().command(bp.CMD_START)))
    end = dev.virtual_time_s + seconds
    while dev.virtual_time_s < end:
        dev.read(max(dev.in_waiting, 1), timeout=0)


CPU_SECONDS: list[float] = []  # of each simulate run: the process and its board's, together


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def simulate(rate: int, seconds: float, output: Path) -> None:
    """The whole `tiltlog simulate` process (its CPU seconds, with its board process's, are
    appended to CPU_SECONDS: on a machine shared with other work, wall time counts the waits
    for a core too)."""
    before = _children_cpu()
    subprocess.run(
        [sys.executable, "-m", "tiltlog", "simulate", "long", "-o", str(output), "--force"]
        + ["--rate", str(rate), "--duration", f"{seconds:g}"],
        check=True,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
    )
    CPU_SECONDS.append(_children_cpu() - before)


def show(result, seconds: float, rate: int) -> None:
    print_comparison(result, unit_count=seconds * rate, unit="sample", scale=1e6, scale_name="us")
    for timing in (result.baseline, result.subject):
        print(
            f"    {timing.name}: {seconds / timing.best:.0f}x real time (min), "
            f"{seconds / timing.median:.0f}x (median)"
        )


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    print(f"{seconds:g} s of virtual time per run, {repeats} repeats")
    with tempfile.TemporaryDirectory(prefix="tiltlog-bench-") as tmp:
        output = Path(tmp) / "sim.mcap"
        for rate in (1000, 100):
            print(f"\n{rate} Hz: the device through sim:// beside the firmware loop alone")
            show(
                compare(
                    "firmware loop alone",
                    lambda rate=rate: firmware_alone(rate, seconds),
                    "device (sim://)",
                    lambda rate=rate: device(rate, seconds),
                    repeats=repeats,
                ),
                seconds,
                rate,
            )
        rate = 1000
        print(f"\n{rate} Hz: the whole `tiltlog simulate` process beside the firmware loop alone")
        show(
            compare(
                "firmware loop alone",
                lambda: firmware_alone(rate, seconds),
                "tiltlog simulate (whole process)",
                lambda: simulate(rate, seconds, output),
                repeats=repeats,
            ),
            seconds,
            rate,
        )
        cpu = CPU_SECONDS[1:]  # (not the warm-up)
        per_sample = [c / (seconds * rate) * 1e6 for c in cpu]
        print(
            f"    tiltlog simulate CPU, host and board processes together: min {min(cpu):.2f} s,"
            f" median {statistics.median(cpu):.2f} s ({min(per_sample):.1f} / "
            f"{statistics.median(per_sample):.1f} us per sample)"
        )


if __name__ == "__main__":
    main()
