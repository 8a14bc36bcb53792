"""Two-state (angle, gyro bias) Kalman filter, step for step the TKJ Electronics Arduino library.

State ``angle`` (°) and ``bias`` (°/s), covariance ``P`` (2×2, starts at zero), ``bias`` starts at
0 and ``angle`` at the first accelerometer angle. Sample 0 only initialises; each later sample i
runs one step with ``newAngle = acc_angle[i]``, ``newRate = gyro_rate[i]``, ``dt = dt[i]`` (the
device-clock interval ending at sample i; ``dt[0]`` is ignored)::

    # predict
    rate   = newRate - bias
    angle += dt * rate
    P00   += dt * (dt*P11 - P01 - P10 + Q_angle)
    P01   -= dt * P11
    P10   -= dt * P11
    P11   += Q_bias * dt
    # update
    S      = P00 + R_measure
    K0     = P00 / S
    K1     = P10 / S
    y      = newAngle - angle
    if y >= 180 or y < -180:                       # wrap_innovation only
        y  = (y + 180) % 360 - 180                 # Python's floored %, as MicroPython's
    angle += K0 * y
    if angle >= 180:   angle -= 360                # the state folded into one turn
    elif angle < -180: angle += 360                # (wrap_innovation only)
    bias  += K1 * y
    P00_old, P01_old = P00, P01
    P00   -= K0 * P00_old
    P01   -= K0 * P01_old
    P10   -= K1 * P00_old
    P11   -= K1 * P01_old

The library itself has neither wrap line; ``wrap_innovation=False`` runs it so (the flag
switches both). With ``wrap_innovation`` (the default, and the board's) the innovation goes the
short way round, so an angle passing ±180° (a wheel) does not drive the filter through a 360°
transient, and the state is folded back a turn when it leaves [-180, 180), so it stays within
one turn. Unfolded, a 30 rpm wheel's state would be ~108,000° after 10 min, where a float32
step is 0.0078°, and ~648,000° after an hour, where it is 0.0625°. Both lines are skipped while
their value is in range, so the usual step has no extra rounding; the fold is exact when it
runs (x − 360 rounds nothing for 180 ≤ |x| ≤ 720, Sterbenz's lemma), and a state more than a
turn out (a first angle given out of range, or one step of more than a turn) comes back a turn
per step. This is firmware/kalman.py's ``Kalman.update`` line for line; tests/test_kalman.py
runs that very class in float32 against ``precision="float32"`` here, bit for bit.

Outputs: :func:`board_replica` returns the state, float32, as the board sends it. The wrapped
output is the state folded into [-180, 180) in float64: the state itself wherever that is in
range (every sample after the first, for the board's inputs). The unwrapped output is
continuous: the state plus 360° for each turn the fold took away, in float64, which is exact,
so a long rotation loses no resolution in either precision.

Equivalence with the textbook filter (what tests/test_kalman.py checks against filterpy):
with ``F = [[1, -dt], [0, 1]]``, ``B = [[dt], [0]]``, ``u = newRate``, ``H = [[1, 0]]``,
``R = R_measure`` and ``Q = diag(Q_angle·dt, Q_bias·dt)``, the library's predict is exactly
``F P Fᵀ + Q`` (expand ``(F P Fᵀ)₀₀ = P00 − dt·P01 − dt·P10 + dt²·P11``), and its update
``P −= K H P`` is the simple form ``(I − K H) P``, algebraically equal to filterpy's Joseph form
for the optimal gain; only rounding differs (≈1e-16 relative).

``precision="float32"`` reproduces the RP2040 (MicroPython floats are IEEE binary32, and the
bootrom's add/sub/mul/div round correctly; fmod is exact): every input is rounded to float32
first and every operation above is done in float32 in the order written. Use
:func:`board_acc_angle`, :func:`board_gyro_rate` and :func:`board_dt` to rebuild the board's own
inputs from raw counts; of these only the accelerometer angle is not the board's to the bit
(numpy's float32 arctan2 is not MicroPython's atan2f: docs/replay.md, ``--float32``).

A sweep runs many configurations in ONE pass: the sample loop is outside, the configurations are
the inner loop (contiguous, so it vectorises). numba is used when installed (imported lazily so
``import tiltlog.kalman`` stays cheap); otherwise a numpy path vectorised over configurations
gives the same numbers, only slower. The compiled loop runs each sample first without the wrap
lines and the folds, which change nothing while every value is within half a turn, and runs it
again exactly when one is not (_sweep_row); once the covariance has settled at a constant dt
(a fixed point: it and the gains depend on dt and the parameters alone, never on the data), its
rows leave out the covariance and gain lines too (_steady_row), until dt changes; it splits
large sweeps over the cores by blocks of configurations (``threads``). None of these changes a
bit: tests/test_kalman_threads.py. One
configuration runs a loop of its own (_make_single_loop): the exact step with the state in
registers, as fast as the loop before the fast rows (benchmarks/replay_filter.py --one).
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Literal

import numpy as np

from tiltlog.errors import ConfigError, DataError

Precision = Literal["float64", "float32"]
Backend = Literal["auto", "numba", "numpy", "python"]
# Below this many sample-configurations "auto" runs the plain Python loop rather than load
# numba: loading its cached machine code costs ~0.15 s a variant (~0.7 s for a replay), more
# than the Python loop takes for a few minutes of 100 Hz data (~0.6 µs a sample).
SMALL_WORK = 100_000
# From this many sample-configurations a sweep (numba) runs on every usable core by default:
# ~5 ms of work on one core, against ~0.1 ms to start a thread and the tiles' copy (~10 %).
# Not a measured crossing: benchmarks/replay_filter.py --samples N compares 1 and 2 threads,
# which needs a second core that is free.
PARALLEL_WORK = 2_000_000


@dataclass(frozen=True, kw_only=True)
class KalmanConfig:
    """Noise parameters of one filter; the defaults are the Arduino library's."""

    q_angle: float = 0.001
    q_bias: float = 0.003
    r_measure: float = 0.03

    def __post_init__(self) -> None:
        for name in ("q_angle", "q_bias", "r_measure"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"Kalman parameter {name} must be a positive finite number, not {value!r}."
                )

    def matches(self, other: KalmanConfig) -> bool:
        """The same parameters, to the rounding of a swept grid (same_parameter)."""
        return all(
            same_parameter(getattr(self, name), getattr(other, name))
            for name in ("q_angle", "q_bias", "r_measure")
        )

    @property
    def is_default(self) -> bool:
        """The default configuration, however it was reached: a log sweep's 0.003:0.3:5log
        gives r_measure 0.03000000000000001, which is the default's 0.03 all the same."""
        return self.matches(KalmanConfig())


# Two parameter values are the same one when they differ only by the rounding of computing a
# grid (np.geomspace, 3e-3 * 10): far below any difference a filter would show.
PARAMETER_RTOL = 1e-9


def same_parameter(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=PARAMETER_RTOL)


