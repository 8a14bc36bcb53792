"""Firmware.step() per sample, before and after: time on CPython (the simulator's speed) and,
where a MicroPython is at hand, time and heap bytes per sample under MicroPython.

The baseline is the firmware of a git revision (BASELINE_REV, or --baseline REV): its files are
taken with `git show` into a temporary folder and loaded beside the working tree's firmware, so
both run in one process, interleaved (benchmarks/harness.py: the same repeats, min and median,
the ratio of each). Both drive the same fakes (tests/firmware/fakes.py: a sensor that cycles 256
reads, a port that keeps nothing, a virtual clock) at 1 kHz, after a warm-up long enough for the
filter's covariance to settle; "jittered" adds 0-5 us of wake-up lateness per sample, as the
board's loop has, so dt varies from sample to sample.

MicroPython, each in one interpreter process that loads both versions (the interleaved timings
are taken there with time.ticks_us and printed through harness.print_comparison here):
* the unix port: `$MICROPYTHON`, else `micropython` on PATH (64-bit: every heap block is 32 B);
* the wasm build the tests use (tests/js, Node.js): 32-bit like the RP2040, 16-byte blocks, so
  its heap bytes per sample are the board's own figure (floats are 64-bit there, 32 on the board:
  both are one 16-byte block).

    .venv/bin/python benchmarks/firmware_step.py [--baseline REV] [--samples N] [--repeats N]
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))  # run from a source checkout

from harness import Comparison, Timing, compare, print_comparison  # noqa: E402

from tests.firmware import fakes, scenario  # noqa: E402

# The last commit before the firmware's per-sample allocations were cut (issue 13).
BASELINE_REV = "ee8f231"
FIRMWARE_FILES = ("binary_protocol.py", "config.py", "kalman.py", "main.py", "mpu6050.py")
RATE_HZ = 1000
WARMUP = 10_000  # samples: the float64 covariance settles after ~8900 steps at 1 kHz
CASES = (("steady", 0), ("jittered", 5))


def baseline_firmware(rev: str, into: Path) -> Path:
    """The firmware files of git revision `rev`, written into the folder `into`."""
    into.mkdir(parents=True, exist_ok=True)
    for name in FIRMWARE_FILES:
        text = subprocess.run(
            ["git", "show", f"{rev}:firmware/{name}"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        (into / name).write_text(text)
    return into


def load_package(folder: Path, name: str):
    """folder's firmware as the package `name` (the modules import each other relatively)."""
    (folder / "__init__.py").touch()
    sys.path.insert(0, str(folder.parent))
    try:
        return importlib.import_module(f"{name}.main")
    finally:
        sys.path.pop(0)


def stepper(main, jitter_us: int):
    fw, step = scenario.streaming(main, fakes, RATE_HZ, jitter_us, bus=fakes.TableBus())
    while fw.samples < WARMUP:
        step()
    return fw, step


def run_n(fw, step, n: int) -> None:
    end = fw.samples + n
    while fw.samples < end:
        step()


def cpython(base_main, samples: int, repeats: int) -> None:
    from tiltlog.firmware import main as new_main

    for case, jitter in CASES:
        base = stepper(base_main, jitter)
        new = stepper(new_main, jitter)
        result = compare(
            f"baseline {case}",
            lambda b=base: run_n(*b, samples),
            f"subject {case}",
            lambda s=new: run_n(*s, samples),
            repeats=repeats,
        )
        print(f"CPython {sys.version.split()[0]}, Firmware.step() at {RATE_HZ} Hz, {case}:")
        print_comparison(result, unit_count=samples, unit="sample")


MP_DRIVER = """
import gc, sys, time
import fakes, scenario
NAMES = ("main", "kalman", "binary_protocol", "mpu6050", "config")

def load(folder):
    for name in NAMES:
        if name in sys.modules:
            del sys.modules[name]
    sys.path.insert(0, folder)
    main = __import__("main")
    sys.path.pop(0)
    return main

versions = (("baseline", load(BASE)), ("subject", load(NEW)))

def run_n(fw, step, n):
    end = fw.samples + n
    while fw.samples < end:
        step()

for case, jitter in CASES:
    for label, main in versions:
        heap = scenario.heap_per_sample(main, fakes, gc, 1000, WARMUP, RATE_HZ, jitter)
        print("HEAP", case, label, heap)
    runs = []
    for label, main in versions:
        fw, step = scenario.streaming(main, fakes, RATE_HZ, jitter, fakes.TableBus())
        run_n(fw, step, WARMUP)
        runs.append((label, fw, step))
    for k in range(REPEATS + 1):  # the first round warms up, untimed, as harness.compare does
        order = runs if k % 2 == 0 else runs[::-1]
        for label, fw, step in order:
            t0 = time.ticks_us()
            run_n(fw, step, SAMPLES)
            dt = time.ticks_diff(time.ticks_us(), t0)
            if k:
                print("TIME", case, label, dt)
"""


