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
gives the same numbers, only slower.
"""

from __future__ import annotations

import math
import sys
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
    bias: np.ndarray | None  # °/s per sample, when keep_history (in the state's precision)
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
) -> KalmanResult:
    """Run one configuration, or sweep many in one pass, over the same samples.

    ``out`` is an optional C-contiguous float64 (n_samples, n_configs) buffer to write the
    angles into, for repeated sweeps over one recording; the result's ``angle`` is then a view
    of it. Writing a fresh output costs about as much as the filter itself on a slow-memory
    machine.
    """
    output = _UNWRAPPED if unwrap_output else _WRAPPED
    return _run(acc_angle, gyro_rate, dt, configs, precision=precision, output=output,
                wrap_innovation=wrap_innovation, keep_history=keep_history, backend=backend,
                out=out)  # fmt: skip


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
                  wrap_innovation=True, keep_history=False, backend=backend, out=None)  # fmt: skip
    return result.angle[0].astype(np.float32)


# What the loops write per sample: the state folded into [-180, 180) in float64, the state plus
# the turns the fold took away in float64 (continuous), or the state itself in its precision.
_WRAPPED, _UNWRAPPED, _STATE = 0, 1, 2


def _run(acc_angle, gyro_rate, dt, configs, *, precision, output, wrap_innovation,
         keep_history, backend, out) -> KalmanResult:  # fmt: skip
    """kalman_filter and board_replica: checks, buffers, the loop, the result."""
    configs = (configs,) if isinstance(configs, KalmanConfig) else tuple(configs)
    if not configs:
        raise ConfigError("A Kalman sweep needs at least one configuration.")
    if precision not in ("float64", "float32"):
        raise ConfigError(f"Precision must be 'float64' or 'float32', not {precision!r}.")
    dtype = np.float32 if precision == "float32" else np.float64
    acc, rate, steps = filter_inputs(acc_angle, gyro_rate, dt, dtype)
    n, n_cfg = acc.shape[0], len(configs)

    q_angle = np.array([c.q_angle for c in configs], dtype=dtype)
    q_bias = np.array([c.q_bias for c in configs], dtype=dtype)
    r_measure = np.array([c.r_measure for c in configs], dtype=dtype)
    state = _initial_state(acc[0], n_cfg, dtype)
    shift = np.zeros(n_cfg)  # degrees the state fold took away (360 a turn), for unwrapping
    out_angle = _output_buffer(out, (n, n_cfg), dtype if output == _STATE else np.float64)
    history_rows = n if keep_history else 0
    out_bias = np.zeros((history_rows, n_cfg), dtype=dtype)
    out_gain = np.zeros((history_rows, n_cfg), dtype=dtype)
    # half = +inf turns the innovation wrap and the state fold off without a branch (see
    # _make_kalman_loop).
    half = dtype(180.0) if wrap_innovation else dtype(np.inf)
    full = dtype(360.0)

    loop, used = _select_loop(backend, output=output, keep_history=keep_history,
                              work=n * n_cfg)  # fmt: skip
    loop(acc, rate, steps, q_angle, q_bias, r_measure, half, full,
         out_angle, out_bias, out_gain, shift, *state)  # fmt: skip
    if used in ("numpy", "python") and output == _WRAPPED:
        out_angle[:] = _fold(out_angle)
    angle = out_angle.T
    return KalmanResult(
        configs=configs,
        angle=angle,
        bias=out_bias.T if keep_history else None,
        gain=out_gain.T if keep_history else None,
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


def _output_buffer(out: np.ndarray | None, shape: tuple[int, int], dtype: type) -> np.ndarray:
    if out is None:
        return np.empty(shape, dtype=dtype)
    if out.shape != shape or out.dtype != dtype or not out.flags.c_contiguous:
        raise ConfigError(
            f"The output buffer must be a C-contiguous {np.dtype(dtype).name} array of shape "
            f"{shape} (samples, configurations), not {out.dtype} {out.shape}."
        )
    return out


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


# What the compiled loop calls: _fold_turn and _short_way_round, replaced by their numba
# versions (inlined) before the loop is first compiled. They are globals, not closure variables,
# because numba caches a function that calls global dispatchers, but not one that captures them.
_inline_fold = None
_inline_wrap = None


def _make_kalman_loop(output: int, keep_history: bool):
    """The scalar loops, samples outside and configurations inside, for numba to compile.

    The output kind and the flag are closure constants, so numba compiles (and caches) one lean
    variant for each: a store a variant does not need costs up to 30 %, and a run-time branch
    around it stops the configuration loop from vectorising at all.
    """
    wrap_output = output == _WRAPPED
    unwrap_output = output == _UNWRAPPED

    def loop(acc, rate, dt, q_angle, q_bias, r_measure, half, full,
             out_angle, out_bias, out_gain, shift, angle, bias, p00, p01, p10, p11):  # fmt: skip
        n_cfg = q_angle.shape[0]
        zero = full - full  # constants in the state's precision (half may be +inf)
        per_turn = (full / full) / full  # 1/360 rounded: a quotient only needs to be near
        for c in range(n_cfg):
            if wrap_output:
                out_angle[0, c] = _inline_fold(angle[c])
            elif unwrap_output:
                out_angle[0, c] = angle[c] + shift[c]
            else:
                out_angle[0, c] = angle[c]
        for i in range(1, acc.shape[0]):
            new_angle = acc[i]
            new_rate = rate[i]
            step = dt[i]
            for c in range(n_cfg):
                b = bias[c]
                a = angle[c] + step * (new_rate - b)
                q00 = p00[c]
                q01 = p01[c]
                q10 = p10[c]
                q11 = p11[c]
                q00 += step * (step * q11 - q01 - q10 + q_angle[c])
                q01 -= step * q11
                q10 -= step * q11
                q11 += q_bias[c] * step
                s = q00 + r_measure[c]
                k0 = q00 / s
                k1 = q10 / s
                y = _inline_wrap(new_angle - a, half, full, zero, per_turn)
                a += k0 * y
                up = a >= half  # the state fold, as selects (half = +inf: never)
                down = a < -half
                a = a - full if up else (a + full if down else a)
                b += k1 * y
                p00[c] = q00 - k0 * q00
                p01[c] = q01 - k0 * q01
                p10[c] = q10 - k1 * q00
                p11[c] = q11 - k1 * q01
                angle[c] = a
                bias[c] = b
                if wrap_output:
                    out_angle[i, c] = _inline_fold(a)  # float64, for output only
                elif unwrap_output:
                    turned = shift[c] + (360.0 if up else (-360.0 if down else 0.0))
                    shift[c] = turned
                    out_angle[i, c] = a + turned  # float64: exact, continuous
                else:
                    out_angle[i, c] = a
                if keep_history:
                    out_bias[i, c] = b
                    out_gain[i, c] = k0

    return loop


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
    keep_history = out_bias.shape[0] > 0
    out_angle[0] = angle  # the raw state: _run folds it afterwards when asked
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
        if keep_history:
            out_bias[i] = b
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
            out_bias[1:, c] = biases[1:]
            out_gain[1:, c] = gains[1:]
        angle[c], bias[c] = angles[-1], biases[-1]
        p00[c], p01[c], p10[c], p11[c] = p


_compiled_loops: dict[tuple[int, bool], object] = {}


def numba_available() -> bool:
    """True when numba imports here (it is optional; the numpy path is the fallback)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _select_loop(backend: Backend, *, output: int, keep_history: bool, work: int = 0):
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
    key = (output, keep_history)
    if key not in _compiled_loops:
        import numba  # lazily: importing numba costs ~0.3 s, the CLI's --help must not pay it

        global _inline_fold, _inline_wrap
        if _inline_fold is None:
            inline = numba.njit(inline="always", cache=True, error_model="numpy")
            _inline_fold, _inline_wrap = inline(_fold_turn), inline(_short_way_round)
        _compiled_loops[key] = numba.njit(cache=True, error_model="numpy", nogil=True)(
            _make_kalman_loop(output, keep_history)
        )
    return _compiled_loops[key], "numba"