@dataclass(frozen=True)
class KalmanResult:
    """Output of one pass; arrays are shaped (n_configs, n_samples)."""

    configs: tuple[KalmanConfig, ...]
    # degrees, float64: wrapped into [-180, 180), or continuous when unwrapped was asked (the
    # board's own float32 values are board_replica's)
    angle: np.ndarray
    bias: np.ndarray | None  # °/s per sample, when keep_history or keep_bias (state's precision)
    gain: np.ndarray | None  # K0 per sample (0 at sample 0), when keep_history
    final_bias: np.ndarray  # (n_configs,) °/s: the bias estimate after the last sample
    final_p00: np.ndarray  # (n_configs,) angle variance after the last sample
    precision: Precision
    unwrapped: bool
    backend: str


def kalman_filter(
    acc_angle: np.ndarray,
    gyro_rate: np.ndarray,
    dt: np.ndarray | float,
    configs: KalmanConfig | Sequence[KalmanConfig] = KalmanConfig(),
    *,
    precision: Precision = "float64",
    wrap_innovation: bool = True,
    unwrap_output: bool = False,
    keep_history: bool = False,
    backend: Backend = "auto",
    out: np.ndarray | None = None,
    keep_bias: bool = False,
    bias_out: np.ndarray | None = None,
    threads: int | None = None,
) -> KalmanResult:
    """Run one configuration, or sweep many in one pass, over the same samples.

    ``keep_history`` keeps the bias and the gain K0 at every sample (KalmanResult.bias, .gain);
    ``keep_bias`` the bias alone, which is all a replay writes: each series kept is one more
    store per sample-configuration and one more (n_samples, n_configs) array to fill.

    ``out`` (float64, or the state's precision for board_replica) and ``bias_out`` (the state's
    precision) are optional (n_samples, n_configs) buffers to write the angles and the bias
    into, for repeated sweeps over one recording; the result's ``angle`` and ``bias`` are then
    views of them (``bias_out`` implies ``keep_bias``). Either C-contiguous, or (both alike)
    configuration-major, ``rows.T[lo:hi]`` of C-contiguous (n_configs, N) rows: the span
    [lo, hi) of every row is filled through a small sample-major tile copied out a
    configuration at a time, and ``angle`` is then ``rows[:, lo:hi]`` itself. A fresh output
    costs its page faults, about as much again as the filter, unless the allocator reuses
    freed memory (it does below 32 MB); a buffer that is reused does not.

    ``threads`` (numba backend): how many threads share the configurations, each its own
    blocks of them; None (the default) uses every usable core once n_samples × n_configs
    reaches PARALLEL_WORK, else one. The numbers are the same for any count.
    """
    output = _UNWRAPPED if unwrap_output else _WRAPPED
    return _run(acc_angle, gyro_rate, dt, configs, precision=precision, output=output,
                wrap_innovation=wrap_innovation, keep_bias=keep_history or keep_bias or
                bias_out is not None, keep_gain=keep_history, backend=backend, out=out,
                bias_out=bias_out, threads=threads)  # fmt: skip


def board_replica(
    acc_angle: np.ndarray,
    gyro_rate: np.ndarray,
    dt: np.ndarray | float,
    config: KalmanConfig,
    *,
    precision: Precision,
    backend: Backend = "auto",
) -> np.ndarray:
    """The angle the board sends, sample by sample, for one boot from its first sample.

    One run of firmware/kalman.py as firmware/main.py drives it: sample 0 resets the filter
    and sends its accelerometer angle, each later sample sends ``Kalman.update``'s folded
    state (the innovation wrap on). Returns float32, as the SAMPLE frame carries it: with
    ``precision="float32"`` (an RP2040, MicroPython's 32-bit floats; give it the board's own
    inputs, :func:`board_acc_angle`, :func:`board_gyro_rate`, :func:`board_dt`) the state is
    computed in float32 and returned as it is, bit for bit the board's; with ``"float64"``
    (the firmware on CPython, the simulator) it is computed in float64 and rounded to float32
    as the frame packs it. A recording with several boots calls it once per boot; ``backend``
    is kalman_filter's (every backend gives the same bits).
    """
    result = _run(acc_angle, gyro_rate, dt, (config,), precision=precision, output=_STATE,
                  wrap_innovation=True, keep_bias=False, keep_gain=False, backend=backend,
                  out=None, bias_out=None, threads=1)  # fmt: skip
    return result.angle[0].astype(np.float32)


# What the loops write per sample: the state folded into [-180, 180) in float64, the state plus
# the turns the fold took away in float64 (continuous), or the state itself in its precision.
_WRAPPED, _UNWRAPPED, _STATE = 0, 1, 2


def _run(acc_angle, gyro_rate, dt, configs, *, precision, output, wrap_innovation,
         keep_bias, keep_gain, backend, out, bias_out, threads) -> KalmanResult:  # fmt: skip
    """kalman_filter and board_replica: checks, buffers, the loop, the result."""
    configs = (configs,) if isinstance(configs, KalmanConfig) else tuple(configs)
    if not configs:
        raise ConfigError("A Kalman sweep needs at least one configuration.")
    if precision not in ("float64", "float32"):
        raise ConfigError(f"Precision must be 'float64' or 'float32', not {precision!r}.")
    dtype = np.float32 if precision == "float32" else np.float64
    acc, rate, steps = filter_inputs(acc_angle, gyro_rate, dt, dtype)
    n, n_cfg = acc.shape[0], len(configs)
    n_threads = _thread_count(threads, n * n_cfg, n_cfg)

    q_angle = np.array([c.q_angle for c in configs], dtype=dtype)
    q_bias = np.array([c.q_bias for c in configs], dtype=dtype)
    r_measure = np.array([c.r_measure for c in configs], dtype=dtype)
    state = _initial_state(acc[0], n_cfg, dtype)
    shift = np.zeros(n_cfg)  # degrees the state fold took away (360 a turn), for unwrapping
    angle_dtype = dtype if output == _STATE else np.float64
    config_major = _config_major(out, (n, n_cfg), angle_dtype)
    if out is None and bias_out is not None:
        config_major = _config_major(bias_out, (n, n_cfg), dtype, "bias ")
    out_angle = _output_buffer(out, (n, n_cfg), angle_dtype, config_major)
    out_bias = _output_buffer(bias_out, (n if keep_bias else 0, n_cfg), dtype, config_major,
                              "bias ")  # fmt: skip
    out_gain = _output_buffer(None, (n if keep_gain else 0, n_cfg), dtype, config_major)
    # half = +inf turns the innovation wrap and the state fold off without a branch (see
    # _sweep_row).
    half = dtype(180.0) if wrap_innovation else dtype(np.inf)
    full = dtype(360.0)

    loop, used = _select_loop(backend, output=output, keep_bias=keep_bias, keep_gain=keep_gain,
                              work=n * n_cfg, threads=n_threads, n_cfg=n_cfg,
                              config_major=config_major)  # fmt: skip
    loop(acc, rate, steps, q_angle, q_bias, r_measure, half, full,
         out_angle, out_bias, out_gain, shift, *state)  # fmt: skip
    if used in ("numpy", "python") and output == _WRAPPED:
        out_angle[:] = _fold(out_angle)
    angle = out_angle.T
    return KalmanResult(
        configs=configs,
        angle=angle,
        bias=out_bias.T if keep_bias else None,
        gain=out_gain.T if keep_gain else None,
        final_bias=state[1].astype(np.float64),
        final_p00=state[2].astype(np.float64),
        precision=precision,
        unwrapped=output == _UNWRAPPED,
        backend=used,
    )


