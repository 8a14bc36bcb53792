"""Fit the simulator's `study` profile to the study's noise table (paper.md §5.1-5.2).

    .venv/bin/python scripts/fit_study_profile.py            # fit, then print the table
    .venv/bin/python scripts/fit_study_profile.py --check    # the table at the stored values
    .venv/bin/python scripts/fit_study_profile.py --board    # the same from the simulated board

Three values of tiltlog.sim.profiles are fitted, to six numbers (acc, gyro and Kalman std of
Exp 1 and Exp 2, each the mean of three trials): the vibration's RMS (it sets the Kalman's
std: the acc's is the datasheet's noise), and the warm-up's time constant and the gyro's
temperature coefficient (they set the gyro's drift in the 30 s and the 120 s trials, run back
to back as the study did). Everything else is the datasheet's, or assumed (the session's
timing, the warm-up's size, the calibration's length): docs/simulator.md lists each.

The fit runs the sensor model directly at the firmware's schedule (its settle time, its
calibration reads 1.39 ms apart, then a read every 10 ms) and scores it with replay's own
filter and noise metric: about fifty times faster than the simulated board, with the same
statistics. `tiltlog demo` then shows the same table from the board itself.

A seed triple j is the trials seeded 3j+1, 3j+2, 3j+3, as the demo seeds its three trials
1, 2, 3 (triple 0).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics.noise import noise_stats, settled_window
from tiltlog.sim import profiles
from tiltlog.sim.bench import Bench
from tiltlog.sim.scenarios import make_scenario, study_durations
from tiltlog.sim.sensor_model import FIRMWARE_DEFAULT_CONFIG, SensorModel, register_counts

STUDY = (0.192, 0.136, 0.075, 0.172, 0.217, 0.063)  # Exp 1 acc, gyro, Kalman; Exp 2 the same
NAMES = ("Exp 1 acc", "Exp 1 gyro", "Exp 1 Kalman", "Exp 2 acc", "Exp 2 gyro", "Exp 2 Kalman")
TOLERANCE = 0.20
RATE_HZ = 100
SETTLE_S = 0.102  # the firmware's settle_ms, and the reads before it
CALIB_STEP_S = 1.39e-3  # one calibration read (390 µs on the bus) and calib_interval_us


def trial_figures(params, bench: Bench, seed: int, duration_s: float, calib: int) -> tuple:
    """(acc, gyro, Kalman) IQR std of one static trial, as replay scores it."""
    scenario = make_scenario("static", {"duration": str(duration_s)})
    model = SensorModel(scenario.truth, params, seed=seed, bench=bench)
    boot_s = SETTLE_S + calib * CALIB_STEP_S
    n = int((boot_s + duration_s + 1.0) * 1000)
    counts = register_counts(
        model.generate(0.0, n, FIRMWARE_DEFAULT_CONFIG, None).values, FIRMWARE_DEFAULT_CONFIG
    ).astype(float)
    calib_at = ((SETTLE_S + np.arange(calib) * CALIB_STEP_S) * 1000).astype(int)
    bias = counts[calib_at, 4].mean()
    at = int(boot_s * 1000) + np.arange(int(duration_s * RATE_HZ)) * (1000 // RATE_HZ)
    sample = counts[at]
    dt = np.full(len(at), 1.0 / RATE_HZ)
    acc = np.degrees(np.arctan2(sample[:, 1], sample[:, 2]))
    rate = (sample[:, 4] - bias) / 131.0
    gyro = np.cumsum(rate) / RATE_HZ
    kalman = np.ravel(kalman_filter(acc, rate, dt).angle)
    window = settled_window(dt, [0], [KalmanConfig()])  # the baselines: from the filter's
    return tuple(noise_stats(x, scored=window).std_iqr for x in (acc, gyro, kalman))


def study_setup(vibration_g: float, tempco: float, tau_s: float):
    """The study profile's sensor and bench with these three values in place."""
    study = profiles.profile("study")
    params = replace(study.params, gyro_offset_tempco_dps_per_c=tempco, self_heating_tau_s=tau_s)
    bench = replace(study.bench, vibration_h_g=vibration_g, vibration_v_g=vibration_g)
    return params, bench, study


def table(values: tuple[float, float, float], triples: range) -> np.ndarray:
    """The six figures of each seed triple, (len(triples), 6)."""
    params, bench, study = study_setup(*values)
    durations = study_durations()
    calib = int(study.firmware["calib_samples"])
    rows = []
    for j in triples:
        row = []
        for experiment, duration in ((1, durations[1]), (2, durations[2])):
            trials = []
            for k in (1, 2, 3):
                start = study.session.power_on_s(experiment, k, durations)
                trials.append(
                    trial_figures(
                        params, replace(bench, power_on_s=start), 3 * j + k, duration, calib
                    )
                )
            row += list(np.mean(trials, axis=0))
        rows.append(row)
    return np.array(rows)


