"""The firmware loop on CPython against the fakes: schedule, counters, errors, commands."""

from __future__ import annotations

import math
import struct

import pytest

from tests.firmware import fakes, streams
from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware import config as fwconfig
from tiltlog.firmware import main, mpu6050

PERIOD = fakes.TICKS_PERIOD
HOST = bp.Encoder()


def make(start_us=0, bus=None, led=None, per_call_us=0, **config):
    config.setdefault("calib_samples", 8)
    bus = bus or fakes.FakeMPU6050Bus()
    clock = fakes.FakeClock(start_us=start_us, per_call_us=per_call_us)
    port = fakes.FakePort()
    fw = main.Firmware(bus, clock, port, config=config, led=led)
    fw.start()
    return fw, bus, clock, port


def cmd(ftype, fmt=None, *values):
    return bytes(HOST.command(ftype, fmt, *values))


def drive(fw, clock, slots, jitter=0):
    """step() and sleep to its deadline until `slots` more sample slots have gone by."""
    target = fw.samples + fw.dropped + slots
    while fw.running and fw.samples + fw.dropped < target:
        clock.advance_to(fw.step())
        clock.sleep_us(jitter)


def frames(port):
    return streams.split_frames(bytes(port.out))


def sample_times(port):
    return [bp.unpack_sample(p)[0] for _, _, p in streams.of_type(frames(port), bp.SAMPLE)]


def diffs(times):
    return [(b - a) % PERIOD for a, b in zip(times, times[1:])]


# ---- start-up ----


def test_start_calibrates_and_sends_hello_with_seq_0():
    fw, bus, _, port = make(calib_samples=20)
    ((ftype, seq, payload),) = frames(port)
    assert (ftype, seq) == (bp.HELLO, 0)
    hello = bp.unpack_hello(payload)
    gyro = [fakes.raw_values(k)[4:] for k in range(20)]
    for axis, name in enumerate(("gyro_bias_x", "gyro_bias_y", "gyro_bias_z")):
        assert hello[name] == streams.f32(sum(g[axis] for g in gyro) / 20)
    assert (hello["acc_num_axis"], hello["acc_den_axis"], hello["gyro_axis"]) == (1, 2, 0)
    assert hello["sample_rate_hz"] == 100 and hello["ticks_period"] == PERIOD
    assert hello["gyro_lsb_per_dps"] == 131.0 and hello["accel_lsb_per_g"] == 16384
    assert hello["q_angle"] == streams.f32(0.001)
    assert not fw.streaming and fw.samples == 0 and bus.reads == 20


def test_start_without_a_sensor_raises_the_clear_error():
    with pytest.raises(mpu6050.SensorError, match="ENODEV"):
        make(bus=fakes.FakeMPU6050Bus(absent=True))


def test_an_mpu6500_runs_with_a_warning_in_a_log_frame():
    _, _, _, port = make(bus=fakes.FakeMPU6050Bus(who_am_i=0x70))
    ((_, _, payload),) = streams.of_type(frames(port), bp.LOG)
    assert payload[0] == bp.LOG_WARNING and "MPU6500" in bp.unpack_text(payload, 1)


def test_unknown_setting_is_refused():
    with pytest.raises(ValueError, match="unknown firmware setting: sample_rate"):
        fwconfig.settings({"sample_rate": 100})


def test_idle_until_start_and_autostart_streams_at_once():
    fw, _, clock, port = make()
    for _ in range(50):
        clock.advance_to(fw.step())
    assert fw.samples == 0 and not streams.of_type(frames(port), bp.SAMPLE)
    fw, _, clock, port = make(autostart=True)
    drive(fw, clock, 5)
    assert fw.samples == 5


# ---- schedule ----


