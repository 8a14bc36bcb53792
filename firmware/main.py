# tiltlog firmware: a fixed-rate loop that reads the MPU6050, runs the on-board Kalman filter
# and streams binary_protocol frames over USB serial, taking commands from the same port.
#
# Runs as main.py at power-up on the board (boot() below) and, unchanged, on CPython inside the
# host's simulator, where the clock, the bus and the port are software: everything it touches
# is passed in. MicroPython subset: no f-strings, dataclasses or typing.

import struct
from math import atan2, degrees

try:
    import binary_protocol as bp
    import config as fwconfig
    import kalman
    import mpu6050
except ImportError:  # on the host, as the package tiltlog.firmware
    from . import binary_protocol as bp
    from . import config as fwconfig
    from . import kalman, mpu6050

try:
    from micropython import const
    from micropython import kbd_intr as _kbd_intr
except ImportError:  # CPython: there is no Ctrl-C hook to move out of the way

    def const(value):
        return value

    def _kbd_intr(char):
        pass


_unpack_from = struct.unpack_from
_RATE_SLOTS = const(256)  # gyro rates kept by raw count (Firmware._set_axes)
_RATE_MASK = const(255)
_U32_SMALL = const(0x3FFFFFFF)  # the largest int the board holds without a long int
_SAMPLE_FRAME_SIZE = bp.SAMPLE_FRAME_SIZE
_MAX_CALIB_SAMPLES = 10000  # CMD_CALIBRATE blocks the loop: at most ~10 s at 1 kHz

# Payload length each command must have; a command not listed is unknown.
_CMD_PAYLOAD = {
    bp.CMD_START: 0,
    bp.CMD_STOP: 0,
    bp.CMD_SET_RATE: struct.calcsize(bp.SET_RATE_FMT),
    bp.CMD_SET_FILTER: struct.calcsize(bp.SET_FILTER_FMT),
    bp.CMD_CALIBRATE: struct.calcsize(bp.CALIBRATE_FMT),
    bp.CMD_GET_INFO: 0,
    bp.CMD_EXIT: 0,
}


def _f32(x):
    # Round to float32: a no-op on the board; on CPython it makes the filter run with exactly
    # the parameters HELLO reports (f32 fields), so a host replay can start from them.
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _u32(n):
    # n & 0xFFFFFFFF: on the board the mask is a long int and so is the result, so it is
    # applied only where it changes n (a counter that has outgrown the small ints).
    return n if 0 <= n <= _U32_SMALL else n & 0xFFFFFFFF


