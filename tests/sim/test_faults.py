"""Every fault the simulated device injects shows up in the host decoder's counters exactly as
many times as it was injected (the mapping is FaultCounts' docstring)."""

from __future__ import annotations

import numpy as np
import pytest
import serial

from tiltlog.errors import FaultSpecError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.sim.device import READ_DISCONNECTED, WRITE_DISCONNECTED
from tiltlog.sim.faults import FaultPlan, parse_faults
from tiltlog.wire.decoder import Hello, Log, Reset, Status

from .streaming import Capture, capture, open_sim


def run(url: str, seconds: float) -> Capture:
    return capture(url, seconds, drain=True)  # with what the last slice left


def assert_link_counts_match(cap: Capture) -> None:
    st, fc = cap.stats, cap.port.fault_counts
    damaged = fc.bit_errors + fc.dropped_bytes
    assert st.crc_errors == damaged
    assert st.sequence_gaps == damaged + fc.stalls_with_loss
    assert st.frames_lost == damaged + fc.stall_frames
    assert st.bytes_discarded == fc.garbage_bytes + fc.damaged_bytes
    assert st.lines_discarded == fc.garbage_runs + damaged
    assert st.text_lines == fc.text_lines
    assert st.resets == fc.resets
    assert st.frames_truncated == st.frames_malformed == 0


def test_parse_faults():
    plan = parse_faults("bitflip:2, drop:0.5,stall:5/0.25,reset:9,reset:3,unplug:20,eio_at:1/0.1")
    assert plan == FaultPlan(
        bitflip_per_s=2.0,
        drop_per_s=0.5,
        stalls=((5.0, 0.25),),
        resets_s=(3.0, 9.0),
        unplug_s=20.0,
        eio_windows=((1.0, 0.1),),
    )
    assert parse_faults("") == FaultPlan()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("flip:1", "There is no simulator fault 'flip'; the faults are bitflip, drop,"),
        ("bitflip", "The fault 'bitflip' needs a value, written as bitflip:VALUE."),
        ("bitflip:often", "The fault 'bitflip:often' needs a number, not 'often'."),
        ("drop:-1", "The fault 'drop:-1' needs a value 0 or more, not '-1'."),
        ("stall:5", "The fault 'stall:5' needs a start and a length in seconds, written as"),
        ("stall:5/0", "The fault 'stall:5/0' needs a value greater than 0, not '0'."),
        ("text:1,text:2", "The fault 'text' is given twice; give it once."),
    ],
)
def test_bad_fault_items_are_refused_with_one_sentence(text, message):
    with pytest.raises(FaultSpecError) as err:
        parse_faults(text)
    assert str(err.value).startswith(message)
    assert str(err.value).endswith(".") and str(err.value).count(". ") == 0


def test_link_faults_are_counted_exactly():
    cap = run(
        "sim://static?rate=1000&seed=7&faults=bitflip:30,drop:30,garbage:30,text:15,traceback:5", 4
    )
    fc = cap.port.fault_counts
    assert min(fc.bit_errors, fc.dropped_bytes, fc.garbage_runs) > 60
    assert fc.tracebacks > 5 and fc.text_lines > 60 + 4 * 5
    assert_link_counts_match(cap)
    tracebacks = [r for r in cap.events if getattr(r, "text", "").startswith("Traceback")]
    assert len(tracebacks) == fc.tracebacks


def test_a_stall_is_a_sequence_gap_and_dropped_samples_on_the_board():
    cap = run("sim://static?rate=200&faults=stall:2/0.5", 4)
    fc = cap.port.fault_counts
    assert (fc.stalls, fc.stalls_with_loss) == (1, 1)
    assert fc.stall_samples == 100  # 0.5 s at 200 Hz
    assert fc.stall_frames == 101  # and the STATUS due 2 s after streaming began (0.38 s)
    assert_link_counts_match(cap)
    assert cap.stats.sequence_gaps == 1 and cap.stats.frames_lost == 101
    # The board counted them itself: its next STATUS says so.
    assert cap.of(Status)[-1].dropped == 100
    t = cap.column("t_us") * 1e-6
    assert np.max(np.diff(t)) == pytest.approx(0.505, abs=0.001)