@pytest.mark.parametrize("rate", [100, 1000, 333])
def test_fixed_rate_schedule_does_not_drift_with_jitter(rate):
    fw, _, clock, port = make(sample_rate_hz=rate, autostart=True)
    drive(fw, clock, 200, jitter=7)  # every wake-up 7 us late: absorbed, not accumulated
    period = round(1e6 / rate)
    d = diffs(sample_times(port))
    # The first sample (autostart) is on time, every later one 7 us late: one step of 7 us,
    # then exactly the period again.
    assert d[0] == period + 7 and set(d[1:]) == {period}
    assert fw.overruns == 0


def test_schedule_and_dt_survive_the_ticks_wrap():
    fw, _, clock, port = make(start_us=PERIOD - 300_000, sample_rate_hz=1000, autostart=True)
    drive(fw, clock, 600)
    times = sample_times(port)
    assert any(b < a for a, b in zip(times, times[1:]))  # ticks_us wrapped mid-run
    assert set(diffs(times)) == {1000}
    assert all(board == mine for board, mine in streams.replay_angles(frames(port)))


def test_an_overrun_is_counted_once_and_the_schedule_reanchored_without_a_burst():
    fw, _, clock, port = make(sample_rate_hz=1000, autostart=True)
    drive(fw, clock, 10)
    clock.sleep_us(3500)  # the loop stalls for 3.5 periods
    drive(fw, clock, 10)
    d = diffs(sample_times(port))
    assert fw.overruns == 1
    assert d.count(1000) == len(d) - 1 and max(d) == 4500  # one long gap, then the rate again
    assert min(d) == 1000  # no catch-up burst


def test_late_by_less_than_a_period_keeps_the_grid():
    fw, _, clock, port = make(sample_rate_hz=1000, autostart=True)
    drive(fw, clock, 5)
    clock.sleep_us(990)
    drive(fw, clock, 5)
    d = diffs(sample_times(port))
    assert fw.overruns == 0 and 1990 in d and 10 in d and sum(d) == 1000 * len(d)


def test_step_returns_the_deadline_and_does_not_sample_early():
    fw, _, clock, port = make(sample_rate_hz=100, autostart=True)
    deadline = fw.step()
    assert fw.samples == 1 and fw.step() == deadline and fw.samples == 1
    clock.sleep_us(9999)
    assert fw.step() == deadline and fw.samples == 1
    clock.sleep_us(1)
    fw.step()
    assert fw.samples == 2


# ---- hazards: I2C errors, a host that stops reading ----


def test_i2c_eio_is_counted_dropped_and_logged_at_most_once_a_second():
    bus = fakes.FakeMPU6050Bus(fail_reads=set(range(30, 230)) | {300})
    fw, _, clock, port = make(bus=bus, sample_rate_hz=100, autostart=True)
    drive(fw, clock, 400)
    assert fw.i2c_errors == 201 and fw.dropped == 201 and fw.samples == 199
    logs = [bp.unpack_text(p, 1) for _, _, p in streams.of_type(frames(port), bp.LOG)]
    assert logs == [
        "I2C read failed (errno 5): 1 failed reads so far",
        "I2C read failed (errno 5): 101 failed reads so far",
        "I2C read failed (errno 5): 201 failed reads so far",
    ]


def test_a_port_that_would_block_drops_samples_and_never_blocks():
    fw, _, clock, port = make(sample_rate_hz=1000, autostart=True)
    drive(fw, clock, 10)
    port.blocked = True
    drive(fw, clock, 25)
    port.blocked = False
    drive(fw, clock, 10)
    assert (fw.samples, fw.dropped) == (20, 25)
    seqs = [s for t, s, _ in frames(port) if t == bp.SAMPLE]
    assert seqs[10] - seqs[9] == 26  # the host sees exactly 25 frames missing


