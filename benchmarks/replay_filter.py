"""Kalman replay speed: ns per sample-configuration, fast paths against a pure-Python loop.

Run: .venv/bin/python benchmarks/replay_filter.py [--samples N] [--repeats R]

The workload is the study's long experiment (2 min at 100 Hz, jittery device dt), replayed with
1 and with 100 configurations. Every path runs the same model in the same process: the numba
loop, the numpy fallback (vectorised over configurations), and kalman_reference, the plain
scalar Python loop, as the baseline. "f64" writes the wrapped float64 angle (the default),
"out=" the same into a reused buffer, "unwrap" the continuous angle, "f32 unwrap" the float32
filter (the board's arithmetic, tiltlog.kalman) with its continuous angle in float64. The fast
paths are timed as best of R after a warm-up (so numba's compile or cache load is reported
apart), the full call including the output array.
Target: ≤ 2 ns per sample-configuration at 100 configurations.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tiltlog.kalman import KalmanConfig, kalman_filter, kalman_reference, numba_available


def recording(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    dt = 0.01 + rng.uniform(-2e-4, 2e-4, n)
    t = np.cumsum(dt)
    truth = 30.0 * np.sin(2 * np.pi * 0.1 * t)
    return truth + rng.normal(0, 0.2, n), np.gradient(truth, t) + rng.normal(0, 0.1, n), dt


def sweep_configs(count: int) -> list[KalmanConfig]:
    grid = np.geomspace(0.25, 4.0, count)
    return [KalmanConfig(q_angle=0.001 * g, q_bias=0.003 / g, r_measure=0.03) for g in grid]


def best_seconds(call, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best


def python_loop_seconds(acc, rate, dt, configs, precision="float64") -> float:
    start = time.perf_counter()
    for config in configs:
        kalman_reference(acc, rate, dt, config, precision=precision)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=12_000)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    acc, rate, dt = recording(args.samples)
    n = args.samples
    backends = ["numba", "numpy"] if numba_available() else ["numpy"]
    acc_list, rate_list, dt_list = acc.tolist(), rate.tolist(), dt.tolist()

    start = time.perf_counter()
    kalman_filter(acc[:8], rate[:8], dt[:8], sweep_configs(2))
    print(f"numba available: {numba_available()}; first call (compile or cache load) "
          f"{time.perf_counter() - start:.2f} s")  # fmt: skip
    print(f"{n} samples per configuration, best of {args.repeats}\n")
    print(f"{'configs':>7} {'path':<16} {'ns/sample-config':>17} {'vs pure Python':>15}")
    # (label, backend, precision, unwrap_output, reuse an output buffer)
    paths = [
        ("numba f64", "numba", "float64", False, False),
        ("numba f64 out=", "numba", "float64", False, True),
        ("numba f64 unwrap", "numba", "float64", True, False),
        ("numba f32 unwrap", "numba", "float32", True, False),
        ("numpy f64", "numpy", "float64", False, False),
        ("numpy f32 unwrap", "numpy", "float32", True, False),
    ]
    for count in (1, 100):
        configs = sweep_configs(count)
        elements = n * count
        baseline = python_loop_seconds(acc_list, rate_list, dt_list, configs) / elements * 1e9
        print(f"{count:>7} {'pure Python':<16} {baseline:>17.1f} {'1.0x':>15}")
        for label, backend, precision, unwrap, reuse in paths:
            if backend not in backends:
                continue
            buffer = np.empty((n, count)) if reuse else None  # every output is float64

            def run(b=backend, p=precision, u=unwrap, c=configs, o=buffer):
                kalman_filter(acc, rate, dt, c, backend=b, precision=p, unwrap_output=u, out=o)

            seconds = best_seconds(run, args.repeats if backend == "numba" else 2)
            ns = seconds / elements * 1e9
            print(f"{count:>7} {label:<16} {ns:>17.2f} {baseline / ns:>14.0f}x")


if __name__ == "__main__":
    main()
