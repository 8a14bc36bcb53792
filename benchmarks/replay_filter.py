"""Kalman sweep kernel speed: ns per sample-configuration against a plain numba loop, the floor.

Run: .venv/bin/python benchmarks/replay_filter.py [--samples N] [--configs C] [--repeats R]

The workload is the study's long experiment (2 min at 100 Hz, jittery device dt, a ±30° tilt),
swept over 100 configurations. The floor is the plainest compiled form of the filter: the
library's equations alone, configurations innermost, writing the state as the float64 output;
on this tilt the innovation wrap and the folds never change a value, so it computes the same
bits as tiltlog.kalman (checked before timing), with no instruction spent on them. Every pair
below runs baseline and subject interleaved in this one process, the same number of repeats,
after a warm-up (numba's compile or cache load is reported apart): minimum and median, and the
ratio of each. "out=" writes into a reused buffer, "default" allocates the output each call;
"2 threads" is wall time with the configurations split over both cores; "bias_out=" also keeps
the bias series (keep_bias) in a reused buffer, as a replay writing series would.

Target (issue 13): on one thread, at least as fast as the plain loop (≤ 1.7 ns per
sample-configuration at 100 configurations, float64 wrapped output); over both cores ≤ 1.0 ns
wall when the work is large; the default call not paying for what it could reuse.

--layouts: the replay keeps each block's angles as rows (configuration, sample), C-contiguous,
and has the kernel write them through out=rows.T (configuration-major); timed against
sample-major out= (the kernel's own layout) and against sample-major out= plus numpy's
transposing copy into the rows (what the replay paid before), at 34, 64 and 100 configurations
over --layout-samples samples (default 360,000), one thread.

--constant-dt: the same workload at a constant dt (0.01 s), as a simulated recording has it: the
covariance settles (a fixed point, by ~13,000 samples at these configurations) and the kernel's
settled rows skip the covariance and gain lines; use with --samples of 100,000 or more, else
the settling is most of the run. With --layouts it times the replay's own shape: one block of
configurations written configuration-major over an hour at 1 kHz (--layout-samples 3600000).

--cold: a whole process that imports tiltlog.kalman and makes its first compiled call (the cached
kernel's load), against the same process that lets numba import scipy.linalg first, as numba
itself does on its first load (tiltlog.numba_start avoids it): --repeats processes each,
interleaved.

--one: one configuration over --one-samples samples (default 3.6 M, an hour at 1 kHz; as
board_replica and `tiltlog replay FILE --q 0.001` run it), the kernel against the loop it ran
before the fast-row rewrite (configurations innermost, exact, state in arrays: _previous),
which gives the same bits (checked).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from harness import compare, print_comparison

from tiltlog.kalman import (
    PARALLEL_WORK,
    KalmanConfig,
    kalman_filter,
    kalman_reference,
    numba_available,
    usable_cores,
)

CONSTANT_DT = False  # --constant-dt


def recording(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    dt = 0.01 + rng.uniform(-2e-4, 2e-4, n)
    if CONSTANT_DT:
        dt = np.full(n, 0.01)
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


def _plain(acc, rate, dt, q_angle, q_bias, r_measure, out):
    """The floor: the library's lines (no wrap, no fold), configurations innermost."""
    n_cfg = q_angle.shape[0]
    angle = np.full(n_cfg, acc[0])
    bias = np.zeros(n_cfg)
    p00, p01, p10, p11 = np.zeros(n_cfg), np.zeros(n_cfg), np.zeros(n_cfg), np.zeros(n_cfg)
    out[0, :] = angle
    for i in range(1, acc.shape[0]):
        new_angle, new_rate, step = acc[i], rate[i], dt[i]
        for c in range(n_cfg):
            b = bias[c]
            a = angle[c] + step * (new_rate - b)
            q00, q01, q10, q11 = p00[c], p01[c], p10[c], p11[c]
            q00 += step * (step * q11 - q01 - q10 + q_angle[c])
            q01 -= step * q11
            q10 -= step * q11
            q11 += q_bias[c] * step
            s = q00 + r_measure[c]
            k0 = q00 / s
            k1 = q10 / s
            y = new_angle - a
            a += k0 * y
            b += k1 * y
            p00[c] = q00 - k0 * q00
            p01[c] = q01 - k0 * q01
            p10[c] = q10 - k1 * q00
            p11[c] = q11 - k1 * q01
            angle[c] = a
            bias[c] = b
            out[i, c] = a


