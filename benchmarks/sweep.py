"""Sweeps end to end: whole `tiltlog replay` / `tiltlog tune` processes beside their floors.

Each figure is a whole process (python -m tiltlog …, imports, loading, filtering, metrics,
report), timed interleaved with its floor in the same run (benchmarks/harness.py):

(a) an hour at 1 kHz (3.6 M samples) × 100 configurations
    (--q 1e-4:1e-2:10log --r 0.003:0.3:10log), beside loading the samples in a process of its
    own (`open_recording(F).load_samples()`, the floor of any replay) and beside the filter
    kernel alone over the same samples and configurations (in this process).
    Targets: ≤ 5 ns per sample·configuration beyond loading; ≤ 3× the kernel's time.
(b) the same hour, one configuration (--q 0.001): target ≤ 1.5× loading.
(c) memory: peak RSS of 1000 configurations over the hour (--q 10 × --q-bias 10 × --r 10
    values): target < 2 GB (the replay runs them in blocks within its --memory budget).
(d) `tiltlog tune FILE` over 10 minutes at 1 kHz (315 configurations and the refinement):
    target ≤ 10 s; beside loading that file.
(w) in this process: the start-up windows of (a)'s 100 configurations over an hour at 1 kHz
    (tiltlog.metrics.noise.settled_windows, one compiled loop) beside the same windows one
    configuration at a time in plain Python, as replay computed them before numba was loaded.

The recordings are simulated once and kept in --cache (default /tmp/tiltlog-bench), or the
sweep's file is given (--file). --against TREE also times each replay beside the same command
run from another checkout of the package (say, a copy of the tree before a change), interleaved.

    .venv/bin/python benchmarks/sweep.py [--minutes 60] [--repeats 3] [--only a,b,c,d]
        [--file F.mcap] [--against /tmp/old-tree]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a source checkout
sys.path.insert(0, str(HERE))

from harness import compare, print_comparison  # noqa: E402

from tiltlog.cli.simulate import simulate_to_file  # noqa: E402

PYTHON = sys.executable
SWEEP_100 = ["--q", "1e-4:1e-2:10log", "--r", "0.003:0.3:10log"]
SWEEP_1000 = ["--q", "1e-4:1e-2:10log", "--q-bias", "3e-4:3e-2:10log", "--r", "0.003:0.3:10log"]


def recording(cache: Path, name: str, minutes: float, seed: int) -> Path:
    path = cache / f"{name}-{minutes:g}min-1khz.mcap"
    if not path.exists():
        start = time.perf_counter()
        simulate_to_file("long", path, options={"seed": str(seed), "rate": "1000",
                                                 "duration": f"{minutes * 60:g}"})  # fmt: skip
        print(f"  (simulated {path.name} in {time.perf_counter() - start:.0f} s)")
    return path


def run(args: list[str], cwd: Path = HERE.parent) -> None:
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, cwd=cwd)


def tiltlog(*args: str, tree: Path = HERE.parent):
    """`python -m tiltlog ARGS` with the package of ``tree`` (run from there: -m imports it)."""
    return lambda: run([PYTHON, "-m", "tiltlog", *args], cwd=tree)


def against(tree: Path | None, name: str, args: list[str], repeats: int) -> None:
    """The same replay from another checkout, beside this one's, interleaved."""
    if tree is None:
        return
    result = compare(f"{name} ({tree})", tiltlog(*args, tree=tree),
                     f"{name} (this tree)", tiltlog(*args), repeats=repeats)  # fmt: skip
    print_comparison(result)


def load_process(path: Path):
    code = (
        "from tiltlog.recording.reader import open_recording; "
        f"open_recording({str(path)!r}).load_samples()"
    )
    return lambda: run([PYTHON, "-c", code])


def samples_in(path: Path) -> int:
    from tiltlog.recording.reader import open_recording

    return len(open_recording(path).load_samples())


def kernel_seconds(path: Path, sweep: list[str], repeats: int) -> float:
    """The filter kernel alone over the file's samples and the sweep's configurations."""
    import numpy as np

    from tiltlog.estimation.sweep import kalman_grid
    from tiltlog.kalman import kalman_filter
    from tiltlog.recording.reader import open_recording
    from tiltlog.replay import prepare

    inputs = prepare(open_recording(path))
    options = dict(zip(("q", "q_bias", "r"), (None, None, None)))
    for flag, value in zip(sweep[::2], sweep[1::2]):
        options[{"--q": "q", "--q-bias": "q_bias", "--r": "r"}[flag]] = value
    configs = kalman_grid(options["q"], options["q_bias"], options["r"])
    out = np.empty((len(inputs.t), len(configs)))
    call = lambda: kalman_filter(inputs.acc_angle, inputs.gyro_rate, inputs.dt, configs, out=out)  # noqa: E731
    call()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best


def peak_rss_gb(args: list[str], cwd: Path = HERE.parent) -> float:
    """Peak resident memory of one child process (ru_maxrss of the waited-for child, KB)."""
    pid = os.fork()
    if pid == 0:
        os.chdir(cwd)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.execv(PYTHON, [PYTHON, *args])
    _, status, usage = os.wait4(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(args)} failed")
    return usage.ru_maxrss / 1e6  # KB -> GB


