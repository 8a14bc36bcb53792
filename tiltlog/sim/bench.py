"""The bench the simulated board sits on: what reaches the sensor from its surroundings.

The sensor model (tiltlog.sim.sensor_model) is the MPU6050 of its datasheet. Around it, a real
bench adds what the datasheet cannot know:

* **vibration** reaching the accelerometer (a fan, a transformer, the building), as a linear
  acceleration of the board in the world frame. It is a narrow band of tones around
  ``vibration_hz``: behind the DLPF at the chip's internal rate it is sampled faithfully, but a
  firmware that polls the registers at a rate near ``vibration_hz`` (the study's 100 Hz) sees it
  aliased to a slow wander of the accelerometer angle — noise the Kalman filter cannot tell
  from tilt, since it is slower than the filter's own response;
* **the die warming up** after power-on: the board has been powered ``power_on_s`` seconds when
  the trial's program starts (the firmware's boot and calibration), so the die temperature and
  with it the gyro's zero-rate output (its temperature coefficient) move on during the trial;
* **the session**: trials run back to back after power-on, so each trial starts warmer than the
  one before (:func:`study_power_on_s`).

``Bench()`` is a quiet bench at power-on: no vibration, ``power_on_s`` 0 — the datasheet profile,
which keeps the model exactly as it was before benches existed. The fitted values of the study's
bench are in tiltlog.sim.profiles; docs/simulator.md gives each one's source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bench:
    """The environment of one trial."""

    #: RMS linear acceleration of the vibration, g, horizontal in the tilt plane and vertical.
    #: Only the horizontal part turns the accelerometer angle (vertical acceleration only scales
    #: the specific force along gravity).
    vibration_h_g: float = 0.0
    vibration_v_g: float = 0.0
    vibration_hz: float = 100.0  # centre of the band
    vibration_band_hz: float = 1.0  # width of the band the tones are drawn from
    vibration_tones: int = 12
    #: Seconds the board had been powered when this trial's program started (warm-up clock).
    power_on_s: float = 0.0

    @property
    def vibrates(self) -> bool:
        return self.vibration_h_g > 0.0 or self.vibration_v_g > 0.0


class Vibration:
    """The bench's vibration for one seed: ``tones`` sinusoids of random frequency in the band
    and random phase, of equal amplitude, summing to the bench's RMS. Drawn from a generator of
    its own, so the sensor's noise is the same draw with and without vibration."""

    def __init__(self, bench: Bench, seed: int) -> None:
        rng = np.random.default_rng([seed, 0x71B])
        m = max(1, bench.vibration_tones)
        self.hz = bench.vibration_hz + bench.vibration_band_hz * (rng.random(m) - 0.5)
        self.phase = rng.random(m) * 2.0 * math.pi
        unit = math.sqrt(2.0 / m)  # m tones of amplitude a have an RMS of a·sqrt(m/2)
        self.h_g = bench.vibration_h_g * unit
        self.v_g = bench.vibration_v_g * unit

    def __call__(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(horizontal, vertical) linear acceleration in g at times ``t_s``."""
        wave = np.sin(np.multiply.outer(t_s, 2.0 * math.pi * self.hz) + self.phase).sum(axis=1)
        return self.h_g * wave, self.v_g * wave