def test_status_once_a_second_with_the_counters():
    bus = fakes.FakeMPU6050Bus(fail_reads={50})
    fw, _, clock, port = make(bus=bus, sample_rate_hz=100, autostart=True)
    drive(fw, clock, 250)
    status = [
        bp.unpack_fields(bp.STATUS_FIELDS, bp.STATUS_FMT, p)
        for _, _, p in streams.of_type(frames(port), bp.STATUS)
    ]
    assert len(status) == 2
    assert [s["t_us"] - status[0]["t_us"] for s in status] == [0, 1_000_000]
    assert status[1]["samples"] == 200 and status[1]["i2c_errors"] == 1
    assert status[1]["dropped"] == 1 and status[1]["overruns"] == 0
    assert status[1]["uptime_ms"] == 1000 + status[0]["uptime_ms"]


# ---- the filter as the host can replay it ----


def test_sample_angles_are_the_filter_of_the_raw_values_as_sent():
    fw, _, clock, port = make(sample_rate_hz=500, autostart=True)
    drive(fw, clock, 400, jitter=3)
    pairs = streams.replay_angles(frames(port))
    assert len(pairs) == 400 and all(board == mine for board, mine in pairs)
    # The first sample starts the filter at the accelerometer angle itself.
    _, raw, angle = bp.unpack_sample(streams.of_type(frames(port), bp.SAMPLE)[0][2])
    assert angle == streams.f32(math.degrees(math.atan2(raw[1], raw[2])))


# ---- commands ----


def answers(port, since):
    return streams.split_frames(bytes(port.out[since:]))


def send(fw, clock, port, *commands):
    mark = len(port.out)
    for c in commands:
        port.feed(c)
        clock.advance_to(fw.step())
    return [(t, p) for t, _, p in answers(port, mark) if t != bp.SAMPLE]


def error_code(payload):
    return struct.unpack_from(bp.ERROR_FMT, payload)[2]


def test_start_stop_and_the_led():
    led = fakes.FakeLED()
    fw, _, clock, port = make(led=led)
    got = send(fw, clock, port, cmd(bp.CMD_START))
    assert got[0][0] == bp.ACK and fw.streaming and led.lit
    drive(fw, clock, 5)
    got = send(fw, clock, port, cmd(bp.CMD_STOP))
    assert [t for t, _ in got] == [bp.ACK] and not fw.streaming and not led.lit
    n = fw.samples
    for _ in range(20):
        clock.advance_to(fw.step())
    assert fw.samples == n


def test_an_led_with_only_value_works_too():
    class ValuePin:
        v = None

        def value(self, v):
            self.v = v

    pin = ValuePin()
    fw, _, clock, port = make(led=pin)
    send(fw, clock, port, cmd(bp.CMD_START))
    assert pin.v == 1
    send(fw, clock, port, cmd(bp.CMD_STOP))
    assert pin.v == 0


@pytest.mark.parametrize(
    ("frame", "code"),
    [
        (cmd(bp.CMD_START, "<B", 1), bp.ERR_BAD_PAYLOAD),
        (cmd(bp.CMD_SET_RATE), bp.ERR_BAD_PAYLOAD),
        (cmd(bp.CMD_SET_RATE, "<H", 0), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_SET_RATE, "<H", 1001), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_SET_FILTER, "<ff", 1.0, 1.0), bp.ERR_BAD_PAYLOAD),
        (cmd(bp.CMD_SET_FILTER, "<fff", 0.001, float("nan"), 0.03), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_SET_FILTER, "<fff", 0.001, 0.003, float("inf")), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_SET_FILTER, "<fff", 0.0, 0.003, 0.03), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_CALIBRATE, "<H", 0), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_CALIBRATE, "<H", 20000), bp.ERR_BAD_VALUE),
        (cmd(bp.CMD_GET_INFO, "<H", 1), bp.ERR_BAD_PAYLOAD),
        (cmd(bp.HELLO), bp.ERR_UNKNOWN_COMMAND),  # a board->host type is no command
        (cmd(0xEE), bp.ERR_UNKNOWN_COMMAND),
    ],
)
def test_bad_commands_get_an_error_with_the_commands_seq_and_change_nothing(frame, code):
    fw, _, clock, port = make()
    before = fw.info()
    (got,) = send(fw, clock, port, frame)
    assert got[0] == bp.ERROR and error_code(got[1]) == code
    ftype, seq = frame[3], struct.unpack_from("<H", frame, 4)[0]
    assert struct.unpack_from(bp.ERROR_FMT, got[1])[:2] == (ftype, seq)
    assert bp.unpack_text(got[1], bp.ERROR_SIZE)  # a reason, in words
    assert fw.info() == before and not fw.streaming and fw.running


