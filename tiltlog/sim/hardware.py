"""Wires the simulated hardware together: scenario → sensor model → MPU6050 → I2C bus, one clock."""

from __future__ import annotations

from dataclasses import dataclass, replace

from tiltlog.sim.bench import Bench
from tiltlog.sim.clock import VirtualClock
from tiltlog.sim.i2c_bus import EioSchedule, EmulatedI2C
from tiltlog.sim.mpu6050_emulator import EmulatedMPU6050
from tiltlog.sim.profiles import profile
from tiltlog.sim.scenarios import Scenario, study_durations
from tiltlog.sim.sensor_model import SensorModel, SensorParams


@dataclass(frozen=True)
class SimulatedHardware:
    """Everything below the firmware: pass ``clock`` as its ``time`` and ``i2c`` as its bus."""

    scenario: Scenario
    clock: VirtualClock
    i2c: EmulatedI2C
    chip: EmulatedMPU6050
    model: SensorModel


def build_hardware(
    scenario: Scenario,
    *,
    params: SensorParams | None = None,
    call_cost_ns: int = 2_000,
    start_us: int = 0,
    i2c_freq: int = 400_000,
    eio: EioSchedule | None = None,
) -> SimulatedHardware:
    """The board for ``scenario``: its seed and noise scale go into the sensor model, its
    profile chooses the sensor's parameters (unless ``params`` are given) and the bench."""
    base = params if params is not None else profile(scenario.profile).params
    model = SensorModel(
        scenario.truth,
        base.scaled(base.noise_scale * scenario.noise_scale),
        seed=scenario.seed,
        bench=bench_of(scenario),
    )
    clock = VirtualClock(call_cost_ns=call_cost_ns, start_us=start_us)
    chip = EmulatedMPU6050(model, clock)
    i2c = EmulatedI2C(clock, [chip], freq=i2c_freq, eio=eio)
    return SimulatedHardware(scenario, clock, i2c, chip, model)


def bench_of(scenario: Scenario) -> Bench:
    """The bench of ``scenario``'s profile, at the point of the session its trial starts."""
    chosen = profile(scenario.profile)
    if chosen.session is None:
        return chosen.bench
    start = chosen.session.power_on_s(scenario.experiment, scenario.trial, study_durations())
    return replace(chosen.bench, power_on_s=start)