def _previous(acc, rate, dt, q_angle, q_bias, r_measure, half, full, out, wrap, fold):
    """The kernel's loop before the fast rows (wrapped output, float64): every step exact, the
    wrap and the folds as selects, the state in arrays, configurations innermost."""
    n_cfg = q_angle.shape[0]
    zero = full - full
    per_turn = (full / full) / full
    angle = np.full(n_cfg, acc[0])
    bias = np.zeros(n_cfg)
    p00, p01, p10, p11 = np.zeros(n_cfg), np.zeros(n_cfg), np.zeros(n_cfg), np.zeros(n_cfg)
    for c in range(n_cfg):
        out[0, c] = fold(angle[c])
    for i in range(1, acc.shape[0]):
        new_angle, new_rate, step = acc[i], rate[i], dt[i]
        for c in range(n_cfg):
            b = bias[c]
            a = angle[c] + step * (new_rate - b)
            q00, q01, q10, q11 = p00[c], p01[c], p10[c], p11[c]
            q00 += step * (step * q11 - q01 - q10 + q_angle[c])
            q01 -= step * q11
            q10 -= step * q11
            q11 += q_bias[c] * step
            s = q00 + r_measure[c]
            k0 = q00 / s
            k1 = q10 / s
            y = wrap(new_angle - a, half, full, zero, per_turn)
            a += k0 * y
            a = a - full if a >= half else (a + full if a < -half else a)
            b += k1 * y
            p00[c] = q00 - k0 * q00
            p01[c] = q01 - k0 * q01
            p10[c] = q10 - k1 * q00
            p11[c] = q11 - k1 * q01
            angle[c] = a
            bias[c] = b
            out[i, c] = fold(a)


def previous_loop(configs):
    """The loop before the rewrite as a call like the kernel's: previous(acc, rate, dt, out)."""
    import numba

    from tiltlog import kalman

    inline = numba.njit(inline="always", error_model="numpy")
    wrap, fold = inline(kalman._short_way_round), inline(kalman._fold_turn)
    compiled = numba.njit(error_model="numpy")(_previous)
    columns = [np.array([getattr(c, name) for c in configs]) for name in
               ("q_angle", "q_bias", "r_measure")]  # fmt: skip
    return lambda acc, rate, dt, out: compiled(acc, rate, dt, *columns, 180.0, 360.0, out,
                                               wrap, fold)  # fmt: skip


def layouts(samples: int, repeats: int, counts: list[int]) -> None:
    """Configuration-major out= (the replay's block call) against the plain loop (the floor),
    against sample-major out=, and against sample-major out= plus numpy's transposing copy
    into the rows."""
    acc, rate, dt = recording(samples)
    print(f"layouts: {samples} samples, 1 thread, {repeats} repeats each, interleaved\n")
    for count in counts:
        configs = sweep_configs(count)
        sample_major, rows = np.empty((samples, count)), np.empty((count, samples))
        plain = plain_loop(configs)

        def by_samples(configs=configs, sample_major=sample_major):
            return kalman_filter(acc, rate, dt, configs, backend="numba", out=sample_major,
                                 threads=1)  # fmt: skip

        def by_samples_copied(rows=rows, sample_major=sample_major):
            rows[:] = by_samples().angle

        def by_configs(configs=configs, rows=rows):
            return kalman_filter(acc, rate, dt, configs, backend="numba", out=rows.T, threads=1)

        if not np.array_equal(by_configs().angle, by_samples().angle):
            raise SystemExit("The two layouts give different angles.")

        def floor(plain=plain, sample_major=sample_major):
            plain(acc, rate, dt, sample_major)

        bases = (("plain loop, sample-major out=", floor), ("sample-major out=", by_samples),
                 ("sample-major out= + transposing copy", by_samples_copied))  # fmt: skip
        for base_name, base in bases:
            result = compare(f"{count} configs, {base_name}", base,
                             f"{count} configs, config-major out=rows.T", by_configs,
                             repeats=repeats)  # fmt: skip
            print_comparison(result, unit_count=samples * count, unit="sample-config")
            print()


def one_configuration(samples: int, repeats: int) -> None:
    """One configuration: the kernel against the loop before the rewrite."""
    acc, rate, dt = recording(samples)
    configs = [KalmanConfig()]
    previous = previous_loop(configs)
    before, buffer = np.empty((samples, 1)), np.empty((samples, 1))
    previous(acc, rate, dt, before)
    run = kalman_filter(acc, rate, dt, configs, backend="numba", out=buffer)
    if not np.array_equal(run.angle, before.T):
        raise SystemExit("The kernel and the previous loop differ on one configuration.")
    print(f"one configuration: {samples} samples, {repeats} repeats each, interleaved\n")
    result = compare("previous loop, out=", lambda: previous(acc, rate, dt, before),
                     "kernel, out=", lambda: kalman_filter(acc, rate, dt, configs,
                                                           backend="numba", out=buffer),
                     repeats=repeats)  # fmt: skip
    print_comparison(result, unit_count=samples, unit="sample")
    print()


COLD_CALL = """
import time
start = time.perf_counter()
import numpy as np
{prelude}
from tiltlog.kalman import KalmanConfig, kalman_filter
configs = [KalmanConfig(q_angle=q) for q in np.geomspace(1e-4, 1e-2, 34)]
rows = np.empty((34, 1000))
kalman_filter(np.zeros(1000), np.zeros(1000), 0.001, configs, out=rows.T, threads=1,
              backend="numba")
"""
NUMBA_FIRST = "import numba, numba.np.arraymath  # numba's own first load: imports scipy.linalg"