def kalman_reference(
    acc_angle: Sequence[float],
    gyro_rate: Sequence[float],
    dt: Sequence[float],
    config: KalmanConfig = KalmanConfig(),
    *,
    precision: Precision = "float64",
    wrap_innovation: bool = True,
) -> tuple[list[float], list[float]]:
    """The same filter as a plain scalar Python loop: (angle, bias) lists, the angle unwrapped
    (the folded state plus 360° per turn folded away, as kalman_filter's unwrap_output).

    It is the readable statement of the model that the fast paths are tested against, and the
    pure-Python baseline the benchmark compares them with. In float32 every value is a numpy
    float32 scalar, so each operation rounds exactly as the board's.
    """
    f = np.float32 if precision == "float32" else float
    run = _scalar_filter([f(x) for x in acc_angle], [f(x) for x in gyro_rate],
                         [f(x) for x in dt], config, f, wrap_innovation)  # fmt: skip
    unwrapped = [float(a) + 360.0 * k for a, k in zip(run[0], run[4])]
    return unwrapped, [float(b) for b in run[1]]


def _scalar_filter(acc, rate, dt, config: KalmanConfig, f, wrap_innovation: bool):
    """The filter over lists of f-typed scalars (float, or numpy float32 to round as the board).

    Returns (angles, biases, gains K0, final (P00, P01, P10, P11), turns): the angle is the
    state, folded into one turn (with wrap_innovation), and turns[i] counts the whole turns the
    fold has taken away by sample i (+1 for each -360).
    """
    qa, qb, r = f(config.q_angle), f(config.q_bias), f(config.r_measure)
    half, full = f(180.0), f(360.0)
    angle, bias = acc[0], f(0.0)
    p00 = p01 = p10 = p11 = f(0.0)
    turn = 0
    angles, biases, gains, turns = [angle], [bias], [f(0.0)], [0]
    for i in range(1, len(acc)):
        new_angle, new_rate, step = acc[i], rate[i], dt[i]
        rate_i = new_rate - bias
        angle += step * rate_i
        p00 += step * (step * p11 - p01 - p10 + qa)
        p01 -= step * p11
        p10 -= step * p11
        p11 += qb * step
        s = p00 + r
        k0 = p00 / s
        k1 = p10 / s
        y = new_angle - angle
        if wrap_innovation and (y >= half or y < -half):
            y = (y + half) % full - half  # floored, in float32 too (numpy's % is Python's)
        angle += k0 * y
        if wrap_innovation:
            if angle >= half:
                angle -= full
                turn += 1
            elif angle < -half:
                angle += full
                turn -= 1
        bias += k1 * y
        p00_old, p01_old = p00, p01
        p00 -= k0 * p00_old
        p01 -= k0 * p01_old
        p10 -= k1 * p00_old
        p11 -= k1 * p01_old
        angles.append(angle)
        biases.append(bias)
        gains.append(k0)
        turns.append(turn)
    return angles, biases, gains, (p00, p01, p10, p11), turns


def board_acc_angle(a_num: np.ndarray, a_den: np.ndarray) -> np.ndarray:
    """The board's accelerometer angle, float32: ``math.degrees(math.atan2(a_num, a_den))``.

    MicroPython's degrees(x) is one multiply, ``x * (180 / pi)`` with the constant folded in
    float32 (firmware/main.py uses it); that multiply is the board's to the bit. numpy's
    float32 arctan2 is not the board's atan2f (MicroPython's lib/libm, from musl): over the
    int16 count pairs 64 % of these angles are bit-identical to the board's where numpy uses
    SVML (AVX-512 CPUs), 99.8 % where it uses glibc's atan2f, and the rest differ by 1 to 4
    float32 steps, at most 3.1e-5° (docs/replay.md, ``--float32``).
    """
    num = np.asarray(a_num).astype(np.float32)
    den = np.asarray(a_den).astype(np.float32)
    return np.arctan2(num, den) * _DEGREES_PER_RADIAN_F32


_DEGREES_PER_RADIAN_F32 = np.float32(180.0) / np.float32(math.pi)


def board_gyro_rate(
    raw: np.ndarray, *, bias_counts: float, lsb_per_dps: float, sign: int = 1
) -> np.ndarray:
    """The board's gyro rate in °/s, float32: sign * (raw - bias_counts) / lsb_per_dps."""
    if sign not in (1, -1):
        raise ConfigError(f"The gyro sign must be +1 or -1, not {sign!r}.")
    centred = np.asarray(raw).astype(np.float32) - np.float32(bias_counts)
    return (np.float32(sign) * centred) / np.float32(lsb_per_dps)


def board_dt(dt_us: np.ndarray) -> np.ndarray:
    """The board's dt in seconds, float32: ticks_diff (µs, an int) / 1_000_000."""
    return np.asarray(dt_us).astype(np.float32) / np.float32(1_000_000.0)


