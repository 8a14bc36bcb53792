"""`tiltlog tune` end to end: the whole process beside loading its file, and before beside after.

Issue 13's target: `tiltlog tune FILE` over its 315 configurations (and the refinement) on 10
minutes at 1 kHz in ≤ 10 s, whole process. Each figure is a whole process (python -m tiltlog …:
imports, loading, the grid, the refinement, the report), timed interleaved with the other side
(benchmarks/harness.py), with its peak RSS:

(1) `tiltlog tune FILE` beside loading FILE's samples in a process of its own
    (`open_recording(F).load_samples()`, the floor of anything that reads the file);
(2) with --baseline TUNE_PY, the same command with that file in place of
    tiltlog/outputs/tune.py (e.g. `git show HEAD:tiltlog/outputs/tune.py > /tmp/before.py`)
    beside the current one; the two must print the same report, byte for byte.

Without FILE, a 10-minute 1 kHz `long` recording is simulated once into --cache.

    .venv/bin/python benchmarks/tune.py [FILE] [--repeats 3] [--baseline TUNE_PY] [-- TUNE ARGS]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a source checkout
sys.path.insert(0, str(HERE))

from harness import compare, print_comparison  # noqa: E402

PYTHON = sys.executable
# `tiltlog tune` with another tune.py in its place: registered before the command imports it.
WITH_MODULE = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("tiltlog.outputs.tune", sys.argv[1])
module = importlib.util.module_from_spec(spec)
sys.modules["tiltlog.outputs.tune"] = module
spec.loader.exec_module(module)
sys.argv = ["tiltlog", *sys.argv[2:]]
from tiltlog.cli.app import main
main()
"""
LOAD = "import sys; from tiltlog.recording.reader import open_recording as o; " \
    "o(sys.argv[1]).load_samples()"  # fmt: skip


class Process:
    """A command run to completion each call; keeps its last stdout and the peak RSS seen."""

    def __init__(self, args: list[str]) -> None:
        self.args = args
        self.stdout = b""
        self.peak_kb = 0

    def __call__(self) -> None:
        child = subprocess.Popen(self.args, stdout=subprocess.PIPE, cwd=HERE.parent)
        self.stdout = child.stdout.read()
        child.stdout.close()
        _, status, usage = os.wait4(child.pid, 0)
        child.returncode = os.waitstatus_to_exitcode(status)
        if child.returncode != 0:
            raise SystemExit(f"{' '.join(self.args)} failed with status {child.returncode}.")
        self.peak_kb = max(self.peak_kb, usage.ru_maxrss)


def recording(cache: Path) -> Path:
    path = cache / "tune-10min-1khz.mcap"
    if not path.exists():
        from tiltlog.cli.simulate import simulate_to_file

        cache.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        simulate_to_file("long", path, options={"seed": "1", "rate": "1000", "duration": "600"})
        print(f"  (simulated {path.name} in {time.perf_counter() - start:.0f} s)")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", nargs="?", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path, help="a tune.py to compare the current one with")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/tiltlog-bench"))
    parser.add_argument("tune_args", nargs="*", help="after --: more `tiltlog tune` options")
    args = parser.parse_args()
    path = args.file or recording(args.cache)
    command = ["tune", str(path), *args.tune_args]
    tune = Process([PYTHON, "-m", "tiltlog", *command])
    print(f"tiltlog {' '.join(command)}")

    load = Process([PYTHON, "-c", LOAD, str(path)])
    result = compare("load the samples (own process)", load, "tiltlog tune (whole process)",
                     tune, repeats=args.repeats)  # fmt: skip
    print_comparison(result)
    print(f"  peak RSS: loading {load.peak_kb / 1e6:.2f} GB, tune {tune.peak_kb / 1e6:.2f} GB")
    print(
        f"  tune beyond loading: {result.subject.best - result.baseline.best:.2f} s (min), "
        f"{result.subject.median - result.baseline.median:.2f} s (median); target: tune ≤ 10 s"
    )
    if args.baseline is None:
        return
    before = Process([PYTHON, "-c", WITH_MODULE, str(args.baseline.resolve()), *command])
    current = Process(tune.args)
    result = compare(f"tune with {args.baseline.name}", before, "tune as it is", current,
                     repeats=args.repeats)  # fmt: skip
    print_comparison(result)
    print(f"  peak RSS: {args.baseline.name} {before.peak_kb / 1e6:.2f} GB, "
          f"as it is {current.peak_kb / 1e6:.2f} GB")  # fmt: skip
    same = before.stdout == current.stdout
    print(f"  reports: {'identical' if same else 'DIFFERENT'} ({len(current.stdout)} bytes)")
    if not same:
        raise SystemExit("The two tune.py print different reports.")


if __name__ == "__main__":
    main()