def test_board_resets_restart_sequence_and_clock_while_physics_goes_on():
    cap = run("sim://static?rate=100&faults=reset:2,reset:4.5", 6)
    fc = cap.port.fault_counts
    assert fc.resets == 2
    assert_link_counts_match(cap)
    hellos = cap.of(Hello)
    assert [h.seq for h in hellos] == [0, 0, 0]
    resets = cap.of(Reset)
    assert [r.reason for r in resets] == ["hello", "hello"]
    boot = cap.column("boot")
    t_us = cap.column("t_us")
    for b in (1, 2):
        first = t_us[boot == b][0]
        assert first < 500_000  # ticks restarted: calibration takes ~0.4 s after the reset
    assert cap.port.device.boots == 3
    assert cap.port.device.virtual_time_s > 6


def test_a_pulled_cable_fails_like_pyserials_posix_port():
    port = open_sim("sim://static?rate=500&faults=unplug:1.5", timeout=0.05)
    cap = Capture(port)
    cap.feed(port.read(port.in_waiting))
    cap.start()
    with pytest.raises(serial.SerialException) as err:
        for _ in range(1000):
            cap.feed(port.read(4096))
    assert str(err.value) == READ_DISCONNECTED
    with pytest.raises(serial.SerialException, match=r"^write failed: \[Errno 5\]") as err:
        port.write(b"\xa5")
    assert str(err.value) == WRITE_DISCONNECTED
    assert port.fault_counts.unplugged
    # Everything sent before the pull arrived whole.
    t = cap.column("t_us") * 1e-6
    assert t[-1] == pytest.approx(1.5, abs=0.01)
    assert cap.stats.sequence_gaps == cap.stats.crc_errors == 0


def test_i2c_eio_costs_samples_not_sequence_numbers():
    cap = run("sim://static?rate=1000&faults=eio_at:1/0.05,eio_at:2.5/0.02", 4)
    eio = cap.port.fault_counts.eio
    assert 60 <= eio <= 80  # 70 ms of failing transfers at 1 kHz
    status = cap.of(Status)[-1]
    assert status.i2c_errors == status.dropped == eio
    assert cap.stats.sequence_gaps == 0  # no SAMPLE was sent for a failed read: no seq was used
    t_us = cap.column("t_us").astype(np.int64)
    missing = int(np.sum(np.round(np.diff(t_us) / 1000) - 1))
    assert missing == eio
    logs = cap.of(Log)
    assert len(logs) == 2 and all("I2C read failed" in log.text for log in logs)


def test_random_eio_bursts_are_counted_by_the_bus():
    cap = run("sim://static?rate=1000&seed=3&faults=eio:2,eio_burst:0.01", 3.5)
    eio = cap.port.fault_counts.eio
    assert eio > 10
    fw = cap.port.device.firmware  # one boot: its counters are the bus's
    assert fw.i2c_errors == eio
    t_us = cap.column("t_us").astype(np.int64)
    assert fw.dropped == int(np.sum(np.round(np.diff(t_us) / 1000) - 1))
    assert cap.stats.sequence_gaps == 0


def test_everything_at_once_is_still_counted_exactly():
    faults = (
        "bitflip:10,drop:10,garbage:10,text:5,traceback:1,stall:1.5/0.2,stall:3/0.1,"
        "reset:2.2,eio_at:4/0.03"
    )
    cap = run(f"sim://wheel?rate=1000&seed=11&faults={faults}", 5)
    fc = cap.port.fault_counts
    assert fc.resets == 1 and fc.stalls == 2 and fc.eio > 0
    assert_link_counts_match(cap)


def test_faults_are_reproducible_with_a_seed():
    def counts(seed: int):
        return run(
            f"sim://static?rate=500&seed={seed}&faults=bitflip:20,garbage:20", 2
        ).port.fault_counts

    assert counts(1) == counts(1)
    assert counts(1) != counts(2)


def test_bp_constants_the_injector_relies_on():
    # Damage is applied after the header; a SAMPLE frame is what it damages.
    assert bp.HEADER_SIZE == 6 and bp.SAMPLE_FRAME_SIZE == 32


def test_a_board_whose_sensor_never_answers_says_why_and_falls_back_to_the_repl():
    port = open_sim("sim://static?faults=eio_at:0/5")
    cap = Capture(port)
    cap.feed(port.read(4096))
    cap.feed(port.read(4096))
    texts = [r.text for r in cap.events if type(r).__name__ == "TextLine"]
    assert texts[0].startswith("tiltlog firmware: the I2C read of WHO_AM_I at address 0x68 failed")
    assert texts[1] == "wiring (config.py): SDA GP4, SCL GP5 on I2C0"
    assert texts[2].startswith("MicroPython v1.")
    assert cap.stats.frames_ok == 0 and port.device.firmware is None