def filter_inputs(
    acc_angle: np.ndarray, gyro_rate: np.ndarray, dt: np.ndarray | float, dtype: type
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The inputs every filter here and in tiltlog.estimation takes, checked: contiguous arrays
    of dtype, the angle and rate 1-D of one length, dt one positive step per sample."""
    acc = np.ascontiguousarray(acc_angle, dtype=dtype)
    rate = np.ascontiguousarray(gyro_rate, dtype=dtype)
    if acc.ndim != 1 or acc.shape != rate.shape or acc.size == 0:
        raise DataError(
            "The accelerometer angle and gyro rate must be non-empty 1-D series of one length, "
            f"not shapes {np.shape(acc_angle)} and {np.shape(gyro_rate)}."
        )
    return acc, rate, time_steps(dt, acc.shape[0], dtype)


def time_steps(dt: np.ndarray | float, n: int, dtype: type = np.float64) -> np.ndarray:
    """dt as one step per sample (a scalar is repeated); each after the first must be a
    positive finite number (dt[0] is never used)."""
    steps = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=dtype), (n,)))
    if not np.all(np.isfinite(steps[1:]) & (steps[1:] > 0)):
        raise DataError("Every time step dt after the first must be a positive finite number.")
    return steps


def _config_major(
    out: np.ndarray | None, shape: tuple[int, int], dtype: type, what: str = ""
) -> bool:
    """Whether an output buffer is configuration-major: each configuration's samples side by
    side (strides (itemsize, ≥ n·itemsize)), as ``rows[:, lo:hi].T`` of C-contiguous
    (configurations, samples) rows; a C-contiguous buffer (and None) is not. Raises the
    buffer's ConfigError when it is neither."""
    if out is None:
        return False
    _output_buffer(out, shape, dtype, None, what)
    return not out.flags.c_contiguous


def _output_buffer(
    out: np.ndarray | None,
    shape: tuple[int, int],
    dtype: type,
    config_major: bool | None,
    what: str = "",
) -> np.ndarray:
    """out checked (C-contiguous, or configuration-major: each configuration's samples
    contiguous), or a fresh buffer; ``config_major`` (None: either) is the layout the other
    buffers of the call have, and a fresh one gets."""
    if out is None:
        if config_major:
            return np.empty(shape[::-1], dtype=dtype).T
        return np.empty(shape, dtype=dtype)
    item = np.dtype(dtype).itemsize
    columns = (
        isinstance(out, np.ndarray)
        and out.ndim == 2
        and out.strides[0] == item
        and out.strides[1] % item == 0
        and (out.shape[1] <= 1 or out.strides[1] >= max(1, out.shape[0]) * item)
    )
    if (
        not isinstance(out, np.ndarray)
        or out.shape != shape
        or out.dtype != dtype
        or not (out.flags.c_contiguous or columns)
        or (config_major is not None and config_major == out.flags.c_contiguous)
        or not out.flags.writeable
    ):
        raise ConfigError(
            f"The {what}output buffer must be a writeable {np.dtype(dtype).name} array of "
            f"shape {shape} (samples, configurations), C-contiguous or configuration-major "
            f"(rows[:, lo:hi].T of C-contiguous (configurations, samples) rows), out and "
            f"bias_out alike, not {getattr(out, 'dtype', type(out).__name__)} "
            f"{np.shape(out)}{_layout(out)}."
        )
    return out


def _layout(out) -> str:
    if not isinstance(out, np.ndarray):
        return ""
    if out.flags.c_contiguous:
        return " C-contiguous"
    return f" with strides {out.strides}"


def _flat(buffer: np.ndarray, config_major: bool) -> tuple[np.ndarray, int]:
    """A 1-D view of an output buffer's memory from its first element, and the step between
    its rows: element (i, c) is flat[i * width + c], or (configuration-major) flat[c * width
    + i]."""
    n, n_cfg = buffer.shape
    if not config_major:
        return buffer.reshape(-1), n_cfg
    if buffer.size == 0:
        return np.empty(0, dtype=buffer.dtype), n
    width = buffer.strides[1] // buffer.itemsize if n_cfg > 1 else n
    flat = np.lib.stride_tricks.as_strided(
        buffer, shape=((n_cfg - 1) * width + n,), strides=(buffer.itemsize,)
    )
    return flat, width


def _initial_state(first_angle, n_cfg: int, dtype: type) -> list:
    angle = np.full(n_cfg, dtype(first_angle), dtype=dtype)
    return [angle, *(np.zeros(n_cfg, dtype=dtype) for _ in range(5))]  # bias, P00, P01, P10, P11


def _fold_turn(a):
    """One angle folded into [-180, 180) in float64, for output: the scalar form of _fold."""
    w = a - 360.0 * np.floor((a + 180.0) * _PER_TURN)
    return w - 360.0 if w >= 180.0 else (w + 360.0 if w < -180.0 else w)


def _short_way_round(y, half, full, zero, per_turn):
    """The innovation y taken the short way round, ``(y + 180) % 360 − 180`` when y is outside
    [−180, 180), else y itself, computed branch-free so the configuration loop vectorises (the
    conditional expressions compile to selects); half = +inf turns the wrap off.

    ``(y + 180) % 360`` (floored, as Python and MicroPython do it) is rebuilt from operations that
    vectorise: ``x − 360·trunc(x · (1/360))`` is fmod(x, 360) exactly once the quotient, which may
    be one off near an integer, is corrected (the subtraction itself is exact); then a negative
    remainder gets 360 added, the one rounding step the floored % has. Tests hold it to the
    firmware's own ``%`` bit for bit.
    """
    x = y + half
    r = x - full * np.trunc(x * per_turn)
    if x >= zero:
        r = r - full if r >= full else (r + full if r < zero else r)
    else:
        r = r + full if r <= -full else (r - full if r > zero else r)
    r = r + full if r < zero else r
    return r - half if (y >= half or y < -half) else y


# What the compiled loops call: _fold_turn, _short_way_round, _sweep_row, _copy_row,
# _copy_column and _settled, replaced by their numba versions (inlined) before a loop is first
# compiled, and _steady_row, compiled as a function of its own (called, then inlined by LLVM):
# inlined by numba, it took new references to its arrays (the gains', the state's, the
# output's) on every row, and numba's reference-count pruning left those atomic increments and
# decrements in the loop, 7 pairs a row, ~130 ns: most of a small block's time (a block of 8
# configurations at constant dt ran at 165 ns a row, now 35 ns; 100 configurations 485 -> 209
# ns, the same numbers bit for bit; benchmarks/replay_filter.py --layouts --constant-dt
# --layout-configs 8 16 100 times such blocks against the plain loop). They are globals,
# not closure variables, because numba caches a function that calls global dispatchers, but
# not one that captures them.
_inline_fold = None
_inline_wrap = None
_inline_row = None
_called_steady = None
_inline_settled = None
_inline_copy = None
_inline_column = None


def _sweep_row(i, acc, rate, dt, params, half, full, zero, per_turn, bound,
               out_flat, bias_flat, gain_flat, base, shift, src, dst,
               output, keep_bias, keep_gain, exact):  # fmt: skip
    """Sample i for one block of configurations: the state src (angle, bias, P00, P01, P10,
    P11) stepped into dst, the outputs written from index base of the flat outputs on. Returns
    whether any configuration needed the innovation wrap, the state fold or the output fold.

    ``exact`` (a constant once inlined) selects one of two compiled versions of the loop. The
    exact one is the model line for line. The fast one leaves out the innovation wrap, the
    state fold and the output fold, which together are ~45 % of the loop's instructions and
    change a value only when it is out of [-180, 180): the innovation y, the angle before the
    fold, or (wrapped output) the angle written. It does check for that, conservatively (a value
    at exactly -180 counts too), and when the check fires, the caller runs the row again with
    the exact version from the untouched src: so every row is the exact row's, bit for bit.
    """
    q_angle, q_bias, r_measure = params
    a_in, b_in, p00_in, p01_in, p10_in, p11_in = src
    a_out, b_out, p00_out, p01_out, p10_out, p11_out = dst
    new_angle = acc[i]
    new_rate = rate[i]
    step = dt[i]
    outside = False
    for c in range(np.uint64(q_angle.shape[0])):  # unsigned: no negative-index wrap
        b = b_in[c]
        a = a_in[c] + step * (new_rate - b)
        q00 = p00_in[c]
        q01 = p01_in[c]
        q10 = p10_in[c]
        q11 = p11_in[c]
        q00 += step * (step * q11 - q01 - q10 + q_angle[c])
        q01 -= step * q11
        q10 -= step * q11
        q11 += q_bias[c] * step
        s = q00 + r_measure[c]
        k0 = q00 / s
        k1 = q10 / s
        y = new_angle - a
        short = _inline_wrap(y, half, full, zero, per_turn) if exact else y
        a += k0 * short
        outside |= (abs(y) >= half) | (abs(a) >= bound)
        up = a >= half  # the state fold, as selects (half = +inf: never)
        down = a < -half
        if exact:
            a = a - full if up else (a + full if down else a)
        b += k1 * short
        p00_out[c] = q00 - k0 * q00
        p01_out[c] = q01 - k0 * q01
        p10_out[c] = q10 - k1 * q00
        p11_out[c] = q11 - k1 * q01
        a_out[c] = a
        b_out[c] = b
        if output == _WRAPPED:
            out_flat[base + c] = _inline_fold(a) if exact else a  # float64; in range, fold(a) is a
        elif output == _UNWRAPPED:
            if exact:
                turned = shift[c] + (360.0 if up else (-360.0 if down else 0.0))
                shift[c] = turned
                out_flat[base + c] = a + turned  # float64: exact, continuous
            else:
                out_flat[base + c] = a + shift[c]  # no fold: shift + 0.0 is shift
        else:
            out_flat[base + c] = a
        if keep_bias:
            bias_flat[base + c] = b
        if keep_gain:
            gain_flat[base + c] = k0
    return outside


def _steady_row(i, acc, rate, dt, gains, half, bound, out_flat, bias_flat, gain_flat, base,
                shift, src, dst, output, keep_bias, keep_gain):  # fmt: skip
    """Sample i for a block whose covariance has settled (_settled): the fast row with the
    covariance and gain lines left out, the gains K0, K1 those of the settled covariance.

    The covariance and the gains depend on dt and the parameters alone, never on the data: once
    one step has left every configuration's P exactly as it was (a fixed point of the step in
    floating point, which the Riccati recursion reaches within ~30,000 samples at constant dt),
    every later step with the same dt computes the same P and the same K0, K1 again, bit for
    bit. So while dt stays that value, a row needs only the angle and bias lines: no division
    (the two divisions bound the full row). P is not written: both state buffers hold the
    settled P already. Like the fast row, it returns whether any value was out of range, and
    the caller then runs the exact row from src (which computes the same P and gains again).
    """
    k0s, k1s = gains
    a_in, b_in = src[0], src[1]
    a_out, b_out = dst[0], dst[1]
    new_angle = acc[i]
    new_rate = rate[i]
    step = dt[i]
    outside = False
    for c in range(np.uint64(k0s.shape[0])):  # unsigned: no negative-index wrap
        b = b_in[c]
        a = a_in[c] + step * (new_rate - b)
        k0 = k0s[c]
        y = new_angle - a
        a += k0 * y
        outside |= (abs(y) >= half) | (abs(a) >= bound)
        b += k1s[c] * y
        a_out[c] = a
        b_out[c] = b
        if output == _UNWRAPPED:
            out_flat[base + c] = a + shift[c]
        else:
            out_flat[base + c] = a
        if keep_bias:
            bias_flat[base + c] = b
        if keep_gain:
            gain_flat[base + c] = k0
    return outside


def _settled(i, dt, params, now, before, gains):
    """Whether row i left every configuration's covariance exactly as row i - 1 left it (now
    and before are their state buffers); if so, the gains K0, K1 of the next row with dt[i],
    computed as the row computes them, into gains."""
    p00, p01, p10, p11 = now[2], now[3], now[4], now[5]
    b00, b01, b10, b11 = before[2], before[3], before[4], before[5]
    k0s, k1s = gains
    m = k0s.shape[0]
    same = True
    for c in range(m):
        same &= (p00[c] == b00[c]) & (p01[c] == b01[c]) & (p10[c] == b10[c]) & (p11[c] == b11[c])
    q_angle, r_measure = params[0], params[2]
    step = dt[i]
    for c in range(m if same else 0):  # the row's own lines, in its order: the same roundings
        q00 = p00[c]
        q10 = p10[c]
        q11 = p11[c]
        q00 += step * (step * q11 - p01[c] - q10 + q_angle[c])
        q10 -= step * q11
        s = q00 + r_measure[c]
        k0s[c] = q00 / s
        k1s[c] = q10 / s
    return same


def _make_kalman_loop(output: int, keep_bias: bool, keep_gain: bool, kind: str):
    """The loop over samples for one block of configurations [lo, hi), for numba to compile.

    The output kind and the flags are closure constants, so numba compiles (and caches) one
    lean variant for each: a store a variant does not need costs up to 30 %, and a run-time
    branch around it stops the configuration loop from vectorising at all. Each row runs the
    fast version of _sweep_row, or the exact one when the fast one found a value out of range
    (then the row is run again) or the row before needed it (a wheel passing ±180°, a board
    upside down: then the fast try would be wasted). The state is double-buffered, state[0] and
    state[1] in turn, so a row can always be run again from the state before it; the final
    state is in state[(n - 1) % 2]. After each tile of rows the loop checks whether the last
    row left the covariance exactly as it was (_settled); from then on, while dt stays the
    same, rows are settled rows (_steady_row: no covariance, no division), their fast and exact
    fallbacks as above.

    The block's state, shift and parameters are its own arrays (its thread's), the outputs are
    the whole sweep's, flat (_flat): sample i of configuration c at i * width + c, or
    (configuration-major) at c * width + i. ``kind`` is where a row goes: "rows" straight
    into the outputs; "tiled" (when threads share C-contiguous outputs) into a block-own tile
    of tile_rows rows first, copied out together, because two threads' columns meet inside a
    64-byte line in most rows (numpy's buffers are not line-aligned, rows need not be), and
    threads writing one line row after row pass it between cores on every row (~2x slower);
    "columns" (configuration-major outputs) into a tile too, copied out configuration by
    configuration, so each configuration's samples are written as one run of tile_rows values
    rather than one value a row in as many lines as there are configurations.
    """
    tiled = kind != "rows"
    columns = kind == "columns"

    def loop(acc, rate, dt, params, half, full, out_angle, out_bias, out_gain, widths,
             tile_rows, shift, state, lo, hi):  # fmt: skip
        zero = full - full  # constants in the state's precision (half may be +inf)
        one = full / full
        per_turn = one / full  # 1/360 rounded: a quotient only needs to be near
        # what the fast row may not see: beyond half a turn, or (wrapped output) beyond 180°
        bound = full / (one + one) if output == _WRAPPED else half
        m = hi - lo
        n = acc.shape[0]
        par = (params[0], params[1], params[2])
        even = (state[0, 0], state[0, 1], state[0, 2], state[0, 3], state[0, 4], state[0, 5])
        odd = (state[1, 0], state[1, 1], state[1, 2], state[1, 3], state[1, 4], state[1, 5])
        first = state[0, 0]
        # C order: the three widths are n_cfg; configuration-major: each buffer's own
        width, bias_width, gain_width = widths
        for c in range(m):  # sample 0
            at = np.uint64(lo + c)
            if output == _WRAPPED:
                out_angle[at * width if columns else at] = _inline_fold(first[c])
            elif output == _UNWRAPPED:
                out_angle[at * width if columns else at] = first[c] + shift[c]
            else:
                out_angle[at * width if columns else at] = first[c]
            if keep_bias:
                out_bias[at * bias_width if columns else at] = state[0, 1, c]
            if keep_gain:
                out_gain[at * gain_width if columns else at] = zero
        if tiled:  # rows are written at (i - first_row) * m of the tiles, then copied out
            rows = min(tile_rows, n)
            out_flat = np.empty(rows * m, dtype=out_angle.dtype)
            bias_flat = np.empty(rows * m if keep_bias else 0, dtype=out_bias.dtype)
            gain_flat = np.empty(rows * m if keep_gain else 0, dtype=out_gain.dtype)
        else:  # rows are written at i * width + lo of the outputs themselves
            out_flat = out_angle
            bias_flat = out_bias
            gain_flat = out_gain
        fast = True
        # settled: the covariance is a fixed point for dt = settled_dt, gains its K0, K1
        gains = (np.empty(m, dtype=state.dtype), np.empty(m, dtype=state.dtype))
        settled = False
        settled_dt = zero
        for first_row in range(1, n, tile_rows):  # tile_rows rows at a time (a tile's)
            last_row = min(first_row + tile_rows, n)
            for i in range(first_row, last_row):
                # the row's first output index: affine in i, so the checks that the outputs
                # do not overlap the state are hoisted out of this loop (a modulo would not be)
                if tiled:
                    base = np.uint64(i - first_row) * np.uint64(m)
                else:
                    # unsigned throughout: a signed index gets a negative-index wrap per
                    # value, and the stores then compile to scatters (rows 10-40 % slower)
                    base = np.uint64(i) * np.uint64(width) + np.uint64(lo)
                # Three inlined copies: the fast row from each buffer into the other (with
                # both fixed in each copy, the overlap checks are hoisted too: ~20 % of the
                # time otherwise), and the exact row, rarer, once.
                odd_row = i % 2 == 1
                if settled and dt[i] != settled_dt:
                    settled = False  # another dt: the covariance moves again
                if fast and settled and odd_row:
                    fast = not _called_steady(i, acc, rate, dt, gains, half, bound, out_flat,
                                              bias_flat, gain_flat, base, shift, even, odd,
                                              output, keep_bias, keep_gain)  # fmt: skip
                elif fast and settled:
                    fast = not _called_steady(i, acc, rate, dt, gains, half, bound, out_flat,
                                              bias_flat, gain_flat, base, shift, odd, even,
                                              output, keep_bias, keep_gain)  # fmt: skip
                elif fast and odd_row:
                    fast = not _inline_row(i, acc, rate, dt, par, half, full, zero, per_turn,
                                           bound, out_flat, bias_flat, gain_flat, base, shift,
                                           even, odd, output, keep_bias, keep_gain,
                                           False)  # fmt: skip
                elif fast:
                    fast = not _inline_row(i, acc, rate, dt, par, half, full, zero, per_turn,
                                           bound, out_flat, bias_flat, gain_flat, base, shift,
                                           odd, even, output, keep_bias, keep_gain,
                                           False)  # fmt: skip
                if not fast:
                    src, dst = (even, odd) if odd_row else (odd, even)
                    fast = not _inline_row(i, acc, rate, dt, par, half, full, zero, per_turn,
                                           bound, out_flat, bias_flat, gain_flat, base, shift,
                                           src, dst, output, keep_bias, keep_gain,
                                           True)  # fmt: skip
            if not settled and last_row >= 3:  # once a tile: has the covariance settled?
                now, before = (odd, even) if (last_row - 1) % 2 == 1 else (even, odd)
                settled = _inline_settled(last_row - 1, dt, par, now, before, gains)
                settled_dt = dt[last_row - 1]
            count = last_row - first_row
            if columns:  # configuration by configuration: runs of count samples
                for c in range(m):
                    at = np.uint64(lo + c)
                    row = np.uint64(first_row)
                    _inline_column(out_flat, c, m, out_angle, at * width + row, count)
                    if keep_bias:
                        _inline_column(bias_flat, c, m, out_bias, at * bias_width + row, count)
                    if keep_gain:
                        _inline_column(gain_flat, c, m, out_gain, at * gain_width + row, count)
            elif tiled:
                for i in range(first_row, last_row):
                    source = np.uint64(i - first_row) * np.uint64(m)
                    target = np.uint64(i) * np.uint64(width) + np.uint64(lo)
                    _inline_copy(out_flat, source, out_angle, target, m)
                    if keep_bias:
                        _inline_copy(bias_flat, source, out_bias, target, m)
                    if keep_gain:
                        _inline_copy(gain_flat, source, out_gain, target, m)

    return loop


def _make_single_loop(output: int, keep_bias: bool, keep_gain: bool):
    """The loop for a sweep of one configuration, for numba to compile: the exact row alone,
    the state in registers, the wrap and the folds behind branches (predicted: rarely taken).

    One configuration cannot vectorise, so its time is the latency of the steps' dependency
    chain. The block loop's double-buffered state puts a store and a load (~5 cycles) in that
    chain every sample, its select-form wrap puts its whole computation (~30 cycles) in the
    angle's, and the fast row's bookkeeping adds instructions per sample: here the state never
    leaves registers and a branch that is not taken costs nothing on the chain. Its values are
    the exact row's: the branches skip only lines that change nothing (the wrap returns y
    itself when y is in range, the fold a when it is), and shift + 0.0 is shift. The signature
    is the block loop's; the outputs are flat, sample i at i (one configuration's buffer is
    C-contiguous in either layout).
    """

    def loop(acc, rate, dt, params, half, full, out_angle, out_bias, out_gain, widths,
             tile_rows, shift, state, lo, hi):  # fmt: skip
        zero = full - full
        per_turn = (full / full) / full
        q_angle, q_bias, r_measure = params[0, 0], params[1, 0], params[2, 0]
        a, b = state[0, 0, 0], state[0, 1, 0]
        p00, p01, p10, p11 = state[0, 2, 0], state[0, 3, 0], state[0, 4, 0], state[0, 5, 0]
        turned = shift[0]
        n = acc.shape[0]
        if output == _WRAPPED:
            out_angle[0] = _inline_fold(a)
        elif output == _UNWRAPPED:
            out_angle[0] = a + turned
        else:
            out_angle[0] = a
        if keep_bias:
            out_bias[0] = b
        if keep_gain:
            out_gain[0] = zero
        for i in range(1, n):
            new_angle = acc[i]
            step = dt[i]
            a = a + step * (rate[i] - b)
            q00 = p00 + step * (step * p11 - p01 - p10 + q_angle)
            q01 = p01 - step * p11
            q10 = p10 - step * p11
            q11 = p11 + q_bias * step
            s = q00 + r_measure
            k0 = q00 / s
            k1 = q10 / s
            y = new_angle - a
            if y >= half or y < -half:
                y = _inline_wrap(y, half, full, zero, per_turn)
            a += k0 * y
            if a >= half:
                a -= full
                turned += 360.0
            elif a < -half:
                a += full
                turned -= 360.0
            b += k1 * y
            p00 = q00 - k0 * q00
            p01 = q01 - k0 * q01
            p10 = q10 - k1 * q00
            p11 = q11 - k1 * q01
            if output == _WRAPPED:
                out_angle[i] = _inline_fold(a)  # float64; the state itself when in range
            elif output == _UNWRAPPED:
                out_angle[i] = a + turned
            else:
                out_angle[i] = a
            if keep_bias:
                out_bias[i] = b
            if keep_gain:
                out_gain[i] = k0
        last = (n - 1) % 2
        state[last, 0, 0], state[last, 1, 0] = a, b
        state[last, 2, 0], state[last, 3, 0] = p00, p01
        state[last, 4, 0], state[last, 5, 0] = p10, p11
        shift[0] = turned

    return loop


_TILE = 32  # rows a block writes into its tile before copying them out (threads, C order)
# Configuration-major outputs: tiles of as many rows as fit this many bytes (each buffer's),
# within [_COLUMN_ROWS_MIN, _COLUMN_ROWS_MAX]: the tile stays in the core's L2 and each
# configuration is written in runs of 128-512 samples (1-4 KB). Measured at 34-256
# configurations over 360,000 samples (benchmarks/replay_filter.py --layouts).
_COLUMN_TILE_BYTES = 256 * 1024
_COLUMN_ROWS_MIN = 32
_COLUMN_ROWS_MAX = 512


def _column_rows(m: int, buffers: int, itemsize: int = 8) -> int:
    """Rows of a configuration-major tile for a block of m configurations: a power of two."""
    rows = _COLUMN_ROWS_MAX
    while rows > _COLUMN_ROWS_MIN and rows * m * buffers * itemsize > _COLUMN_TILE_BYTES:
        rows //= 2
    return rows


def _copy_row(tile, source, output, target, m):
    """m values of a flat tile from index source into a flat output from index target. The
    indices are unsigned and no view is made: a view per row costs two reference-count calls,
    as much as copying 50 values."""
    for c in range(np.uint64(m)):
        output[target + c] = tile[source + c]


def _copy_column(tile, c, m, output, target, count):
    """Configuration c of a flat tile of rows of m values (its first count rows) into count
    consecutive values of a flat output from index target. Into a view: with the index
    target + j (unsigned, so it may wrap as far as LLVM knows) the stores are not provably
    consecutive and compile to scatters, ~4 ns a value; a view's are vector stores."""
    run = output[target : target + np.uint64(count)]
    source = np.uint64(c)
    step = np.uint64(m)
    for j in range(np.uint64(count)):
        run[j] = tile[source + j * step]


_PER_TURN = 1.0 / 360.0  # a multiply, not a division: the selects after it correct the floor


def _fold(angle: np.ndarray) -> np.ndarray:
    """Fold into [-180, 180) in float64, exactly as the compiled loop folds its output."""
    a = angle.astype(np.float64)
    w = a - 360.0 * np.floor((a + 180.0) * _PER_TURN)
    return np.where(w >= 180.0, w - 360.0, np.where(w < -180.0, w + 360.0, w))


def _numpy_loop(acc, rate, dt, q_angle, q_bias, r_measure, half, full,
                out_angle, out_bias, out_gain, shift, angle, bias, p00, p01, p10, p11,
                *, output):  # fmt: skip
    """The same steps with numpy arrays over configurations; the fallback without numba."""
    keep_bias, keep_gain = out_bias.shape[0] > 0, out_gain.shape[0] > 0
    out_angle[0] = angle  # the raw state: _run folds it afterwards when asked
    if keep_bias:
        out_bias[0] = bias
    if keep_gain:
        out_gain[0] = 0.0
    a, b = angle.copy(), bias.copy()
    q00, q01, q10, q11 = p00.copy(), p01.copy(), p10.copy(), p11.copy()
    for i in range(1, acc.shape[0]):
        new_angle, new_rate, step = acc[i], rate[i], dt[i]
        a = a + step * (new_rate - b)
        q00 = q00 + step * (step * q11 - q01 - q10 + q_angle)
        q01 = q01 - step * q11
        q10 = q10 - step * q11
        q11 = q11 + q_bias * step
        s = q00 + r_measure
        k0 = q00 / s
        k1 = q10 / s
        y = new_angle - a
        outside = (y >= half) | (y < -half)
        if outside.any():
            y = np.where(outside, np.remainder(y + half, full) - half, y)
        a = a + k0 * y
        up, down = a >= half, a < -half
        if up.any() or down.any():
            a = np.where(up, a - full, np.where(down, a + full, a))
            shift += np.where(up, 360.0, np.where(down, -360.0, 0.0))
        b = b + k1 * y
        q00, q01, q10, q11 = q00 - k0 * q00, q01 - k0 * q01, q10 - k1 * q00, q11 - k1 * q01
        out_angle[i] = a + shift if output == _UNWRAPPED else a
        if keep_bias:
            out_bias[i] = b
        if keep_gain:
            out_gain[i] = k0
    angle[:], bias[:] = a, b
    p00[:], p01[:], p10[:], p11[:] = q00, q01, q10, q11


def _python_loop(acc, rate, dt, q_angle, q_bias, r_measure, half, full,
                 out_angle, out_bias, out_gain, shift, angle, bias, p00, p01, p10, p11,
                 *, output):  # fmt: skip
    """The loop signature of the fast paths around the scalar reference filter: for a few
    configurations over a short recording, faster than loading numba (SMALL_WORK)."""
    float32 = acc.dtype == np.float32
    f = np.float32 if float32 else float  # float32 scalars round as the board
    as_list = (lambda a: [f(x) for x in a]) if float32 else (lambda a: a.tolist())
    accs, rates, steps = as_list(acc), as_list(rate), as_list(dt)
    wrap = bool(np.isfinite(half))  # half = +inf is the fast paths' "no innovation wrap"
    for c in range(q_angle.shape[0]):
        config = KalmanConfig(q_angle=float(q_angle[c]), q_bias=float(q_bias[c]),
                              r_measure=float(r_measure[c]))  # fmt: skip
        angles, biases, gains, p, turn = _scalar_filter(accs, rates, steps, config, f, wrap)
        if output == _UNWRAPPED:
            out_angle[:, c] = np.array(angles, dtype=np.float64) + 360.0 * np.array(turn)
        else:
            out_angle[:, c] = angles
        shift[c] = 360.0 * turn[-1]
        if out_bias.shape[0]:
            out_bias[:, c] = biases
        if out_gain.shape[0]:
            out_gain[:, c] = gains
        angle[c], bias[c] = angles[-1], biases[-1]
        p00[c], p01[c], p10[c], p11[c] = p


_compiled_loops: dict[tuple[int, bool, bool, str], object] = {}

# Threads split the configurations into blocks of whole 64-byte lines of output (8 float64
# configurations), so two threads never write the same line of a row where rows are aligned;
# within a thread, blocks of at most _BLOCK configurations keep the double-buffered state
# (2 × 6 values a configuration) in the core's first cache levels.
_ALIGN = 8
_BLOCK = 256
_PAD = 8  # values after each block's own state, so two threads' states never share a line


def _config_blocks(n_cfg: int, threads: int) -> list[list[tuple[int, int]]]:
    """The configurations [0, n_cfg) as one list of (lo, hi) blocks per thread: near-equal
    shares in multiples of _ALIGN, each cut into blocks of at most _BLOCK."""
    units = -(-n_cfg // _ALIGN)
    threads = max(1, min(threads, units))
    cuts = [min(n_cfg, (units * k // threads) * _ALIGN) for k in range(threads + 1)]
    return [
        [(lo, min(lo + _BLOCK, hi)) for lo in range(start, hi, _BLOCK)]
        for start, hi in zip(cuts, cuts[1:])
        if hi > start
    ]


def _numba_sweep(loop, threads, config_major, acc, rate, dt, q_angle, q_bias, r_measure,
                 half, full, out_angle, out_bias, out_gain, shift,
                 angle, bias, p00, p01, p10, p11):  # fmt: skip
    """The compiled loop over blocks of configurations, on ``threads`` threads (the loop
    releases the GIL): the loop signature of the other paths, the state in and out.

    Each block gets its own state, shift and parameters (written back at the end), and writes
    its own columns of the shared outputs. A configuration's arithmetic does not depend on its
    block or thread, so the numbers are the same for any split.
    """
    n = acc.shape[0]
    params = np.stack([q_angle, q_bias, r_measure])
    carried = (angle, bias, p00, p01, p10, p11)
    (angle_flat, width), (bias_flat, bias_width), (gain_flat, gain_width) = (
        _flat(buffer, config_major) for buffer in (out_angle, out_bias, out_gain)
    )
    widths = (width, bias_width, gain_width)
    buffers = 1 + (out_bias.size > 0) + (out_gain.size > 0)

    def run(blocks):
        for lo, hi in blocks:
            m = hi - lo
            state = np.empty((2, 6, m + _PAD), dtype=angle.dtype)
            for k, values in enumerate(carried):
                state[0, k, :m] = values[lo:hi]
            block_shift = np.zeros(m + _PAD)
            block_shift[:m] = shift[lo:hi]
            rows = _column_rows(m, buffers) if config_major else _TILE
            loop(acc, rate, dt, np.ascontiguousarray(params[:, lo:hi]), half, full,
                 angle_flat, bias_flat, gain_flat, widths, rows, block_shift, state,
                 lo, hi)  # fmt: skip
            final = state[(n - 1) % 2]
            for k, values in enumerate(carried):
                values[lo:hi] = final[k, :m]
            shift[lo:hi] = block_shift[:m]

    groups = _config_blocks(q_angle.shape[0], threads)
    if len(groups) == 1:
        run(groups[0])
        return
    errors: list[BaseException] = []

    def worker(blocks):
        try:
            run(blocks)
        except BaseException as err:  # noqa: BLE001 - handed to the calling thread
            errors.append(err)

    helpers = [threading.Thread(target=worker, args=(g,), daemon=True) for g in groups[1:]]
    for helper in helpers:
        helper.start()
    worker(groups[0])
    for helper in helpers:
        helper.join()
    if errors:
        raise errors[0]


def usable_cores() -> int:
    """The cores this process may run on (its affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _thread_count(threads: int | None, work: int, n_cfg: int) -> int:
    """threads as asked, or (None) every usable core once the work is PARALLEL_WORK or more;
    never more threads than blocks of _ALIGN configurations."""
    if threads is None:
        threads = usable_cores() if work >= PARALLEL_WORK else 1
    elif isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(
            f"The thread count must be a whole number of at least 1, not {threads!r}."
        )
    return max(1, min(threads, -(-n_cfg // _ALIGN)))


def numba_available() -> bool:
    """True when numba imports here (it is optional; the numpy path is the fallback)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _select_loop(backend: Backend, *, output: int, keep_bias: bool, keep_gain: bool,
                 work: int = 0, threads: int = 1, n_cfg: int = 2,
                 config_major: bool = False):  # fmt: skip
    if backend not in ("auto", "numba", "numpy", "python"):
        raise ConfigError(
            f"The Kalman backend must be auto, numba, numpy or python, not {backend!r}."
        )
    if backend == "python" or (
        backend == "auto" and work <= SMALL_WORK and "numba" not in sys.modules
    ):
        return partial(_python_loop, output=output), "python"
    if backend == "numpy" or (backend == "auto" and not numba_available()):
        return partial(_numpy_loop, output=output), "numpy"
    if not numba_available():
        raise ConfigError("The numba backend was asked for but numba is not installed.")
    if n_cfg == 1:
        kind = "single"
    elif config_major:
        kind = "columns"
    else:
        kind = "tiled" if threads > 1 else "rows"
    key = (output, keep_bias, keep_gain, kind)
    if key not in _compiled_loops:
        # lazily: importing numba costs ~0.3 s, the CLI's --help must not pay it; and without
        # the scipy.linalg import numba's first load would pay (~0.5 s, tiltlog.numba_start)
        from tiltlog.numba_start import import_numba

        numba = import_numba()

        global _inline_fold, _inline_wrap, _inline_row, _inline_copy, _inline_column
        global _called_steady, _inline_settled
        if _inline_fold is None:
            inline = numba.njit(inline="always", cache=True, error_model="numpy")
            _inline_fold, _inline_wrap = inline(_fold_turn), inline(_short_way_round)
            called = numba.njit(cache=True, error_model="numpy")
            _inline_row, _inline_copy = inline(_sweep_row), inline(_copy_row)
            _inline_column = inline(_copy_column)
            _called_steady, _inline_settled = called(_steady_row), inline(_settled)
        factory = _make_single_loop(*key[:3]) if kind == "single" else _make_kalman_loop(*key)
        _compiled_loops[key] = numba.njit(cache=True, error_model="numpy", nogil=True)(factory)
    return partial(_numba_sweep, _compiled_loops[key], threads, config_major), "numba"