def cold_start(repeats: int) -> None:
    """Whole processes: tiltlog's first compiled call against the same after numba's own import
    of its CPU target (which imports scipy.linalg)."""
    import subprocess
    import sys

    def process(prelude):
        code = COLD_CALL.format(prelude=prelude)
        return lambda: subprocess.run([sys.executable, "-c", code], check=True)

    print(f"cold start: one process per call, {repeats} each, interleaved\n")
    result = compare("numba's first load, then tiltlog's first call", process(NUMBA_FIRST),
                     "tiltlog's first call (numba_start)", process(""),
                     repeats=repeats)  # fmt: skip
    print_comparison(result, scale=1e3, scale_name="ms")
    print()


def plain_loop(configs):
    """The floor as a call like the kernel's: plain(acc, rate, dt, out)."""
    import numba

    compiled = numba.njit(cache=True, error_model="numpy")(_plain)
    columns = [np.array([getattr(c, name) for c in configs]) for name in
               ("q_angle", "q_bias", "r_measure")]  # fmt: skip
    return lambda acc, rate, dt, out: compiled(acc, rate, dt, *columns, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=12_000)
    parser.add_argument("--configs", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--layouts", action="store_true", help="only the output layouts")
    parser.add_argument("--layout-samples", type=int, default=360_000)
    parser.add_argument("--layout-configs", type=int, nargs="+", default=[100, 64, 34])
    parser.add_argument("--one", action="store_true", help="only one configuration")
    parser.add_argument("--one-samples", type=int, default=3_600_000)
    parser.add_argument("--constant-dt", action="store_true", help="dt constant: it settles")
    parser.add_argument("--cold", action="store_true", help="only the cold start, processes")
    args = parser.parse_args()
    global CONSTANT_DT
    CONSTANT_DT = args.constant_dt
    if args.cold:
        cold_start(args.repeats)
        return
    if not numba_available():
        raise SystemExit("numba is not installed: the kernel and its floor are numba loops.")
    if args.layouts or args.one:
        if args.layouts:
            layouts(args.layout_samples, args.repeats, args.layout_configs)
        if args.one:
            one_configuration(args.one_samples, args.repeats)
        return
    n, count = args.samples, args.configs
    acc, rate, dt = recording(n)
    configs = sweep_configs(count)
    elements = n * count

    start = time.perf_counter()
    for unwrap in (False, True):
        kalman_filter(acc[:8], rate[:8], dt[:8], sweep_configs(2), backend="numba",
                      unwrap_output=unwrap)  # fmt: skip
    plain = plain_loop(configs)
    floor_buffer, kernel_buffer = np.empty((n, count)), np.empty((n, count))
    bias_buffer = np.empty((n, count))  # keep_bias into a reused buffer: the stores alone
    plain(acc, rate, dt, floor_buffer)
    print(f"first calls (compile or cache load) {time.perf_counter() - start:.2f} s; "
          f"{usable_cores()} usable cores; threads by default from {PARALLEL_WORK:,} "
          f"sample-configurations")  # fmt: skip
    same = kalman_filter(acc, rate, dt, configs, backend="numba", out=kernel_buffer)
    if not np.array_equal(same.angle, floor_buffer.T):
        raise SystemExit("The plain loop and the kernel differ on this workload: no floor.")
    print(f"{n} samples x {count} configurations, {args.repeats} repeats each, interleaved\n")

    def floor():
        plain(acc, rate, dt, floor_buffer)

    def kernel(threads, reuse, **options):
        buffer = kernel_buffer if reuse else None
        return lambda: kalman_filter(acc, rate, dt, configs, backend="numba", out=buffer,
                                     threads=threads, **options)  # fmt: skip

    pairs = [
        ("plain loop, 1 thread, out=", floor, "kernel, 1 thread, out=", kernel(1, True)),
        ("plain loop, 1 thread, out=", floor, "kernel, 1 thread, default", kernel(1, False)),
        ("plain loop, 1 thread, out=", floor, "kernel, 2 threads, out=", kernel(2, True)),
        ("plain loop, 1 thread, out=", floor, "kernel, 2 threads, default", kernel(2, False)),
        ("kernel, 1 thread, out=", kernel(1, True), "kernel, 1 thread, bias_out=",
         kernel(1, True, bias_out=bias_buffer)),
        ("kernel, 1 thread, out=", kernel(1, True), "kernel, 1 thread, unwrap",
         kernel(1, True, unwrap_output=True)),
    ]  # fmt: skip
    for base_name, base, subject_name, subject in pairs:
        result = compare(base_name, base, subject_name, subject, repeats=args.repeats)
        print_comparison(result, unit_count=elements, unit="sample-config")
        print()


if __name__ == "__main__":
    main()
