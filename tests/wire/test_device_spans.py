"""Which samples each tiltlog.device record describes (tiltlog.wire.device_info.device_spans),
and the recorder writing one record per boot through the real writer and reader."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tests.helpers.recordings import record_bytes
from tests.helpers.streams import HELLO, raw_for
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording.reader import open_recording
from tiltlog.wire.device_info import DeviceInfo, DeviceRecord, device_spans

BOOT0 = DeviceInfo.from_hello(HELLO)
BOOT1 = replace(BOOT0, gyro_bias_x=BOOT0.gyro_bias_x + 500.0)
FILTER = replace(BOOT1, q_angle=0.01)  # the same boot after SET_FILTER


def _spans(records, boot, times):
    return [(s.lo, s.hi, s.boot, s.device, s.own) for s in device_spans(records, boot, times)]


def test_each_record_applies_after_its_stored_time_and_boots_cut_too():
    boot = np.array([0, 0, 0, 1, 1, 1, 1])
    times = np.array([0, 10, 20, 30, 40, 50, 60])
    records = [
        DeviceRecord(BOOT0, 0, -1),
        DeviceRecord(BOOT1, 1, 20),  # the reset's HELLO: after the last sample of boot 0
        DeviceRecord(FILTER, 1, 40),  # SET_FILTER mid-boot
        DeviceRecord(FILTER, 1, 40),  # the recorder repeats the last one at close
    ]
    assert _spans(records, boot, times) == [
        (0, 3, 0, BOOT0, True),
        (3, 5, 1, BOOT1, True),
        (5, 7, 1, FILTER, True),
    ]


def test_a_boot_whose_hello_was_lost_keeps_the_previous_record_and_says_so():
    boot = np.array([0, 0, 1, 1])
    spans = _spans([DeviceRecord(BOOT0, 0, -1)], boot, np.array([0, 10, 20, 30]))
    assert spans == [(0, 2, 0, BOOT0, True), (2, 4, 1, BOOT0, False)]


def test_older_files_without_the_keys_map_one_record_per_boot_or_the_last_to_all():
    boot = np.array([0, 0, 1, 1])
    times = np.array([0, 10, 20, 30])
    one_per_boot = [DeviceRecord(BOOT0, None, None), DeviceRecord(BOOT1, None, None)]
    assert _spans([*one_per_boot, one_per_boot[-1]], boot, times) == [
        (0, 2, 0, BOOT0, True),
        (2, 4, 1, BOOT1, True),
    ]
    three = [DeviceRecord(BOOT0, None, None), DeviceRecord(BOOT1, None, None),
             DeviceRecord(FILTER, None, None)]  # fmt: skip
    assert _spans(three, boot, times) == [(0, 2, 0, FILTER, True), (2, 4, 1, FILTER, True)]


def test_no_samples_still_gives_one_span_and_no_records_none():
    assert len(device_spans([DeviceRecord(BOOT0, 0, -1)], np.zeros(0), np.zeros(0))) == 1
    assert device_spans([], np.zeros(3), np.arange(3)) == ()


def test_the_recorder_writes_one_record_per_boot_with_its_own_calibration(tmp_path):
    """A board that resets sends HELLO (seq 0) again with its new calibration."""
    enc = bp.Encoder()
    data = bytearray(enc.hello(HELLO))
    raw = raw_for(30.0)
    for k in range(50):
        data += enc.sample(1000 + 10_000 * k, raw, 30.0)
    enc = bp.Encoder()  # the reset: sequence numbers start over
    data += enc.hello({**HELLO, "gyro_bias_x": HELLO["gyro_bias_x"] + 500.0})
    for k in range(30):
        data += enc.sample(5000 + 10_000 * k, raw, 30.0)
    path = tmp_path / "reset.mcap"
    record_bytes(path, bytes(data))
    rec = open_recording(path)
    samples = rec.load_samples()
    spans = rec.device_spans(samples)
    assert [(s.lo, s.hi, s.boot, s.own) for s in spans] == [(0, 50, 0, True), (50, 80, 1, True)]
    assert [s.device.gyro_bias_x for s in spans] == [
        HELLO["gyro_bias_x"],
        HELLO["gyro_bias_x"] + 500.0,
    ]
    assert [(r.boot, r.after_ns) for r in rec.device_records][:2] == [
        (0, -1),
        (1, int(samples.device_time_ns[49])),
    ]