def _period_us(rate_hz):
    return (1000000 + rate_hz // 2) // rate_hz  # nearest whole microsecond


class Firmware:
    """The board's loop: start() once, then step() until it returns to the REPL (or run())."""

    def __init__(self, i2c, clock, port, *, config=None, uid=b"\0" * 8, led=None):
        cfg = fwconfig.settings(config)
        self.cfg = cfg
        self.uid = bytes(uid)[:8]
        self.sensor = mpu6050.MPU6050(i2c, cfg["i2c_addr"])
        self.filter = kalman.Kalman(
            _f32(cfg["q_angle"]), _f32(cfg["q_bias"]), _f32(cfg["r_measure"])
        )
        self.encoder = bp.Encoder()
        self._reader = bp.FrameReader()
        self._port = port
        self._clock = clock
        # Bound methods looked up once: step() is the hot path, 1000 times a second.
        self._ticks_us = clock.ticks_us
        self._ticks_ms = clock.ticks_ms
        self._ticks_add = clock.ticks_add
        self._ticks_diff = clock.ticks_diff
        self._write = port.write
        self._read_input = port.read
        self._read_raw = self.sensor.read_raw
        self._update = self.filter.update
        self._encode_sample = self.encoder.sample
        if led is None:
            self._led_on = self._led_off = None
        elif hasattr(led, "on"):
            self._led_on, self._led_off = led.on, led.off
        else:
            self._led_on = lambda: led.value(1)
            self._led_off = lambda: led.value(0)

        # Counters (STATUS reports them; the host and the tests read them as attributes).
        self.samples = 0  # SAMPLE frames written
        self.overruns = 0  # sample slots missed: the loop came a full period late or more
        self.i2c_errors = 0  # failed sensor reads (OSError), during streaming or calibration
        self.dropped = 0  # slots without a SAMPLE sent: I2C failure or a write that would block
        self.tx_blocked = 0  # other frames (HELLO, ACK, STATUS, ...) lost to a blocked write
        self.loop_max_us = 0  # longest sampling iteration since the previous STATUS
        self.uptime_ms = 0
        self.streaming = False
        self.running = True  # False once the loop has handed the port back to the REPL

        self.sample_rate_hz = cfg["sample_rate_hz"]
        self._period = _period_us(self.sample_rate_hz)
        self.gyro_lsb = _f32(mpu6050.GYRO_LSB_PER_DPS[cfg["gyro_range_dps"]])
        self.bias = [0.0, 0.0, 0.0]
        self._set_axes()
        self._deadline = 0
        self._prev_t = 0
        self._dt_us = -1  # the latest sample interval, in us and as dt in s: a fixed rate
        self._dt = 0.0  # repeats it, and dt is then the same float, not a new one each sample
        self._first = True  # the next sample (re)starts the filter from its accelerometer angle
        self._status_due = 0
        self._last_log = None
        self._last_ms = 0
        self._last_in = -1
        self._status = {}
        for name in bp.STATUS_FIELDS:
            self._status[name] = 0

    def _set_axes(self):
        # Everything a sample needs, in one tuple: one attribute load in step(). The axes are
        # byte offsets into the burst read (big-endian int16 x7; gx is the 5th), read there as
        # ints: struct.unpack_from would allocate a 7-tuple per sample on the board.
        cfg = self.cfg
        axis = cfg["gyro_axis"]
        sign = cfg["gyro_sign"]
        self._gyro_bias = self.bias[axis]
        # rate = sign * (g - bias) / lsb: for sign +-1 that is (g - bias) / (sign * lsb) to the
        # bit (negation is exact and x / -y is -(x / y)), with one float allocation fewer.
        self._gyro_divisor = sign * self.gyro_lsb if sign == 1 or sign == -1 else None
        # The rate is a function of the raw count g alone until the next calibration: the
        # latest rate of each g modulo 256 is kept, so a count seen again (a board at rest, or
        # turning steadily, repeats its counts) is a lookup, not two more floats on the heap.
        num = 2 * cfg["acc_num_axis"]
        den = 2 * cfg["acc_den_axis"]
        gyro = 2 * (4 + axis)
        self._axes = (
            num,
            num + 1,
            den,
            den + 1,
            gyro,
            gyro + 1,
            [None] * _RATE_SLOTS,  # the count g held in each slot
            [0.0] * _RATE_SLOTS,  # its rate
        )

    def _gyro_rate(self, g):
        divisor = self._gyro_divisor
        if divisor is None:
            return self.cfg["gyro_sign"] * (g - self._gyro_bias) / self.gyro_lsb
        return (g - self._gyro_bias) / divisor

    # ---- start-up ----

    def start(self):
        """Probe and configure the sensor, calibrate the gyro bias, send HELLO (seq 0)."""
        cfg = self.cfg
        chip = self.sensor.probe()
        self.sensor.configure(
            cfg["accel_range_g"], cfg["gyro_range_dps"], cfg["dlpf_cfg"], cfg["smplrt_div"]
        )
        self._clock.sleep_ms(cfg["settle_ms"])
        self.calibrate(cfg["calib_samples"])
        self._send(self.encoder.hello(self.info()))
        if chip != "MPU6050":
            self.log(
                bp.LOG_WARNING,
                "%s found (WHO_AM_I 0x%02x), not an MPU6050: same registers, but its "
                "temperature scale differs" % (chip, self.sensor.who_am_i),
            )
        self._last_ms = self._ticks_ms()
        if cfg["autostart"]:
            self._start_streaming(self._ticks_us())

    def calibrate(self, n):
        """Average n gyro reads (board held still) into the bias; SensorError if reads fail."""
        sums = [0, 0, 0]
        good = 0
        failed = 0
        interval = self.cfg["calib_interval_us"]
        for _ in range(n):
            try:
                raw = self._read_raw()
            except OSError as err:
                self.i2c_errors += 1
                failed += 1
                if failed > 10 + n // 10:
                    raise mpu6050.SensorError(
                        "gyro calibration failed: %d of %d sensor reads failed (last errno %s)"
                        % (failed, n, err.args[0] if err.args else "?")
                    )
            else:
                gx, gy, gz = _unpack_from(">3h", raw, 8)
                sums[0] += gx
                sums[1] += gy
                sums[2] += gz
                good += 1
            self._clock.sleep_us(interval)
        if good == 0:
            raise mpu6050.SensorError("gyro calibration failed: no sensor read succeeded")
        self.bias = [_f32(sums[0] / good), _f32(sums[1] / good), _f32(sums[2] / good)]
        self._set_axes()
        self._first = True

    def info(self):
        """The HELLO payload's fields as a dict."""
        cfg = self.cfg
        major, minor, patch = fwconfig.FW_VERSION
        return {
            "protocol_version": bp.PROTOCOL_VERSION,
            "fw_major": major,
            "fw_minor": minor,
            "fw_patch": patch,
            "uid": self.uid,
            "sample_rate_hz": self.sample_rate_hz,
            "accel_range_g": cfg["accel_range_g"],
            "gyro_range_dps": cfg["gyro_range_dps"],
            "dlpf_cfg": cfg["dlpf_cfg"],
            "accel_lsb_per_g": mpu6050.ACCEL_LSB_PER_G[cfg["accel_range_g"]],
            "gyro_lsb_per_dps": self.gyro_lsb,
            "acc_num_axis": cfg["acc_num_axis"],
            "acc_den_axis": cfg["acc_den_axis"],
            "gyro_axis": cfg["gyro_axis"],
            "gyro_sign": cfg["gyro_sign"],
            "gyro_bias_x": self.bias[0],
            "gyro_bias_y": self.bias[1],
            "gyro_bias_z": self.bias[2],
            "q_angle": self.filter.q_angle,
            "q_bias": self.filter.q_bias,
            "r_measure": self.filter.r_measure,
            "ticks_period": cfg["ticks_period"],
        }

    # ---- the loop ----

    def step(self):
        """One loop iteration, never waiting: commands, then a sample if its slot has come.

        Returns the ticks_us() deadline of the next thing to do (the next sample slot, or the
        next look at the input while idle).
        """
        now = self._ticks_us()
        data = self._read_input()
        if data:
            self._on_input(data, now)
            if not self.running:
                return now
        if not self.streaming:
            return self._ticks_add(now, self.cfg["idle_poll_us"])
        ticks_diff = self._ticks_diff
        deadline = self._deadline
        late = ticks_diff(now, deadline)
        if late < 0:
            return deadline
        period = self._period
        if late >= period:
            # The slot (and the next) went by: count it and restart the schedule from now
            # instead of catching up with a burst of samples at the wrong times.
            self.overruns += 1
            deadline = now
        deadline = self._ticks_add(deadline, period)  # fixed rate: no drift from loop time
        self._deadline = deadline

        try:
            raw = self._read_raw()
        except OSError as err:
            self._i2c_failed(now, err)
        else:
            num, num_lo, den, den_lo, gyro, gyro_lo, counts, rates = self._axes
            # Big-endian int16 from two bytes: ((hi << 8 | lo) ^ 0x8000) - 0x8000 extends the sign.
            a = ((raw[num] << 8 | raw[num_lo]) ^ 0x8000) - 0x8000
            b = ((raw[den] << 8 | raw[den_lo]) ^ 0x8000) - 0x8000
            g = ((raw[gyro] << 8 | raw[gyro_lo]) ^ 0x8000) - 0x8000
            acc = degrees(atan2(a, b))
            slot = g & _RATE_MASK
            if counts[slot] == g:
                rate = rates[slot]
            else:
                rate = self._gyro_rate(g)
                counts[slot] = g
                rates[slot] = rate
            if self._first:
                self._first = False
                self.filter.reset(acc)
                angle = acc
            else:
                interval = ticks_diff(now, self._prev_t)
                if interval != self._dt_us:
                    self._dt_us = interval
                    self._dt = interval / 1e6
                angle = self._update(acc, rate, self._dt)
            self._prev_t = now
            if self._write(self._encode_sample(now, raw, angle)) == _SAMPLE_FRAME_SIZE:
                self.samples += 1
            else:
                self.dropped += 1  # the host is not reading: drop it, never block
        if ticks_diff(now, self._status_due) >= 0:
            self._send_status(now)
        elapsed = ticks_diff(self._ticks_us(), now)
        if elapsed > self.loop_max_us:
            self.loop_max_us = elapsed
        return deadline

    def run(self, max_samples=None):
        """step() and wait for its deadline until CMD_EXIT / Ctrl-C twice (or max_samples)."""
        ticks_us = self._ticks_us
        ticks_diff = self._ticks_diff
        sleep_us = self._clock.sleep_us
        spin = self.cfg["spin_us"]
        _kbd_intr(-1)  # 0x03 bytes are data now; the ways out are in docs/protocol.md
        try:
            while self.running:
                deadline = self.step()
                if max_samples is not None and self.samples + self.dropped >= max_samples:
                    break
                # Sleep for the bulk, then spin the last stretch: sleep_us can overshoot.
                wait = ticks_diff(deadline, ticks_us())
                if wait > spin:
                    sleep_us(wait - spin)
                if spin:
                    while ticks_diff(deadline, ticks_us()) > 0:
                        pass
        finally:
            _kbd_intr(3)
            self._led(False)

    # ---- input and commands ----

    def _on_input(self, data, now):
        if not self.streaming and bp.after_ctrl_c_twice(data, self._last_in) >= 0:
            self._leave()  # Ctrl-C twice while idle: mpremote / Thonny want the REPL
            return
        self._last_in = data[-1]
        for ftype, seq, payload in self._reader.feed(data):
            self._command(ftype, seq, payload, now)
            if not self.running:
                return

    def _command(self, ftype, seq, payload, now):
        want = _CMD_PAYLOAD.get(ftype)
        if want is None:
            return self._refuse(ftype, seq, bp.ERR_UNKNOWN_COMMAND, "unknown command")
        if len(payload) != want:
            return self._refuse(
                ftype,
                seq,
                bp.ERR_BAD_PAYLOAD,
                "%s needs a %d-byte payload, got %d" % (bp.FRAME_NAMES[ftype], want, len(payload)),
            )
        if ftype == bp.CMD_START:
            self._ack(ftype, seq)
            if not self.streaming:
                self._start_streaming(now)
        elif ftype == bp.CMD_STOP:
            self._ack(ftype, seq)
            self.streaming = False
            self._led(False)
        elif ftype == bp.CMD_SET_RATE:
            self._set_rate(seq, payload, now)
        elif ftype == bp.CMD_SET_FILTER:
            self._set_filter(seq, payload, now)
        elif ftype == bp.CMD_CALIBRATE:
            self._recalibrate(seq, payload)
        elif ftype == bp.CMD_GET_INFO:
            self._send(self.encoder.hello(self.info()))
            self._ack(ftype, seq)
        else:  # CMD_EXIT
            self._ack(ftype, seq)
            self._leave()

    def _set_rate(self, seq, payload, now):
        ftype = bp.CMD_SET_RATE
        rate = struct.unpack(bp.SET_RATE_FMT, payload)[0]
        if not bp.MIN_RATE_HZ <= rate <= bp.MAX_RATE_HZ:
            return self._refuse(
                ftype, seq, bp.ERR_BAD_VALUE, "rate %d Hz is outside 1..1000" % rate
            )
        self.sample_rate_hz = rate
        self._period = _period_us(rate)
        self._restart_schedule(now)
        self._ack(ftype, seq)
        self._send(self.encoder.hello(self.info()))

    def _set_filter(self, seq, payload, now):
        ftype = bp.CMD_SET_FILTER
        values = struct.unpack(bp.SET_FILTER_FMT, payload)
        for x in values:
            if not 0.0 < x < 1e30:  # also refuses NaN and infinity
                return self._refuse(
                    ftype, seq, bp.ERR_BAD_VALUE, "filter parameters must be > 0 and finite"
                )
        kal = self.filter
        kal.q_angle, kal.q_bias, kal.r_measure = values
        self._restart_schedule(now)
        self._ack(ftype, seq)
        self._send(self.encoder.hello(self.info()))  # the recording states what runs

    def _recalibrate(self, seq, payload):
        ftype = bp.CMD_CALIBRATE
        n = struct.unpack(bp.CALIBRATE_FMT, payload)[0]
        if not 1 <= n <= _MAX_CALIB_SAMPLES:
            return self._refuse(
                ftype,
                seq,
                bp.ERR_BAD_VALUE,
                "calibration takes 1..%d samples, not %d" % (_MAX_CALIB_SAMPLES, n),
            )
        try:
            self.calibrate(n)
        except OSError as err:  # SensorError included
            return self._refuse(ftype, seq, bp.ERR_SENSOR, str(err.args[0]))
        self._restart_schedule(self._ticks_us())  # calibration took time
        self._ack(ftype, seq)
        self._send(self.encoder.hello(self.info()))

    def _start_streaming(self, now):
        self.streaming = True
        self._restart_schedule(now)
        self._status_due = self._ticks_add(now, self.cfg["status_interval_us"])
        self.loop_max_us = 0
        self._led(True)

    def _restart_schedule(self, now):
        # After START, SET_RATE, SET_FILTER and CALIBRATE the next sample is due at once and
        # restarts the filter from its accelerometer angle (a replay restarts there too).
        self._deadline = now
        self._first = True

    def _leave(self):
        self.streaming = False
        self.running = False
        self._led(False)

    def _ack(self, ftype, seq):
        self._send(self.encoder.ack(ftype, seq))

    def _refuse(self, ftype, seq, code, message):
        self._send(self.encoder.error(ftype, seq, code, message))

    # ---- output ----

    def _send(self, frame):
        n = self._write(frame)
        if n != len(frame):
            self.tx_blocked += 1

    def log(self, level, message):
        """Send a LOG frame (never print(): the port carries frames)."""
        self._send(self.encoder.log(level, message))

    def _i2c_failed(self, now, err):
        self.i2c_errors += 1
        self.dropped += 1
        # At most one LOG per interval: a loose wire fails every read, 1000 times a second.
        # (A negative ticks_diff means more than half a ticks period went by: also log.)
        last = self._last_log
        if last is not None:
            since = self._ticks_diff(now, last)
            if 0 <= since < self.cfg["log_interval_us"]:
                return
        self._last_log = now
        self.log(
            bp.LOG_ERROR,
            "I2C read failed (errno %s): %d failed reads so far"
            % (err.args[0] if err.args else "?", self.i2c_errors),
        )

    def _send_status(self, now):
        self._status_due = self._ticks_add(self._status_due, self.cfg["status_interval_us"])
        if self._ticks_diff(now, self._status_due) >= 0:  # far behind: no burst of STATUS
            self._status_due = self._ticks_add(now, self.cfg["status_interval_us"])
        ms = self._ticks_ms()
        self.uptime_ms += self._ticks_diff(ms, self._last_ms)  # summed: ticks_ms wraps too
        self._last_ms = ms
        st = self._status
        st["t_us"] = now
        st["uptime_ms"] = _u32(self.uptime_ms)
        st["samples"] = _u32(self.samples)
        st["overruns"] = _u32(self.overruns)
        st["i2c_errors"] = _u32(self.i2c_errors)
        st["dropped"] = _u32(self.dropped)
        st["loop_max_us"] = _u32(self.loop_max_us)
        self.loop_max_us = 0
        self._send(self.encoder.status(st))

    def _led(self, on):
        if self._led_on is not None:
            if on:
                self._led_on()
            else:
                self._led_off()


def _ready(poller):
    # poll() returns a new list (and a tuple per ready stream) each call: twice a sample on
    # the board. ipoll() hands back the poller itself as the iterator and reuses one tuple.
    for _ in poller.ipoll(0):
        return True
    return False


class BoardPort:
    """USB serial on the board: raw writes that never block, reads that never wait.

    stdin and stdout default to sys.stdin and sys.stdout; the tests pass their own streams.
    """

    def __init__(self, stdin=None, stdout=None):
        import select
        import sys

        stdin = sys.stdin if stdin is None else stdin
        stdout = sys.stdout if stdout is None else stdout
        self._out = getattr(stdout, "buffer", stdout)  # raw: print() would turn \n into \r\n
        self._in = getattr(stdin, "buffer", stdin)
        self._can_write = select.poll()
        self._can_write.register(stdout, select.POLLOUT)
        self._can_read = select.poll()
        self._can_read.register(stdin, select.POLLIN)
        self._buf = bytearray(64)
        self._prev = -1

    def write(self, buf):
        if not _ready(self._can_write):
            return None  # the host is not reading; the caller counts the frame as dropped
        return self._out.write(buf)

    def read(self):
        # Byte by byte, and stop right after a second consecutive 0x03: whatever mpremote
        # sends next (Ctrl-A for the raw REPL) must stay unread, for the REPL.
        n = 0
        buf = self._buf
        prev = self._prev
        while n < len(buf) and _ready(self._can_read):
            byte = self._in.read(1)
            if not byte:
                break
            buf[n] = byte[0]
            n += 1
            if bp.after_ctrl_c_twice(byte, prev) >= 0:
                prev = -1
                break
            prev = byte[0]
        self._prev = prev
        return bytes(buf[:n]) if n else None


def boot():
    """Build the board's I2C bus, LED and USB port from config.py and run the loop."""
    import time

    import machine

    c = fwconfig
    i2c = machine.I2C(
        c.I2C_ID, sda=machine.Pin(c.SDA_PIN), scl=machine.Pin(c.SCL_PIN), freq=c.I2C_FREQ
    )
    led = None if c.LED_PIN is None else machine.Pin(c.LED_PIN, machine.Pin.OUT)
    fw = Firmware(i2c, time, BoardPort(), uid=machine.unique_id(), led=led)
    try:
        fw.start()
    except OSError as err:  # SensorError: say what is wrong and where to look, then the REPL
        print("tiltlog firmware:", err.args[0] if err.args else err)
        print("wiring (config.py): SDA GP%d, SCL GP%d on I2C%d" % (c.SDA_PIN, c.SCL_PIN, c.I2C_ID))
        return
    fw.run()


if __name__ == "__main__":
    boot()
