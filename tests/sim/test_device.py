"""The simulated device runs the firmware's own loop on the emulated MPU6050: what the host
decodes through sim:// must be the physics the sensor model promises."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tiltlog.firmware import binary_protocol as bp
from tiltlog.sim import static_acc_angle_std_deg
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.url import parse_sim_url
from tiltlog.wire.columns import pack_truth_frames
from tiltlog.wire.decoder import Ack, Hello, Status

from .streaming import Capture, acc_angle_deg, capture, open_sim

G = 9.80665


def test_boots_with_hello_then_idles_until_start():
    port = open_sim("sim://static?seed=4")
    cap = Capture(port)
    cap.feed(port.read(4096))
    hellos = cap.of(Hello)
    assert len(hellos) == 1 and hellos[0].seq == 0
    assert hellos[0].info["sample_rate_hz"] == 100
    for _ in range(5):
        cap.feed(port.read(4096))  # idle: the board says nothing more
    assert cap.stats.frames_by_type.get(bp.SAMPLE, 0) == 0
    begin = port.device.virtual_time_s
    cap.start()
    cap.pump(seconds=0.5)
    elapsed = port.device.virtual_time_s - begin
    assert elapsed >= 0.5
    assert abs(cap.stats.frames_by_type[bp.SAMPLE] - 100 * elapsed) <= 2


def test_static_noise_of_the_accelerometer_angle_matches_the_model():
    cap = capture("sim://static?rate=100&duration=30&seed=1", 30)
    angle = acc_angle_deg(cap.column("raw"), cap.hello())
    expected = static_acc_angle_std_deg()
    assert len(angle) >= 2990
    assert abs(np.std(angle) / expected - 1) < 0.10


def test_a_30_degree_hold_reads_back_within_0_3_degrees():
    cap = capture("sim://angles?angles=0,30&hold=4&move=1&rate=200&seed=2", 9.2)
    hold = cap.port.scenario.holds[1]
    t = cap.column("t_us") * 1e-6  # one boot, no wrap: ticks are seconds since power-on
    angle = acc_angle_deg(cap.column("raw"), cap.hello())
    inside = (t > hold.start_s + 0.5) & (t < hold.end_s)
    assert inside.sum() > 500
    assert abs(angle[inside].mean() - 30.0) < 0.3
    early = t < 3.5
    assert abs(angle[early].mean()) < 0.3


def test_wheel_centripetal_acceleration_shows_on_the_accelerometer_z_axis():
    # The sensor turns with the wheel at radius r on its +Z side: gravity averages out over
    # whole turns, the centripetal term -w^2 r stays on z. 30 rpm, 0.1 m: -0.1006 g.
    rpm, radius = 60.0, 0.1
    cap = capture(f"sim://wheel?rpm={rpm:g}&radius={radius:g}&rest=1&spinup=1&rate=500", 8.2)
    lsb = cap.hello().info["accel_lsb_per_g"]
    t = cap.column("t_us") * 1e-6
    az = cap.column("raw")[:, 2] / lsb
    turning = (t >= 3.0) & (t < 8.0)  # five whole turns at 1 turn per second
    omega = rpm / 60 * 2 * np.pi
    assert az[turning].mean() == pytest.approx(-(omega**2) * radius / G, abs=0.005)
    assert az[t < 0.9].mean() == pytest.approx(1.0, abs=0.01)  # at rest on top
    still = capture("sim://wheel?rpm=60&radius=0&rest=1&spinup=1&rate=500", 8.2)
    t0 = still.column("t_us") * 1e-6
    az0 = still.column("raw")[:, 2] / lsb
    assert abs(az0[(t0 >= 3.0) & (t0 < 8.0)].mean()) < 0.005


def test_one_truth_frame_per_sample_with_its_seq_and_time():
    cap = capture("sim://angles?angles=10,20&hold=1&move=0.5&rate=250&seed=3", 3)
    seq = cap.column("seq")
    t_us = cap.column("t_us")
    truths = cap.truths()
    assert len(truths) == len(seq) > 600
    assert [tr.seq for tr in truths] == seq.tolist()
    assert [tr.t_us for tr in truths] == t_us.tolist()
    angles = np.array([tr.angle_deg for tr in truths])
    t = t_us * 1e-6
    # The motion starts when the board has booted and calibrated, not at power-on.
    origin = cap.port.device.motion_start_s
    assert 0.3 < origin < 0.5
    moving = t - origin
    assert np.allclose(angles[moving < 1.0], 10.0)
    assert np.allclose(angles[(moving > 1.5) & (moving < 2.5)], 20)
    # The truth belongs to the instant the burst read began, which is the sample's time.
    expected = cap.port.scenario.truth(t).angle_deg
    assert np.max(np.abs(angles - expected)) < 1e-3


def test_truth_frames_are_the_protocol_encoders_bytes():
    rng = np.random.default_rng(0)
    seq = rng.integers(0, 65536, 50)
    t_us = rng.integers(0, 2**30, 50)
    angle = rng.normal(0, 400, 50)
    rate = rng.normal(0, 200, 50)
    enc = bp.Encoder()
    expected = b"".join(
        bytes(enc.truth(int(s), int(t), float(a), float(r)))
        for s, t, a, r in zip(seq, t_us, angle, rate, strict=True)
    )
    assert pack_truth_frames(seq, t_us, angle, rate) == expected


def test_after_the_scenario_the_board_runs_on_and_the_truth_holds():
    port = open_sim("sim://wheel?rpm=30&duration=3&rest=1&rate=100")
    assert port.scenario_duration_s == 3.0
    cap = Capture(port)
    cap.feed(port.read(4096))
    cap.start()
    cap.pump(seconds=5)
    truths = cap.truths()
    t = np.array([tr.t_us for tr in truths]) * 1e-6 - port.device.motion_start_s
    rate = np.array([tr.rate_dps for tr in truths])
    angle = np.array([tr.angle_deg for tr in truths])
    assert t.max() > 4.0
    assert np.all(rate[t < 2.9][-10:] == pytest.approx(180.0))
    assert np.all(rate[t > 3.01] == 0.0)
    assert np.ptp(angle[t > 3.01]) == 0.0


def test_commands_are_answered():
    port = open_sim("sim://static")
    cap = Capture(port)
    cap.feed(port.read(4096))
    seq = cap.command(bp.CMD_GET_INFO)
    cap.feed(port.read(4096))
    hello, ack = cap.events[-2:]
    assert isinstance(hello, Hello) and isinstance(ack, Ack)
    assert (ack.cmd_type, ack.cmd_seq) == (bp.CMD_GET_INFO, seq)

    seq = cap.command(bp.CMD_SET_RATE, bp.SET_RATE_FMT, 250)
    cap.feed(port.read(4096))
    assert cap.hello().info["sample_rate_hz"] == 250
    assert any(isinstance(r, Ack) and r.cmd_seq == seq for r in cap.events)
    cap.start()
    cap.pump(seconds=2.2)
    steps = np.diff(cap.column("t_us").astype(np.int64))
    assert np.median(steps) == 4000
    assert len(cap.of(Status)) == 2

    cap.command(bp.CMD_STOP)
    cap.pump(seconds=0.1)
    before = cap.stats.frames_by_type[bp.SAMPLE]
    for _ in range(3):
        cap.feed(port.read(65536))
    assert cap.stats.frames_by_type[bp.SAMPLE] == before


def test_exit_hands_the_port_back_to_the_repl():
    port = open_sim("sim://static")
    cap = Capture(port)
    cap.feed(port.read(4096))
    cap.command(bp.CMD_EXIT)
    cap.feed(port.read(4096))
    cap.feed(port.read(4096))
    assert isinstance(cap.events[-1], Ack) or any(isinstance(r, Ack) for r in cap.events)
    assert port.device.firmware.running is False
    texts = [r.text for r in cap.events if type(r).__name__ == "TextLine"]
    assert texts[0].startswith("MicroPython v1.")


def test_same_seed_same_bytes_other_seed_other_bytes():
    def stream(seed: int) -> bytes:
        dev = SimulatedDevice(parse_sim_url(f"sim://steps?seed={seed}&rate=500"))
        data = dev.read(4096, timeout=0)
        dev.write(bytes(bp.Encoder().command(bp.CMD_START)))
        while len(data) < 200_000:
            data += dev.read(7000, timeout=0)  # odd chunks: chunking must not matter
        return data[:200_000]

    assert stream(5) == stream(5)
    assert stream(5) != stream(6)


def test_realtime_speed_follows_the_wall_clock():
    port = open_sim("sim://static?speed=realtime&rate=200", timeout=0.05)
    cap = Capture(port)
    waiting = port.in_waiting  # the HELLO is there at once
    assert waiting == bp.OVERHEAD + bp.HELLO_SIZE
    cap.feed(port.read(waiting))
    begin = time.monotonic()
    assert port.read(1) == b""  # idle: waits for the timeout, then nothing
    assert 0.045 <= time.monotonic() - begin < 2.0  # (the upper bound: a busy machine's margin)
    cap.start()
    begin = time.monotonic()
    while time.monotonic() - begin < 0.4:
        cap.feed(port.read(port.in_waiting or 1))
    wall = time.monotonic() - begin
    samples = cap.stats.frames_by_type[bp.SAMPLE]
    elapsed = (cap.column("t_us")[-1] - cap.column("t_us")[0]) * 1e-6
    # The board's clock keeps pace with the wall clock: never ahead of it, and behind it by at
    # most the wait for the first sample and the last read (0.2 s: a margin for a busy machine).
    assert wall - 0.2 <= elapsed <= wall + 0.001
    assert abs(samples - (200 * elapsed + 1)) <= 1  # 200 Hz, as asked


def test_ticks_can_start_near_the_wrap():
    start = (1 << 30) - 1_000_000  # the wrap comes 1 s after power-on
    cap = capture(f"sim://static?rate=100&ticks_start={start}", 2)
    t_us = cap.column("t_us")
    assert t_us[0] > start and t_us[-1] < t_us[0]  # it wrapped
    assert np.all(np.diff(cap.column("device_time_ns")) > 0)
    assert cap.stats.resets == 0 and cap.stats.sequence_gaps == 0
