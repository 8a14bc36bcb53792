"""A physical model of the MPU6050: what its data registers would hold for a given motion.

Sources, cited per field: the InvenSense *MPU-6000/MPU-6050 Product Specification* rev 3.4
("PS", section numbers) and *Register Map and Descriptions* rev 4.2 ("RM"), and the study in
``paper.md`` ("study") for the values the datasheet leaves open. docs/simulator.md explains how
the defaults were calibrated.

Channel order everywhere is the data registers' order, 0x3B..0x48:
``ax, ay, az`` (g), ``temp`` (°C), ``gx, gy, gz`` (°/s), all in the *sensor* frame.

Geometry: single-axis tilt about the board's X axis by θ. At rest the accelerometer reads
specific force ``(0, sin θ, cos θ)`` g, so ``atan2(a_y, a_z) = θ``; the gyro X axis reads dθ/dt.
The sensor sits at radius r from the rotation axis, on the board's +Z side, so rotating at ω with
angular acceleration α adds ``(0, -α r, -ω² r)``: the centripetal part points at the axle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from tiltlog.sim.bench import Bench, Vibration
from tiltlog.sim.lowpass import first_order_lowpass, lowpass_coefficient

STANDARD_GRAVITY = 9.80665  # m/s², the g the accelerometer's LSB/g is specified against
TEMP_LSB_PER_C = 340.0  # RM 4.18: Temperature in °C = TEMP_OUT / 340 + 36.53
TEMP_OFFSET_C = 36.53

# RM 4.3 (CONFIG): DLPF_CFG -> (accel bandwidth Hz, gyro bandwidth Hz, gyro output rate Hz).
# DLPF_CFG 7 is "reserved"; the chip then runs like 0, which is how we treat it.
DLPF_TABLE = {
    0: (260.0, 256.0, 8000),
    1: (184.0, 188.0, 1000),
    2: (94.0, 98.0, 1000),
    3: (44.0, 42.0, 1000),
    4: (21.0, 20.0, 1000),
    5: (10.0, 10.0, 1000),
    6: (5.0, 5.0, 1000),
    7: (260.0, 256.0, 8000),
}
ACCEL_LSB_PER_G = (16384.0, 8192.0, 4096.0, 2048.0)  # RM 4.17 / PS 6.2, AFS_SEL 0..3
GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)  # RM 4.19 / PS 6.1, FS_SEL 0..3


@dataclass(frozen=True)
class ChipConfig:
    """The register settings that shape the data: CONFIG, SMPLRT_DIV, GYRO/ACCEL_CONFIG."""

    dlpf_cfg: int = 0
    smplrt_div: int = 0
    gyro_fs_sel: int = 0
    accel_fs_sel: int = 0

    @property
    def internal_rate_hz(self) -> int:
        """Gyro output rate (RM 4.2): 8 kHz with the DLPF off (0 or 7), else 1 kHz."""
        return DLPF_TABLE[self.dlpf_cfg][2]

    @property
    def sample_rate_hz(self) -> float:
        """Rate at which the data registers update (RM 4.2): internal rate / (1 + SMPLRT_DIV)."""
        return self.internal_rate_hz / (1 + self.smplrt_div)

    @property
    def accel_bandwidth_hz(self) -> float:
        return DLPF_TABLE[self.dlpf_cfg][0]

    @property
    def gyro_bandwidth_hz(self) -> float:
        return DLPF_TABLE[self.dlpf_cfg][1]

    @property
    def accel_lsb_per_g(self) -> float:
        return ACCEL_LSB_PER_G[self.accel_fs_sel]

    @property
    def gyro_lsb_per_dps(self) -> float:
        return GYRO_LSB_PER_DPS[self.gyro_fs_sel]


#: The configuration the tiltlog firmware writes by default (see docs/simulator.md).
FIRMWARE_DEFAULT_CONFIG = ChipConfig(dlpf_cfg=3, smplrt_div=0)


@dataclass(frozen=True)
class SensorParams:
    """Every number the model uses, with where it comes from."""

    #: PS 6.2 "Noise Power Spectral Density", 400 µg/√Hz typical; reproduces the study's
    #: static acc-angle std at DLPF_CFG 3 (docs/simulator.md).
    accel_noise_density_g: float = 400e-6
    #: PS 6.1 "Rate Noise Spectral Density", 0.005 °/s/√Hz typical.
    gyro_noise_density_dps: float = 0.005
    #: Zero-rate output per sensor axis. PS 6.1 allows ±20 °/s initial tolerance; "a few °/s" is
    #: what boards typically show, and what the firmware's bias calibration must remove.
    gyro_offset_dps: tuple[float, float, float] = (-2.7, 1.4, 0.9)
    #: Random walk of the zero-rate output, °/s per √s. Not in the datasheet; chosen so that a
    #: bias-calibrated gyro angle wanders by tenths of a degree over the study's 120 s (Exp 2).
    gyro_bias_walk_dps_per_sqrt_s: float = 0.001
    #: ZRO change per °C. PS 6.1 allows ±20 °/s over -40..85 °C (0.16 °/s/°C worst case); a
    #: typical part is an order of magnitude better.
    gyro_offset_tempco_dps_per_c: float = 0.01
    #: Zero-g offset per sensor axis, g. PS 6.2 allows ±50 mg (X, Y) and ±80 mg (Z) before
    #: calibration; these are the few-mg residuals of a trimmed part, so that a protractor angle
    #: reads back within ~0.1°, as the study's Exp 3 accelerometer means do.
    accel_offset_g: tuple[float, float, float] = (0.006, 0.0015, 0.0015)
    #: Rotation of the sensor's axes relative to the board (about X, then Y, then Z), degrees.
    #: PS 6.1/6.2 cross-axis sensitivity ±2 %; the study (Discussion) notes the chip may not sit
    #: parallel to the breadboard. The X part adds directly to the measured tilt.
    misalignment_deg: tuple[float, float, float] = (0.1, 0.3, -0.2)
    #: Die temperature: ambient plus self-heating that settles exponentially after power-on.
    ambient_temp_c: float = 24.0
    self_heating_c: float = 1.5
    self_heating_tau_s: float = 240.0
    #: White noise of the temperature reading, °C (not specified; ~5 LSB).
    temp_noise_c: float = 0.015
    #: Multiplies every white-noise term (sim://…?noise=2 doubles them; 0 switches them off).
    noise_scale: float = 1.0
    gravity_mps2: float = STANDARD_GRAVITY

    def scaled(self, noise_scale: float) -> SensorParams:
        return replace(self, noise_scale=noise_scale)


class MotionTruth(NamedTuple):
    """Ground truth of the single-axis motion at given times (arrays, or floats)."""

    angle_deg: np.ndarray  # continuous (unwrapped): a wheel's angle keeps growing
    rate_dps: np.ndarray
    accel_dps2: np.ndarray
    radius_m: np.ndarray | float  # distance from the rotation axis to the sensor
    #: Linear acceleration of the board itself (a hand carrying it, a jolt on landing), in g,
    #: in the world frame: along the horizontal of the tilt plane and up. Rotated into the
    #: board frame by the angle; it adds to what the accelerometer reads, not to the truth angle.
    linear_h_g: np.ndarray | float = 0.0
    linear_v_g: np.ndarray | float = 0.0


@dataclass(frozen=True)
class ModelState:
    """What carries from one generated block to the next: DLPF outputs and the bias walk."""

    filtered: np.ndarray = field(repr=False)  # shape (7,), last DLPF output per channel
    gyro_walk_dps: np.ndarray = field(repr=False)  # shape (3,)


class Block(NamedTuple):
    """One generated stretch of register samples (physical units) and their restart states."""

    values: np.ndarray  # (m, 7) DLPF outputs at the register sample times
    gyro_walk_dps: np.ndarray  # (m, 3) bias random walk at the same times
    end_state: ModelState


def _rotation(deg: tuple[float, float, float]) -> np.ndarray:
    """Matrix taking a board-frame vector into the sensor frame (sensor = board rotated x,y,z)."""
    x, y, z = np.radians(deg)
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return (rx @ ry @ rz).T


class SensorModel:
    """Generates the MPU6050's internal samples for a motion, in seeded, vectorised blocks.

    ``truth`` maps an array of times (s since power-on) to :class:`MotionTruth`. The DLPF is
    modelled as a first-order IIR at the internal rate with its -3 dB point at the register
    map's bandwidth; white noise enters before it, so the noise bandwidth follows DLPF_CFG.
    With the DLPF off (8 kHz) the accelerometer is simulated at 8 kHz too (the chip repeats
    1 kHz accelerometer samples; the noise it shows is the same to within a few per cent).
    """

    def __init__(
        self,
        truth: Callable[[np.ndarray], MotionTruth],
        params: SensorParams | None = None,
        *,
        seed: int = 0,
        bench: Bench | None = None,
    ) -> None:
        self.truth = truth
        self.params = params if params is not None else SensorParams()
        self.bench = bench if bench is not None else Bench()
        self.rng = np.random.default_rng(seed)
        self._board_to_sensor = _rotation(self.params.misalignment_deg)
        self._vibration = Vibration(self.bench, seed) if self.bench.vibrates else None

    def die_temperature_c(self, t_s: np.ndarray) -> np.ndarray:
        """The die's temperature ``t_s`` seconds after this trial's boot: it has been warming
        since the board was powered, ``bench.power_on_s`` before."""
        p = self.params
        since_power_on = t_s + self.bench.power_on_s
        return p.ambient_temp_c + p.self_heating_c * (
            1.0 - np.exp(-since_power_on / p.self_heating_tau_s)
        )

    def ideal(self, t_s: np.ndarray) -> np.ndarray:
        """Noise-free, unfiltered channels at times ``t_s``: shape (n, 7), sensor frame."""
        p = self.params
        truth = self.truth(t_s)
        theta = np.radians(truth.angle_deg)
        omega = np.radians(truth.rate_dps)
        alpha = np.radians(truth.accel_dps2)
        radius_g = np.asarray(truth.radius_m) / p.gravity_mps2
        # Specific force in the world frame (horizontal in the tilt plane, up): gravity's 1 g
        # plus the board's own linear acceleration; into the board frame by the tilt.
        force_h = truth.linear_h_g
        force_v = 1.0 + np.asarray(truth.linear_v_g)
        if self._vibration is not None:
            shake_h, shake_v = self._vibration(t_s)
            force_h = force_h + shake_h
            force_v = force_v + shake_v
        sin, cos = np.sin(theta), np.cos(theta)
        board_force = np.zeros((len(t_s), 3))
        board_force[:, 1] = force_h * cos + force_v * sin - alpha * radius_g
        board_force[:, 2] = force_v * cos - force_h * sin - omega**2 * radius_g
        board_rate = np.zeros((len(t_s), 3))
        board_rate[:, 0] = truth.rate_dps
        temp = self.die_temperature_c(t_s)
        out = np.empty((len(t_s), 7))
        out[:, 0:3] = board_force @ self._board_to_sensor.T + p.accel_offset_g
        out[:, 3] = temp
        tempco = p.gyro_offset_tempco_dps_per_c * (temp - p.ambient_temp_c)
        out[:, 4:7] = board_rate @ self._board_to_sensor.T + p.gyro_offset_dps + tempco[:, None]
        return out

    def generate(
        self,
        start_s: float,
        count: int,
        config: ChipConfig,
        state: ModelState | None,
    ) -> Block:
        """Produce ``count`` register samples starting at ``start_s`` under ``config``.

        Internally simulates ``count * (1 + SMPLRT_DIV)`` samples at the internal rate and keeps
        every (1 + SMPLRT_DIV)-th, the one the chip latches into its data registers. ``state``
        None starts the filters settled on the first input (power-on, wake from sleep).
        """
        p = self.params
        rate = config.internal_rate_hz
        decimate = 1 + config.smplrt_div
        n = count * decimate
        t = start_s + np.arange(n) / rate
        x = self.ideal(t)
        # White noise of one-sided density D sampled at `rate` has per-sample std D·sqrt(rate/2).
        root = math.sqrt(rate / 2.0) * p.noise_scale
        sigma = np.array(
            [p.accel_noise_density_g * root] * 3
            + [p.temp_noise_c * p.noise_scale]
            + [p.gyro_noise_density_dps * root] * 3
        )
        x += self.rng.standard_normal((n, 7)) * sigma
        walk0 = np.zeros(3) if state is None else state.gyro_walk_dps
        step_std = p.gyro_bias_walk_dps_per_sqrt_s / math.sqrt(rate)
        steps = self.rng.standard_normal((n, 3)) * step_std
        walk = walk0 + np.cumsum(steps, axis=0)
        x[:, 4:7] += walk
        a = np.array(
            [lowpass_coefficient(config.accel_bandwidth_hz, rate)] * 3
            + [1.0]  # the temperature reading is not behind the DLPF
            + [lowpass_coefficient(config.gyro_bandwidth_hz, rate)] * 3
        )
        y0 = x[0] if state is None else state.filtered
        y = first_order_lowpass(x, a, y0)
        end = ModelState(filtered=y[-1].copy(), gyro_walk_dps=walk[-1].copy())
        return Block(y[::decimate].copy(), walk[::decimate].copy(), end)


def register_counts(values: np.ndarray, config: ChipConfig) -> np.ndarray:
    """Quantise (n, 7) physical channels to the int16 register counts, saturating at full scale."""
    accel, gyro = config.accel_lsb_per_g, config.gyro_lsb_per_dps
    scale = np.array([accel] * 3 + [TEMP_LSB_PER_C] + [gyro] * 3)
    shift = np.array([0.0] * 3 + [TEMP_OFFSET_C] + [0.0] * 3)
    counts = np.rint((values - shift) * scale)
    return np.clip(counts, -32768, 32767).astype(np.int16)


def register_images(values: np.ndarray, config: ChipConfig) -> bytes:
    """The 14 data-register bytes (0x3B..0x48, big-endian) for each row, concatenated."""
    return register_counts(values, config).astype(">i2").tobytes()


def static_acc_angle_std_deg(
    params: SensorParams | None = None,
    *,
    config: ChipConfig = FIRMWARE_DEFAULT_CONFIG,
    angle_deg: float = 0.0,
) -> float:
    """The model's analytic std of ``atan2(a_y, a_z)`` for a sensor held still at ``angle_deg``.

    Per axis the DLPF passes white noise of variance ``σ_w² · a / (2 - a)`` (σ_w the per-sample
    std at the internal rate, ``a`` the IIR factor); quantisation adds ``LSB² / 12``. To first
    order ``δθ = (a_z δa_y - a_y δa_z) / (a_y² + a_z²)``, so with equal noise on both axes the
    angle's std is the per-axis std over the in-plane magnitude of the mean force. Reading the
    registers at any rate does not change it: the process is stationary.
    """
    p = params if params is not None else SensorParams()
    rate = config.internal_rate_hz
    a = lowpass_coefficient(config.accel_bandwidth_hz, rate)
    white_var = (p.accel_noise_density_g * p.noise_scale) ** 2 * rate / 2.0
    lsb = 1.0 / config.accel_lsb_per_g
    var = white_var * a / (2.0 - a) + lsb**2 / 12.0
    theta = math.radians(angle_deg)
    force = _rotation(p.misalignment_deg) @ np.array([0.0, math.sin(theta), math.cos(theta)])
    force += np.asarray(p.accel_offset_g)
    in_plane = math.hypot(force[1], force[2])
    return math.degrees(math.sqrt(var) / in_plane)