def bench_sweep(path: Path, n: int, repeats: int, tree: Path | None = None) -> None:
    configs = 100
    print(f"\n(a) replay, {n} samples × {configs} configurations, whole process:")
    result = compare("load the samples (process)", load_process(path),
                     "tiltlog replay, 100 configurations", tiltlog("replay", str(path), *SWEEP_100),
                     repeats=repeats)  # fmt: skip
    print_comparison(result)
    work = n * configs
    beyond_min = (result.subject.best - result.baseline.best) / work * 1e9
    beyond_median = (result.subject.median - result.baseline.median) / work * 1e9
    kernel = kernel_seconds(path, SWEEP_100, repeats)
    print(f"  kernel alone (in process, best of {repeats}): {kernel:.3f} s "
          f"({kernel / work * 1e9:.2f} ns per sample·configuration)")  # fmt: skip
    print(f"  beyond loading: {beyond_min:.2f} ns (min) / {beyond_median:.2f} ns (median) per "
          f"sample·configuration — target ≤ 5; "
          f"{(result.subject.best - result.baseline.best) / kernel:.2f}× the kernel — "
          "target ≤ 3")  # fmt: skip
    against(tree, "tiltlog replay, 100 configurations", ["replay", str(path), *SWEEP_100], repeats)


def bench_single(path: Path, repeats: int, tree: Path | None = None) -> None:
    print("\n(b) replay, one configuration, whole process:")
    result = compare("load the samples (process)", load_process(path),
                     "tiltlog replay --q 0.001", tiltlog("replay", str(path), "--q", "0.001"),
                     repeats=repeats)  # fmt: skip
    print_comparison(result)
    print("  target: ≤ 1.5× loading")
    against(tree, "tiltlog replay --q 0.001", ["replay", str(path), "--q", "0.001"], repeats)


def bench_memory(path: Path, n: int, tree: Path | None = None) -> None:
    print("\n(c) memory, 1000 configurations:")
    start = time.perf_counter()
    rss = peak_rss_gb(["-m", "tiltlog", "replay", str(path), *SWEEP_1000])
    took = time.perf_counter() - start
    if tree is not None:
        old = peak_rss_gb(["-m", "tiltlog", "replay", str(path), *SWEEP_1000], cwd=tree)
        print(f"  the same from {tree}: peak RSS {old:.2f} GB")
    load = peak_rss_gb(["-c", "from tiltlog.recording.reader import open_recording; "
                              f"open_recording({str(path)!r}).load_samples()"])  # fmt: skip
    print(f"  tiltlog replay, 1000 configurations: peak RSS {rss:.2f} GB ({took:.0f} s, "
          f"{took / (n * 1000) * 1e9:.2f} ns per sample·configuration)")  # fmt: skip
    print(f"  loading the samples alone:           peak RSS {load:.2f} GB")
    print("  target: < 2 GB")


def bench_tune(path: Path, repeats: int) -> None:
    print(f"\n(d) tune over {path.name} (315 configurations, then the refinement):")
    result = compare("load the samples (process)", load_process(path),
                     "tiltlog tune", tiltlog("tune", str(path)), repeats=repeats)  # fmt: skip
    print_comparison(result)
    print("  target: ≤ 10 s")


def bench_windows(repeats: int) -> None:
    import numpy as np

    from tiltlog.estimation.sweep import kalman_grid
    from tiltlog.metrics import noise

    configs = kalman_grid("1e-4:1e-2:10log", None, "0.003:0.3:10log")
    dt = np.full(3_600_000, 0.001)
    dt[0] = 0.0

    def one_by_one():
        noise._INDICES.clear()
        steady, walk = noise._steady_gain_fn, noise._gain_walk
        noise._steady_gain_fn, noise._gain_walk = (lambda: noise._steady_gain,
                                                   lambda: noise._gain_walk_py)  # fmt: skip
        try:
            return [noise.kalman_convergence(0.001, c, n_samples=len(dt)).index for c in configs]
        finally:
            noise._steady_gain_fn, noise._gain_walk = steady, walk

    def together():
        noise._INDICES.clear()
        return [w.first for w in noise.settled_windows(dt, [0], configs)]

    assert one_by_one() == together()
    print(f"\n(w) start-up windows of {len(configs)} configurations, in process:")
    print_comparison(compare("one by one, plain Python", one_by_one, "settled_windows", together,
                             repeats=repeats))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="length of the sweep's file")
    parser.add_argument("--tune-minutes", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cache", type=Path, default=Path("/tmp/tiltlog-bench"))
    parser.add_argument("--only", default="a,b,c,d")
    parser.add_argument("--file", type=Path, help="the sweep's recording (default: simulated)")
    parser.add_argument("--against", type=Path, help="another checkout to time beside this one")
    args = parser.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    only = set(args.only.split(","))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    if only & set("abc"):
        path = args.file or recording(args.cache, "hour", args.minutes, seed=1)
        n = samples_in(path)
    if "a" in only:
        bench_sweep(path, n, args.repeats, args.against)
    if "b" in only:
        bench_single(path, args.repeats, args.against)
    if "c" in only:
        bench_memory(path, n, args.against)
    if "w" in only:
        bench_windows(args.repeats)
    if "d" in only:
        bench_tune(recording(args.cache, "tune", args.tune_minutes, seed=2), args.repeats)


if __name__ == "__main__":
    main()