def mp_driver(base: str, new: str, samples: int, repeats: int) -> str:
    head = (
        f"BASE = {base!r}\nNEW = {new!r}\nSAMPLES = {samples}\nREPEATS = {repeats}\n"
        f"WARMUP = {WARMUP}\nRATE_HZ = {RATE_HZ}\nCASES = {CASES!r}\n"
    )
    return head + MP_DRIVER


def report_micropython(title: str, stdout: str, samples: int) -> None:
    heap: dict[tuple[str, str], float] = {}
    times: dict[tuple[str, str], list[float]] = {}
    for line in stdout.splitlines():
        kind, *rest = line.split()
        if kind == "HEAP":
            heap[rest[0], rest[1]] = float(rest[2])
        elif kind == "TIME":
            times.setdefault((rest[0], rest[1]), []).append(int(rest[2]) / 1e6)
    for case, _ in CASES:
        print(f"{title}, Firmware.step() at {RATE_HZ} Hz, {case}:")
        print(
            f"  heap per sample: baseline {heap[case, 'baseline']:.1f} B, "
            f"subject {heap[case, 'subject']:.1f} B"
        )
        result = Comparison(
            Timing(f"baseline {case}", tuple(times[case, "baseline"])),
            Timing(f"subject {case}", tuple(times[case, "subject"])),
        )
        print_comparison(result, unit_count=samples, unit="sample")


def unix_port(base: Path, samples: int, repeats: int) -> None:
    exe = os.environ.get("MICROPYTHON") or shutil.which("micropython")
    if not exe:
        print("MicroPython unix port: not found ($MICROPYTHON or micropython on PATH); skipped")
        return
    with tempfile.TemporaryDirectory(prefix="tiltlog-fwbench-") as tmp:
        root = Path(tmp)
        shutil.copytree(base, root / "base")
        shutil.copytree(REPO / "firmware", root / "new", ignore=shutil.ignore_patterns("*.md"))
        for name in ("fakes.py", "scenario.py"):
            shutil.copy(REPO / "tests" / "firmware" / name, root / name)
        (root / "driver.py").write_text(mp_driver("base", "new", samples, repeats))
        proc = subprocess.run(
            [exe, "driver.py"], cwd=root, capture_output=True, text=True, check=False
        )
    if proc.returncode != 0:
        raise SystemExit(f"MicroPython unix port failed:\n{proc.stderr}{proc.stdout}")
    report_micropython("MicroPython unix port", proc.stdout, samples)


def wasm_build(base: Path, samples: int, repeats: int) -> None:
    from tests.helpers.realclients import run_micropython

    with tempfile.TemporaryDirectory(prefix="tiltlog-fwbench-") as tmp:
        root = Path(tmp)
        shutil.copytree(base, root / "base")
        shutil.copytree(REPO / "firmware", root / "new", ignore=shutil.ignore_patterns("*.md"))
        here = REPO / "tests" / "firmware"
        try:
            result = run_micropython(
                [root, here / "fakes.py", here / "scenario.py"],
                mp_driver("/base", "/new", samples, repeats),
                timeout=1800,
            )
        except AssertionError as err:  # no Node.js or no tests/js install here
            print(f"MicroPython wasm build: not run ({str(err).splitlines()[0]})")
            return
    report_micropython("MicroPython wasm build", result.stdout, samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE_REV, help="git revision of the baseline")
    parser.add_argument("--samples", type=int, default=20_000, help="samples per timed run")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="tiltlog-fwbase-") as tmp:
        base = baseline_firmware(args.baseline, Path(tmp) / "fw_baseline")
        print(f"baseline: firmware/ at {args.baseline}; subject: the working tree's firmware/")
        cpython(load_package(base, "fw_baseline"), args.samples, args.repeats)
        (base / "__init__.py").unlink()
        unix_port(base, args.samples // 4, args.repeats)
        wasm_build(base, args.samples // 4, args.repeats)


if __name__ == "__main__":
    main()
