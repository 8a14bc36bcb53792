"""The board's accelerometer angle against the host's: docs/replay.md's `--float32` figures.

Run: .venv/bin/python scripts/board_atan2f/measure.py [--step 8] [--recordings FILE...]

An RP2040 computes degrees(atan2(a_num, a_den)) with MicroPython's single-precision libm
(atan2f.c, atanf.c and libm.h beside this script, from MicroPython's lib/libm at 1c3c201,
functions renamed mp_*; FreeBSD/musl code under Sun's permissive notice kept in each file).
This compiles them with the host's C compiler in IEEE float32 without FMA contraction (what
the RP2040's bootrom float routines give if they round correctly, as its datasheet says; not
measured on a board) and compares, over every `--step`-th a_num row and every a_den (int16
counts), with:

- tiltlog.kalman.board_acc_angle (numpy's float32 arctan2: SVML on an AVX-512 CPU, the C
  library's atan2f with NPY_DISABLE_CPU_FEATURES='X86_V4 AVX512_ICL AVX512_SPR'), what board
  reproduction uses;
- numpy's float64 arctan2 rounded to float32, what `replay --float32` is fed.

It prints the share of pairs whose float32 angles are bit-identical and the largest
difference, over all pairs and within ±2 g (|a| <= 32768 counts); about 2 minutes at --step 8.
With recordings (e.g. from `tiltlog simulate`) it also emulates an RP2040 on their counts: the
board's float32 filter (tiltlog.kalman.board_replica) fed this libm's angles, against board
reproduction, `replay --float32` and a float64 replay, each boot with its own calibration.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from tiltlog.estimation.angles import wrapped_difference  # noqa: E402
from tiltlog.kalman import board_acc_angle, board_replica, kalman_filter  # noqa: E402
from tiltlog.recording.reader import open_recording  # noqa: E402
from tiltlog.replay import _board_inputs, board_config, prepare  # noqa: E402

SOURCES = ("board_atan2.c", "atan2f.c", "atanf.c")
HOSTS = ("board_acc_angle (numpy float32)", "--float32 (float64, rounded)")


def board_library(folder: Path) -> ctypes.CDLL:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        sys.exit("No C compiler (cc or gcc) on this machine: it is needed to build the libm.")
    lib = folder / "board_atan2.so"
    subprocess.run(
        [compiler, "-O2", "-shared", "-fPIC", "-ffp-contract=off", "-fno-fast-math",
         "-o", str(lib), *(str(HERE / s) for s in SOURCES)],
        check=True,
    )  # fmt: skip
    library = ctypes.CDLL(str(lib))
    library.board_row.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p]
    library.board_acc_deg.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                      ctypes.c_int]  # fmt: skip
    return library


def count_pairs(library: ctypes.CDLL, step: int) -> None:
    den = np.arange(-32768, 32768, dtype=np.int64)
    den16 = den.astype(np.int16)
    totals = {name: {"all": [0, 0, 0.0], "2g": [0, 0, 0.0]} for name in HOSTS}
    board = np.empty(den.size, dtype=np.float32)
    start = time.perf_counter()
    for num in range(-32768, 32768, step):
        library.board_row(num, -32768, den.size, board.ctypes.data)
        candidates = {
            HOSTS[0]: board_acc_angle(np.full(den.size, num, dtype=np.int16), den16),
            HOSTS[1]: np.degrees(np.arctan2(float(num), den.astype(np.float64))).astype(np.float32),
        }
        within_2g = num * num + den * den <= 32768**2
        for name, host in candidates.items():
            diff = np.abs(board.astype(np.float64) - host.astype(np.float64))
            for region, mask in (("all", slice(None)), ("2g", within_2g)):
                part = diff[mask]
                if not part.size:
                    continue
                t = totals[name][region]
                t[0] += int(part.size)
                t[1] += int(np.count_nonzero(part == 0))
                t[2] = max(t[2], float(part.max()))
    pairs = totals[HOSTS[0]]["all"][0]
    seconds = time.perf_counter() - start
    print(f"numpy {np.__version__}; every {step}th a_num row × every a_den ({pairs:,} pairs), "
          f"{seconds:.0f} s\n")  # fmt: skip
    print(f"{'host angle':<34} {'identical':>10} {'max diff °':>11} "
          f"{'identical ±2 g':>15} {'max diff ±2 g':>14}")  # fmt: skip
    for name in HOSTS:
        a, g = totals[name]["all"], totals[name]["2g"]
        print(f"{name:<34} {a[1] / a[0]:>10.1%} {a[2]:>11.2g} {g[1] / g[0]:>15.1%} {g[2]:>14.2g}")


def filter_effect(library: ctypes.CDLL, path: Path) -> None:
    """The emulated RP2040's angles on a recording's counts against the host's replays."""
    inputs = prepare(open_recording(path))
    rp2040, replica, f32, f64 = (np.empty(len(inputs.t), np.float32) for _ in range(4))
    for span in inputs.spans:
        lo, hi, d = span.lo, span.hi, span.device
        config = board_config(d)
        host_acc, rate, dt = _board_inputs(inputs, span, "float32")
        num = np.ascontiguousarray(inputs.raw[lo:hi, d.acc_num_axis], dtype=np.int16)
        den = np.ascontiguousarray(inputs.raw[lo:hi, d.acc_den_axis], dtype=np.int16)
        board_acc = np.empty(hi - lo, dtype=np.float32)
        library.board_acc_deg(num.ctypes.data, den.ctypes.data, board_acc.ctypes.data, hi - lo)
        rp2040[lo:hi] = board_replica(board_acc, rate, dt, config, precision="float32")
        replica[lo:hi] = board_replica(host_acc, rate, dt, config, precision="float32")
        args = (inputs.acc_angle[lo:hi], inputs.gyro_rate[lo:hi], inputs.dt[lo:hi], config)
        f32[lo:hi] = kalman_filter(*args, precision="float32").angle[0]
        f64[lo:hi] = kalman_filter(*args).angle[0]
    print(f"\n{path.name}: {len(inputs.t)} samples, {len(inputs.spans)} boot(s)")
    for name, host in (("board reproduction (board_acc_angle)", replica),
                       ("replay --float32", f32), ("float64 replay", f64)):  # fmt: skip
        diff = np.abs(wrapped_difference(host, rp2040))
        same = np.count_nonzero(host == rp2040) / len(host)
        print(f"  {name:<38} identical {same:>7.1%}  max |diff| {diff.max():.2g}°")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=int, default=8, help="take every step-th a_num row")
    parser.add_argument("--recordings", nargs="*", type=Path, default=[],
                        help="recordings to emulate an RP2040's filter on")  # fmt: skip
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        library = board_library(Path(tmp))
        count_pairs(library, args.step)
        for path in args.recordings:
            filter_effect(library, path)


if __name__ == "__main__":
    main()