def board_trial(job: tuple[int, int, int, str]) -> tuple[float, float, float]:
    """(acc, gyro, Kalman) IQR std of one trial recorded from the simulated board and replayed
    as the demo does it (the whole path: firmware, wire, recorder, replay)."""
    from tiltlog.cli.simulate import simulate_to_file
    from tiltlog.recording.reader import open_recording
    from tiltlog.replay import ReplayOptions, prepare, replay_recording

    experiment, trial, seed, folder = job
    scenario = "static" if experiment == 1 else "long"
    path = Path(folder) / f"{scenario}-{seed}.mcap"
    options = {"seed": str(seed), "profile": "study", "trial": str(trial)}
    simulate_to_file(scenario, path, options=options, force=True, trial=trial)
    result = replay_recording(prepare(open_recording(path)), ReplayOptions())
    path.unlink()
    return tuple(result.metrics["noise"][k].std_iqr for k in ("acc", "gyro", "kalman"))


def board_table(triples: range, jobs: int) -> np.ndarray:
    """table() from the simulated board itself, at the values stored in tiltlog.sim.profiles."""
    from concurrent.futures import ProcessPoolExecutor

    with tempfile.TemporaryDirectory() as folder:
        work = [(e, k, 3 * j + k, folder) for j in triples for e in (1, 2) for k in (1, 2, 3)]
        with ProcessPoolExecutor(jobs) as pool:
            figures = list(pool.map(board_trial, work))
    rows = np.array(figures).reshape(len(triples), 2, 3, 3).mean(axis=2)  # trials' mean
    return rows.reshape(len(triples), 6)


def residuals(values: tuple[float, float, float], triples: range) -> np.ndarray:
    """log(model mean / study) of the six figures: what the fit makes small."""
    return np.log(table(values, triples).mean(axis=0) / np.array(STUDY))


def newton_step(values: tuple[float, float, float], triples: range) -> np.ndarray:
    """The relative change of each value one Gauss-Newton step of the fit would make from
    ``values`` (a forward-difference Jacobian, 5 % steps): near zero at the fit's optimum."""
    x = np.log(values)
    base = residuals(values, triples)
    jacobian = np.empty((base.size, x.size))
    for i in range(x.size):
        moved = x.copy()
        moved[i] += 0.05
        jacobian[:, i] = (residuals(tuple(np.exp(moved)), triples) - base) / 0.05
    step, *_ = np.linalg.lstsq(jacobian, -base, rcond=None)
    return np.expm1(step)


def fit(triples: range, start: tuple[float, float, float]) -> tuple[float, float, float]:
    """Least squares on log(model mean / study) of the six figures."""
    from scipy.optimize import least_squares  # scipy: a declared dependency (tune)

    def cost(x):
        print("  trying", " ".join(f"{v:.5g}" for v in np.exp(x)), flush=True)
        return residuals(tuple(np.exp(x)), triples)

    found = least_squares(cost, np.log(start), diff_step=0.05, xtol=1e-3, max_nfev=16)
    return tuple(float(v) for v in np.exp(found.x))


def report(rows: np.ndarray) -> int:
    """Print the table of these rows; the number of seed triples with all six in range."""
    ratio = rows / np.array(STUDY)
    inside = np.all(np.abs(ratio - 1.0) <= TOLERANCE, axis=1)
    print(f"{'':<14}{'study':>8}{'triple 0':>10}{'mean':>8}{'min':>8}{'max':>8}{'in ±20 %':>10}")
    for i, name in enumerate(NAMES):
        column = rows[:, i]
        within = int(np.sum(np.abs(ratio[:, i] - 1.0) <= TOLERANCE))
        print(
            f"{name:<14}{STUDY[i]:8.3f}{column[0]:10.3f}{column.mean():8.3f}"
            f"{column.min():8.3f}{column.max():8.3f}{within:>6}/{len(column)}"
        )
    order = np.mean(
        (rows[:, 2] < rows[:, 0]) & (rows[:, 5] < rows[:, 3]) & (rows[:, 4] > rows[:, 1])
    )
    print(f"seed triples with all six within ±20 %: {int(inside.sum())} of {len(rows)}")
    print(f"the study's ordering (Kalman < acc; gyro 120 s > 30 s): {order:.0%} of triples")
    return int(inside.sum())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only the table at the stored values")
    parser.add_argument("--triples", type=int, default=6, help="seed triples to fit and show")
    parser.add_argument(
        "--board",
        action="store_true",
        help="the table from the simulated board itself (recorded and replayed), stored values",
    )
    parser.add_argument("--jobs", type=int, default=2, help="processes for --board")
    args = parser.parse_args(argv)
    triples = range(args.triples)
    stored = (
        profiles.STUDY_VIBRATION_G,
        profiles.STUDY_GYRO_TEMPCO_DPS_PER_C,
        profiles.STUDY_WARMUP_TAU_S,
    )
    if args.board:
        print("from the simulated board, recorded and replayed, at the stored values:")
        report(board_table(triples, args.jobs))
        return 0
    values = stored
    if not args.check:
        values = fit(triples, stored)
        print("fitted:  vibration %.5f g RMS, tempco %.4f °/s/°C, warm-up tau %.1f s" % values)
        print("stored:  vibration %.5f g RMS, tempco %.4f °/s/°C, warm-up tau %.1f s" % stored)
        off = max(abs(math.log(v / s)) for v, s in zip(values, stored))
        print(f"largest difference from the stored values: {math.expm1(off):.1%}")
    report(table(values, triples))
    return 0


if __name__ == "__main__":
    sys.exit(main())
