# One firmware session against the fakes, run identically by CPython (tests) and by the real
# MicroPython interpreter (wasm): the board's output bytes must come out the same from both.
# MicroPython subset. The modules are passed in, because the board imports them top-level
# (`import main`) and the host as tiltlog.firmware.main.

import struct

# Sensor reads that fail with EIO: three in a row (one LOG: rate-limited), one later.
FAIL_READS = (80, 81, 82, 300)
CALIB = 32
START_US = (1 << 30) - 700000  # ticks_us() wraps 0.7 s into the session


def commands(bp):
    """(slot, [command frames]) to feed when samples + dropped reaches slot.

    The host encoder numbers them; seq 3 is skipped: 03 in both seq bytes is never sent.
    """
    host = bp.Encoder()
    host.seq = 1

    def cmd(ftype, fmt=None, *values):
        return bytes(host.command(ftype, fmt, *values))

    return [
        (0, [cmd(bp.CMD_START)]),
        (60, [cmd(bp.CMD_SET_RATE, "<H", 500)]),
        (120, [cmd(bp.CMD_SET_RATE, "<B", 7), cmd(bp.CMD_SET_RATE, "<H", 5000)]),
        (140, [cmd(bp.CMD_SET_FILTER, "<fff", 0.002, 0.001, 0.05), cmd(0x99)]),
        (170, [cmd(bp.CMD_GET_INFO), cmd(bp.CMD_SET_FILTER, "<fff", 0.002, -1.0, 0.05)]),
        (200, [cmd(bp.CMD_CALIBRATE, "<H", 16)]),
        (260, [b"\x00REPL noise\r\n" + cmd(bp.CMD_SET_RATE, "<H", 1000)]),
        (330, [cmd(bp.CMD_STOP), cmd(bp.CMD_EXIT)]),
    ]


def run(main, bp, fakes, overrun_at=150):
    """Drive main.Firmware step by step in virtual time; return (bytes out, counters)."""
    bus = fakes.FakeMPU6050Bus(fail_reads=FAIL_READS)
    clock = fakes.FakeClock(start_us=START_US)
    port = fakes.FakePort()
    led = fakes.FakeLED()
    fw = main.Firmware(
        bus,
        clock,
        port,
        config={
            "calib_samples": CALIB,
            "sample_rate_hz": 200,
            "spin_us": 0,
            "log_interval_us": 250000,
        },
        uid=b"tiltlog!",
        led=led,
    )
    fw.start()
    script = commands(bp)
    steps = 0
    while fw.running and steps < 100000:
        slot = fw.samples + fw.dropped
        while script and script[0][0] <= slot:
            for frame in script.pop(0)[1]:
                port.feed(frame)
        deadline = fw.step()
        steps += 1
        if fw.samples + fw.dropped == overrun_at and overrun_at:
            clock.sleep_us(7000)  # a stall longer than a period: one overrun, no burst
            overrun_at = 0
        clock.advance_to(deadline)
        clock.sleep_us(fw.samples % 3)  # a little wake-up jitter, as on the board
    counters = (
        fw.samples,
        fw.dropped,
        fw.overruns,
        fw.i2c_errors,
        fw.tx_blocked,
        len(bus.served),
        fw.running,
        led.lit,
    )
    return bytes(port.out), counters, bus.served


def run_loop(main, fakes, n=50):
    """main.Firmware.run() itself, with the spin-wait on (the clock advances 1 us per read)."""
    clock = fakes.FakeClock(start_us=12345, per_call_us=1)
    port = fakes.FakePort()
    fw = main.Firmware(
        fakes.FakeMPU6050Bus(),
        clock,
        port,
        config={"calib_samples": 4, "sample_rate_hz": 1000, "autostart": True},
    )
    fw.start()
    fw.run(max_samples=n)
    # t_us of every SAMPLE frame (32 bytes, type 2 at offset 3; t_us at 6): the schedule.
    times = []
    out = bytes(port.out)
    i = 0
    while i < len(out):
        size = 10 + out[i + 2]
        if out[i + 3] == 2:
            times.append(struct.unpack_from("<I", out, i + 6)[0])
        i += size
    return times, fw.overruns


def streaming(main, fakes, rate_hz=100, jitter_us=0, bus=None):
    """A Firmware streaming from the allocation-free fakes, and a step function for it.

    Each call of the step function is one loop iteration followed by the wait to its deadline,
    plus `k % (jitter_us + 1)` us of wake-up lateness for the k-th sample (0: dt never varies).
    """
    clock = fakes.FakeClock()
    port = fakes.QuietPort()
    fw = main.Firmware(
        bus or fakes.QuietBus(),
        clock,
        port,
        config={"calib_samples": 4, "sample_rate_hz": rate_hz, "spin_us": 0, "autostart": True},
    )
    fw.start()
    jitter = jitter_us + 1

    def step():
        clock.advance_to(fw.step())
        clock.sleep_us(fw.samples % jitter)

    return fw, step


def heap_per_sample(main, fakes, gc, samples=1000, warmup=1500, rate_hz=100, jitter_us=0):
    """Heap bytes the firmware allocates per SAMPLE sent, counted with the collector off.

    MicroPython only (gc.mem_alloc). The warm-up lets the filter's covariance settle, as it
    does in the first seconds of a recording; STATUS frames (one a second) are included.
    """
    fw, step = streaming(main, fakes, rate_hz, jitter_us)
    while fw.samples < warmup:
        step()
    gc.collect()
    gc.disable()
    try:
        first = fw.samples
        before = gc.mem_alloc()
        while fw.samples - first < samples:
            step()
        used = gc.mem_alloc() - before
    finally:
        gc.enable()
    return used / (fw.samples - first)