@pytest.mark.parametrize("rate", [1, 1000])
def test_set_rate_acks_then_sends_hello_and_samples_at_the_new_rate(rate):
    fw, _, clock, port = make(autostart=True)
    drive(fw, clock, 3)
    got = send(fw, clock, port, cmd(bp.CMD_SET_RATE, "<H", rate))
    assert [t for t, _ in got] == [bp.ACK, bp.HELLO]
    assert bp.unpack_hello(got[1][1])["sample_rate_hz"] == rate
    mark = len(port.out)
    drive(fw, clock, 4)
    times = [bp.unpack_sample(p)[0] for t, _, p in answers(port, mark) if t == bp.SAMPLE]
    assert set(diffs(times)) == {1_000_000 // rate}


def test_set_filter_changes_the_parameters_and_says_so_in_a_hello():
    fw, _, clock, port = make(autostart=True)
    got = send(fw, clock, port, cmd(bp.CMD_SET_FILTER, "<fff", 0.01, 0.02, 0.5))
    assert [t for t, _ in got] == [bp.ACK, bp.HELLO]
    hello = bp.unpack_hello(got[1][1])
    assert (hello["q_angle"], hello["q_bias"], hello["r_measure"]) == tuple(
        streams.f32(x) for x in (0.01, 0.02, 0.5)
    )
    drive(fw, clock, 50)
    assert all(board == mine for board, mine in streams.replay_angles(frames(port)))


def test_calibrate_remeasures_the_bias_then_hello():
    fw, bus, clock, port = make(calib_samples=4)
    first = fw.bias
    got = send(fw, clock, port, cmd(bp.CMD_CALIBRATE, "<H", 30))
    assert [t for t, _ in got] == [bp.ACK, bp.HELLO] and bus.reads == 34
    expected = streams.f32(sum(fakes.raw_values(k)[4] for k in range(4, 34)) / 30)
    assert bp.unpack_hello(got[1][1])["gyro_bias_x"] == expected != first[0]


def test_calibrate_with_the_sensor_gone_is_an_error_not_a_crash():
    bus = fakes.FakeMPU6050Bus()
    fw, _, clock, port = make(bus=bus)
    bus.fail_reads = set(range(1000))
    (got,) = send(fw, clock, port, cmd(bp.CMD_CALIBRATE, "<H", 20))
    assert got[0] == bp.ERROR and error_code(got[1]) == bp.ERR_SENSOR
    assert "calibration failed" in bp.unpack_text(got[1], bp.ERROR_SIZE)
    assert fw.running


def test_get_info_is_hello_then_ack():
    fw, _, clock, port = make()
    got = send(fw, clock, port, cmd(bp.CMD_GET_INFO))
    assert [t for t, _ in got] == [bp.HELLO, bp.ACK]
    assert bp.unpack_hello(got[0][1]) == bp.unpack_hello(frames(port)[0][2])


def test_commands_split_across_reads_and_among_garbage_are_found():
    fw, _, clock, port = make()
    frame = cmd(bp.CMD_START)
    send(fw, clock, port, b"\xa5garbage\xa5\x5a\x00" + frame[:5], frame[5:])
    assert fw.streaming


# ---- the way back to the REPL ----


def test_exit_acks_and_leaves_the_loop():
    fw, _, clock, port = make(autostart=True)
    got = send(fw, clock, port, cmd(bp.CMD_EXIT))
    assert got[-1][0] == bp.ACK and not fw.running and not fw.streaming


@pytest.mark.parametrize("chunks", [[b"\r\x03\x03"], [b"\x03", b"\x03"], [b"x\x03", b"\x03\x01"]])
def test_ctrl_c_twice_while_idle_leaves_the_loop(chunks):
    fw, _, clock, port = make()
    send(fw, clock, port, *chunks)
    assert not fw.running


def test_ctrl_c_twice_while_streaming_is_only_data():
    fw, _, clock, port = make(autostart=True)
    send(fw, clock, port, b"\x03\x03", b"\x03")
    drive(fw, clock, 3)
    assert fw.running and fw.streaming


def test_single_ctrl_c_bytes_apart_do_not_leave():
    fw, _, clock, port = make()
    send(fw, clock, port, b"\x03a\x03", b"b\x03")
    assert fw.running


def test_run_moves_ctrl_c_out_of_the_way_and_restores_it(monkeypatch):
    calls = []
    monkeypatch.setattr(main, "_kbd_intr", calls.append)
    fw, _, clock, port = make(per_call_us=1, autostart=True, sample_rate_hz=1000)

    fw.run(max_samples=30)
    assert calls == [-1, 3] and fw.samples == 30
    assert set(diffs(sample_times(port))) == {1000}  # sleep + spin keeps the rate
    port.feed(cmd(bp.CMD_EXIT))
    fw.run()  # returns by itself: CMD_EXIT
    assert calls == [-1, 3, -1, 3] and not fw.running


# ---- per-sample arithmetic without heap allocations (issue 13) ----


def bits(x):
    return struct.pack("<d", x)  # tells -0.0 from 0.0, which == does not


@pytest.mark.parametrize("sign", [1, -1, 2])
def test_the_gyro_rate_is_the_documented_formula_to_the_bit(sign):
    # For sign +-1 the firmware divides by sign * lsb (one float fewer on the board); other
    # signs take the formula as written. Every int16 count, a bias that hits it exactly too.
    fw, *_ = make(gyro_sign=sign)
    for bias in (fw._gyro_bias, 40.0, -12.25):
        fw._gyro_bias = bias
        for g in range(-32768, 32768):
            assert bits(fw._gyro_rate(g)) == bits(sign * (g - bias) / fw.gyro_lsb)


@pytest.mark.parametrize("sign", [1, -1])
def test_samples_decode_ints_and_reuse_rates_as_the_literal_formulas(sign):
    # The int16 axes read from the raw bytes, and the rate looked up for a count seen before,
    # give the filter exactly the inputs of unpack(">7h") and the formula, sample by sample.
    fw, bus, clock, port = make(gyro_sign=sign, calib_samples=4)
    port.feed(cmd(bp.CMD_START))
    seen = []
    update = fw._update

    def spy(acc, rate, dt):
        seen.append((acc, rate, dt))
        return update(acc, rate, dt)

    fw._update = spy
    drive(fw, clock, 600)
    bias = fw.bias[0]
    reads = bus.served[4 + 1 :]  # after the calibration; the first sample only resets
    expected = []
    for k in reads:
        _, ay, az, _, gx, _, _ = fakes.raw_values(k)
        expected.append((math.degrees(math.atan2(ay, az)), sign * (gx - bias) / fw.gyro_lsb))
    assert len(seen) == len(reads) == 599
    assert [(bits(a), bits(r)) for a, r, _ in seen] == [(bits(a), bits(r)) for a, r in expected]
    assert len({fakes.raw_values(k)[4] for k in reads}) < 200  # most rates were looked up
    assert {dt for _, _, dt in seen} == {0.01}  # 100 Hz, no jitter: one dt, one float


@pytest.mark.parametrize("n", [0, 1, 2**30 - 1, 2**30, 2**31, 2**32 - 1, 2**32, 2**40 + 5, -1])
def test_status_counters_wrap_at_32_bits_as_before(n):
    assert main._u32(n) == n & 0xFFFFFFFF
