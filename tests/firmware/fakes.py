# Fake hardware for the firmware tests: an MPU6050 on an I2C bus, MicroPython's tick clock, the
# USB port and the LED. Written in the MicroPython subset because the same file is loaded into
# the real MicroPython interpreter (wasm) and imported by the CPython tests: one set of fakes.

import struct

TICKS_PERIOD = 1 << 30  # what time.ticks_us() wraps at on the RP2040 (and in the wasm build)
_MASK = TICKS_PERIOD - 1
_HALF = TICKS_PERIOD // 2

ENODEV = 19
EIO = 5
ACCEL_XOUT_H = 0x3B
WHO_AM_I = 0x75


def raw_values(k):
    """The k-th data read: (ax, ay, az, temp, gx, gy, gz), deterministic and int16.

    ay sweeps a triangle wave and az flips sign every 150 reads, so atan2(ay, az) visits both
    0 deg and +-180 deg (the filter's wrap); the gyro sits near a bias of (40, -25, 7).
    """
    tri = (k * 7) % 400 - 200
    az = 15000 - (k * 11) % 300
    if (k // 150) % 2 == 1:
        az = -az
    return (
        100 + (k * 13) % 50 - 25,
        tri * 20,
        az,
        -1000 + k % 17,
        40 + (k * 29) % 61 - 30 + tri // 4,
        -25 + (k * 17) % 21 - 10,
        7 + (k * 5) % 9 - 4,
    )


class FakeMPU6050Bus:
    """An I2C bus with one MPU6050-like register file; data reads come from raw_values()."""

    def __init__(self, addr=0x68, who_am_i=0x68, fail_reads=(), absent=False):
        self.addr = addr
        self.regs = bytearray(128)
        self.regs[WHO_AM_I] = who_am_i
        self.regs[0x6B] = 0x40  # SLEEP set at power-up, as the real chip
        self.fail_reads = set(fail_reads)  # data-read indices that raise OSError(EIO)
        self.absent = absent  # nothing on the bus: every transfer raises OSError(ENODEV)
        self.reads = 0  # data reads attempted (the index into raw_values)
        self.served = []  # indices of the data reads that succeeded, in order
        self.writes = []  # (register, value) in order

    def _check(self, addr):
        if self.absent or addr != self.addr:
            raise OSError(ENODEV)

    def writeto_mem(self, addr, reg, buf):
        self._check(addr)
        for i in range(len(buf)):
            self.regs[reg + i] = buf[i]
            self.writes.append((reg + i, buf[i]))

    def readfrom_mem_into(self, addr, reg, buf):
        self._check(addr)
        if reg == ACCEL_XOUT_H and len(buf) == 14:
            k = self.reads
            self.reads = k + 1
            if k in self.fail_reads:
                raise OSError(EIO)
            struct.pack_into(">7h", buf, 0, *raw_values(k))
            self.served.append(k)
            return
        for i in range(len(buf)):
            buf[i] = self.regs[reg + i]


class FakeClock:
    """MicroPython's ticks API over a virtual microsecond counter that only sleeps advance.

    per_call_us > 0 also advances it on every ticks_us() call, so a spin-wait terminates.
    """

    def __init__(self, start_us=0, per_call_us=0):
        self.us = start_us  # absolute virtual time, never wraps; the ticks do
        self.per_call_us = per_call_us

    def ticks_us(self):
        t = self.us
        self.us = t + self.per_call_us
        return t & _MASK

    def ticks_ms(self):
        return (self.us // 1000) & _MASK

    def ticks_add(self, ticks, delta):
        return (ticks + delta) & _MASK

    def ticks_diff(self, a, b):
        return ((a - b + _HALF) & _MASK) - _HALF

    def sleep_us(self, us):
        if us > 0:
            self.us += us

    def sleep_ms(self, ms):
        if ms > 0:
            self.us += ms * 1000

    def advance_to(self, ticks):
        """Sleep until the given ticks_us() deadline (no-op if it has passed)."""
        self.sleep_us(self.ticks_diff(ticks, self.us & _MASK))


class FakePort:
    """The USB serial port: collects what is written, hands out what was fed, can 'block'."""

    def __init__(self):
        self.out = bytearray()
        self.inbox = []
        self.blocked = False  # True: every write would block (returns None)
        self.refused = 0

    def write(self, buf):
        if self.blocked:
            self.refused += 1
            return None
        self.out.extend(buf)
        return len(buf)

    def read(self):
        if self.inbox:
            return self.inbox.pop(0)
        return None

    def feed(self, data):
        self.inbox.append(bytes(data))


class FakeLED:
    """A Pin-like LED that remembers every state it was set to."""

    def __init__(self):
        self.states = []

    def on(self):
        self.states.append(1)

    def off(self):
        self.states.append(0)

    @property
    def lit(self):
        return bool(self.states) and self.states[-1] == 1


class QuietBus(FakeMPU6050Bus):
    """FakeMPU6050Bus whose data reads allocate nothing, for counting the firmware's own heap use.

    The reads cycle through the first `period` raw_values(), packed once into one bytearray and
    copied into the driver's buffer byte by byte (ints only: no tuple, no slice, no list).
    """

    def __init__(self, period=256):
        super().__init__()
        self.period = period
        self.table = bytearray(14 * period)
        for k in range(period):
            struct.pack_into(">7h", self.table, 14 * k, *raw_values(k))

    def readfrom_mem_into(self, addr, reg, buf):
        if reg != ACCEL_XOUT_H or len(buf) != 14:
            return super().readfrom_mem_into(addr, reg, buf)
        table = self.table
        start = 14 * (self.reads % self.period)
        self.reads += 1
        for i in range(14):
            buf[i] = table[start + i]


class TableBus(QuietBus):
    """QuietBus that copies each read in one slice (a view allocated per read): for timing,
    where the byte-by-byte copy would cost as much as the step being timed."""

    def __init__(self, period=256):
        super().__init__(period)
        self.view = memoryview(self.table)

    def readfrom_mem_into(self, addr, reg, buf):
        if reg != ACCEL_XOUT_H or len(buf) != 14:
            return super().readfrom_mem_into(addr, reg, buf)
        start = 14 * (self.reads % self.period)
        self.reads += 1
        buf[0:14] = self.view[start : start + 14]


class QuietPort:
    """A port that counts what is written and keeps none of it (FakePort's bytearray grows)."""

    def __init__(self):
        self.written = 0

    def write(self, buf):
        n = len(buf)
        self.written += n
        return n

    def read(self):
        return None
