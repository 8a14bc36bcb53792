# The tiltlog wire format: the one definition of the bytes between board and host.
#
# Written in the subset of Python that MicroPython and CPython both run (no f-strings, no
# dataclasses, no typing): the board imports it as `binary_protocol`, the host as
# `tiltlog.firmware.binary_protocol`. docs/protocol.md is the byte-level spec of this file.
#
# Frame = SYNC(2) | LEN u8 | TYPE u8 | SEQ u16 | PAYLOAD[LEN] | CRC32 u32, little-endian;
# the CRC-32 (binascii.crc32, IEEE) covers LEN, TYPE, SEQ and PAYLOAD: everything but the sync.

import struct
from binascii import crc32

try:
    from micropython import const
except ImportError:  # CPython

    def const(value):
        return value


PROTOCOL_VERSION = const(1)

SYNC = b"\xa5\x5a"
SYNC0 = const(0xA5)
SYNC1 = const(0x5A)
HEADER_FMT = "<BBH"  # LEN, TYPE, SEQ, after the two sync bytes
HEADER_SIZE = const(6)  # sync 2 + len 1 + type 1 + seq 2
CRC_SIZE = const(4)
OVERHEAD = const(10)  # HEADER_SIZE + CRC_SIZE
MAX_PAYLOAD = const(255)  # LEN is one byte: a corrupt length can never ask for more
MAX_FRAME = const(265)  # OVERHEAD + MAX_PAYLOAD
SEQ_MODULO = const(65536)

# time.ticks_us() wraps at this period on the RP2040; HELLO reports the board's own value.
TICKS_PERIOD_RP2040 = const(1 << 30)

# Ctrl-C. Twice in a row while the board is not streaming, it leaves the loop for the REPL
# (what mpremote and Thonny send); so no host command frame may contain 03 03.
CTRL_C = const(0x03)

# ---- frame types, board -> host ----
HELLO = const(0x01)
SAMPLE = const(0x02)
STATUS = const(0x03)
ACK = const(0x04)
ERROR = const(0x05)
LOG = const(0x06)
TRUTH = const(0x10)  # reserved for the simulator: ground truth of the SAMPLE with its seq

# ---- frame types, host -> board (commands; each answered by ACK or ERROR) ----
CMD_START = const(0x81)  # start streaming SAMPLE frames
CMD_STOP = const(0x82)  # stop streaming
CMD_SET_RATE = const(0x83)  # payload SET_RATE_FMT: sample rate in Hz
CMD_SET_FILTER = const(0x84)  # payload SET_FILTER_FMT: Q_angle, Q_bias, R_measure
CMD_CALIBRATE = const(0x85)  # payload CALIBRATE_FMT: samples to average (board held still)
CMD_GET_INFO = const(0x86)  # answered by HELLO, then ACK
CMD_EXIT = const(0x87)  # leave the streaming loop and give the port back to the REPL

FRAME_NAMES = {
    HELLO: "HELLO",
    SAMPLE: "SAMPLE",
    STATUS: "STATUS",
    ACK: "ACK",
    ERROR: "ERROR",
    LOG: "LOG",
    TRUTH: "TRUTH",
    CMD_START: "CMD_START",
    CMD_STOP: "CMD_STOP",
    CMD_SET_RATE: "CMD_SET_RATE",
    CMD_SET_FILTER: "CMD_SET_FILTER",
    CMD_CALIBRATE: "CMD_CALIBRATE",
    CMD_GET_INFO: "CMD_GET_INFO",
    CMD_EXIT: "CMD_EXIT",
}

# ERROR codes
ERR_UNKNOWN_COMMAND = const(1)
ERR_BAD_PAYLOAD = const(2)  # payload length does not match the command
ERR_BAD_VALUE = const(3)  # a value out of range (rate, filter parameter, sample count)
ERR_SENSOR = const(4)  # the sensor did not answer (I2C error) while carrying out the command

# LOG levels (the numbers of foxglove.Log's levels)
LOG_DEBUG = const(1)
LOG_INFO = const(2)
LOG_WARNING = const(3)
LOG_ERROR = const(4)

# ---- payload layouts ----
# SAMPLE: device time, the 14 data bytes exactly as burst-read from ACCEL_XOUT_H (0x3B):
# accel x/y/z, temperature, gyro x/y/z, each a big-endian int16 as the MPU6050 sends them,
# then the on-board Kalman filter's angle after this sample.
SAMPLE_FMT = "<I14sf"
SAMPLE_SIZE = const(22)
SAMPLE_FRAME_SIZE = const(32)  # OVERHEAD + SAMPLE_SIZE
RAW_FMT = ">7h"  # the 14 register bytes
RAW_FIELDS = ("ax", "ay", "az", "temp", "gx", "gy", "gz")

HELLO_FMT = "<BBBB8sHBHBHfBBBb3f3fI"
HELLO_FIELDS = (
    "protocol_version",
    "fw_major",
    "fw_minor",
    "fw_patch",
    "uid",  # 8 bytes: machine.unique_id() of the board
    "sample_rate_hz",
    "accel_range_g",  # 2, 4, 8 or 16
    "gyro_range_dps",  # 250, 500, 1000 or 2000
    "dlpf_cfg",  # CONFIG register DLPF_CFG, 0..6
    "accel_lsb_per_g",  # 16384, 8192, 4096 or 2048
    "gyro_lsb_per_dps",  # 131, 65.5, 32.8 or 16.4
    "acc_num_axis",  # angle_acc = atan2(a[acc_num_axis], a[acc_den_axis]); 0=x 1=y 2=z
    "acc_den_axis",
    "gyro_axis",  # the gyro axis integrated for the tilt angle; 0=x 1=y 2=z
    "gyro_sign",  # +1 or -1: rate = gyro_sign * (raw - bias) / gyro_lsb_per_dps
    "gyro_bias_x",  # calibrated zero-rate offsets, in raw counts (float)
    "gyro_bias_y",
    "gyro_bias_z",
    "q_angle",  # the on-board Kalman filter's parameters
    "q_bias",
    "r_measure",
    "ticks_period",  # period of time.ticks_us() on this board, 2**30 on the RP2040
)
HELLO_SIZE = const(56)

STATUS_FMT = "<IIIIIII"
STATUS_FIELDS = (
    "t_us",  # device time, same clock as SAMPLE
    "uptime_ms",  # since the streaming loop started
    "samples",  # SAMPLE frames sent since the loop started
    "overruns",  # loop iterations that started after their deadline
    "i2c_errors",  # I2C reads that failed (OSError); each one costs a sample
    "dropped",  # samples not sent: I2C failure or an output that would block
    "loop_max_us",  # longest loop iteration since the previous STATUS
)
STATUS_SIZE = const(28)

ACK_FMT = "<BH"  # command type, command seq
ACK_SIZE = const(3)
ERROR_FMT = "<BHB"  # command type, command seq, error code; UTF-8 message fills the rest
ERROR_SIZE = const(4)
TRUTH_FMT = "<Iff"  # device time of the sample, true angle (deg), true rate (deg/s)
TRUTH_FIELDS = ("t_us", "angle_deg", "rate_dps")
TRUTH_SIZE = const(12)

SET_RATE_FMT = "<H"
SET_FILTER_FMT = "<fff"
CALIBRATE_FMT = "<H"

MIN_RATE_HZ = const(1)
MAX_RATE_HZ = const(1000)


def after_ctrl_c_twice(data, prev):
    """Index just past the first two consecutive CTRL_C bytes in data, or -1 if there are none.

    prev is the byte that came before data (-1 for none), so a pair split across two reads
    counts too. (A plain loop: MicroPython's bytes do not support `int in bytes`.)
    """
    for i in range(len(data)):
        byte = data[i]
        if byte == CTRL_C and prev == CTRL_C:
            return i + 1
        prev = byte
    return -1


def frame_crc(buf, length):
    """CRC-32 of a frame of `length` bytes at the start of buf: LEN through the payload."""
    return crc32(memoryview(buf)[2 : length - CRC_SIZE]) & 0xFFFFFFFF


class Encoder:
    """Builds frames into buffers allocated once; numbers them with the sequence counter.

    sample() and status() run in the board's loop and allocate nothing but the CRC's int (a
    long int on the board whenever the CRC is 2**30 or more): the views they pack and return
    are made here, once. (crc32 is unsigned on CPython 3 and MicroPython: no mask needed.)
    """

    def __init__(self):
        self.seq = 0
        self._frame = bytearray(MAX_FRAME)
        self._frame_view = memoryview(self._frame)
        self._status_view = self._frame_view[: OVERHEAD + STATUS_SIZE]
        self._status_crc_view = self._frame_view[2 : HEADER_SIZE + STATUS_SIZE]
        self._sample = bytearray(SAMPLE_FRAME_SIZE)
        self._sample_view = memoryview(self._sample)
        self._sample_crc_view = self._sample_view[2 : SAMPLE_FRAME_SIZE - CRC_SIZE]
        self._sample[0] = SYNC0
        self._sample[1] = SYNC1
        self._sample[2] = SAMPLE_SIZE
        self._sample[3] = SAMPLE

    def _next_seq(self):
        seq = self.seq
        self.seq = (seq + 1) & 0xFFFF
        return seq

    def _finish(self, buf, ftype, seq, payload_len):
        # Header and CRC around a payload already packed at HEADER_SIZE; returns the frame.
        buf[0] = SYNC0
        buf[1] = SYNC1
        struct.pack_into(HEADER_FMT, buf, 2, payload_len, ftype, seq)
        length = OVERHEAD + payload_len
        view = self._frame_view if buf is self._frame else memoryview(buf)
        struct.pack_into("<I", buf, length - CRC_SIZE, crc32(view[2 : length - CRC_SIZE]))
        return view[:length]

    def frame(self, ftype, payload, seq=None):
        """A frame of any type around payload bytes (at most MAX_PAYLOAD)."""
        n = len(payload)
        if n > MAX_PAYLOAD:
            raise ValueError("payload longer than MAX_PAYLOAD")
        self._frame[HEADER_SIZE : HEADER_SIZE + n] = payload
        return self._finish(self._frame, ftype, self._next_seq() if seq is None else seq, n)

    def packed(self, ftype, fmt, *values):
        """A frame whose payload is struct.pack(fmt, *values)."""
        struct.pack_into(fmt, self._frame, HEADER_SIZE, *values)
        return self._finish(self._frame, ftype, self._next_seq(), struct.calcsize(fmt))

    def sample(self, t_us, raw14, angle):
        """A SAMPLE frame; raw14 is the 14-byte burst read, copied as is (fast path)."""
        buf = self._sample
        seq = self.seq
        self.seq = (seq + 1) & 0xFFFF
        struct.pack_into("<HI", buf, 4, seq, t_us)
        buf[10:24] = raw14
        struct.pack_into("<f", buf, 24, angle)
        struct.pack_into("<I", buf, 28, crc32(self._sample_crc_view))
        return self._sample_view

    def hello(self, info):
        """A HELLO frame from a dict holding every name in HELLO_FIELDS."""
        return self.packed(HELLO, HELLO_FMT, *[info[name] for name in HELLO_FIELDS])

    def status(self, values):
        """A STATUS frame from a dict holding every name in STATUS_FIELDS."""
        # Field by field (all u32, STATUS_FMT): no list and no *args for the board to allocate.
        buf = self._frame
        offset = HEADER_SIZE
        for name in STATUS_FIELDS:
            struct.pack_into("<I", buf, offset, values[name])
            offset += 4
        buf[0] = SYNC0
        buf[1] = SYNC1
        struct.pack_into(HEADER_FMT, buf, 2, STATUS_SIZE, STATUS, self._next_seq())
        struct.pack_into("<I", buf, HEADER_SIZE + STATUS_SIZE, crc32(self._status_crc_view))
        return self._status_view

    def ack(self, cmd_type, cmd_seq):
        return self.packed(ACK, ACK_FMT, cmd_type, cmd_seq)

    def error(self, cmd_type, cmd_seq, code, message):
        text = message.encode()[: MAX_PAYLOAD - ERROR_SIZE]
        struct.pack_into(ERROR_FMT, self._frame, HEADER_SIZE, cmd_type, cmd_seq, code)
        start = HEADER_SIZE + ERROR_SIZE
        self._frame[start : start + len(text)] = text
        return self._finish(self._frame, ERROR, self._next_seq(), ERROR_SIZE + len(text))

    def log(self, level, message):
        text = message.encode()[: MAX_PAYLOAD - 1]
        self._frame[HEADER_SIZE] = level
        self._frame[HEADER_SIZE + 1 : HEADER_SIZE + 1 + len(text)] = text
        return self._finish(self._frame, LOG, self._next_seq(), 1 + len(text))

    def truth(self, seq, t_us, angle_deg, rate_dps):
        """A TRUTH frame; it repeats the seq of its SAMPLE and does not advance the counter."""
        struct.pack_into(TRUTH_FMT, self._frame, HEADER_SIZE, t_us, angle_deg, rate_dps)
        return self._finish(self._frame, TRUTH, seq, TRUTH_SIZE)

    def command(self, cmd_type, fmt=None, *values):
        """A host -> board command frame."""
        if fmt is None:
            return self._finish(self._frame, cmd_type, self._next_seq(), 0)
        return self.packed(cmd_type, fmt, *values)


def check_frame(buf, start, end):
    """Classify the bytes at buf[start:end] (buf[start] is a candidate sync byte).

    Returns the frame length (> 0) when a whole valid frame starts there, 0 when more bytes
    are needed to tell, and -1 when no valid frame starts there (no sync, or a bad CRC).
    """
    avail = end - start
    if avail < 2:
        return 0 if avail == 0 or buf[start] == SYNC0 else -1
    if buf[start] != SYNC0 or buf[start + 1] != SYNC1:
        return -1
    if avail < 3:
        return 0
    length = OVERHEAD + buf[start + 2]
    if avail < length:
        return 0
    mv = memoryview(buf)
    crc = crc32(mv[start + 2 : start + length - CRC_SIZE]) & 0xFFFFFFFF
    if crc != struct.unpack_from("<I", buf, start + length - CRC_SIZE)[0]:
        return -1
    return length


def frame_header(buf, start):
    """(type, seq, payload length) of the frame at buf[start]."""
    length, ftype, seq = struct.unpack_from(HEADER_FMT, buf, start + 2)
    return ftype, seq, length


class FrameReader:
    """Small incremental frame parser for the board's command input (no text passthrough).

    feed() takes whatever bytes arrived and returns the complete valid frames as
    (type, seq, payload bytes); garbage and corrupt frames are skipped by resyncing on the
    next sync byte. The host has a fuller decoder (tiltlog.wire.decoder) with counters and text.
    """

    def __init__(self, size=2 * MAX_FRAME):
        self._buf = bytearray(size)
        self._n = 0

    def feed(self, data):
        frames = []
        for byte in data:
            if self._n == len(self._buf):
                self._shift(1)
            self._buf[self._n] = byte
            self._n += 1
        start = 0
        while start < self._n:
            if self._buf[start] != SYNC0:
                start += 1
                continue
            length = check_frame(self._buf, start, self._n)
            if length == 0:
                break
            if length < 0:
                start += 1
                continue
            ftype, seq, plen = frame_header(self._buf, start)
            frames.append(
                (ftype, seq, bytes(self._buf[start + HEADER_SIZE : start + HEADER_SIZE + plen]))
            )
            start += length
        self._shift(start)
        return frames

    def _shift(self, k):
        if k:
            self._buf[: self._n - k] = self._buf[k : self._n]
            self._n -= k


def unpack_fields(fields, fmt, payload):
    """A dict of the named fields of a fixed-layout payload (extra trailing bytes ignored)."""
    return dict(zip(fields, struct.unpack_from(fmt, payload, 0)))


def unpack_hello(payload):
    # A newer protocol may append fields; version 1 reads the first HELLO_SIZE bytes.
    info = unpack_fields(HELLO_FIELDS, HELLO_FMT, payload)
    info["uid"] = bytes(info["uid"])
    return info


def unpack_sample(payload):
    """(t_us, (ax, ay, az, temp, gx, gy, gz), angle)"""
    t_us, raw, angle = struct.unpack_from(SAMPLE_FMT, payload, 0)
    return t_us, struct.unpack(RAW_FMT, raw), angle


def unpack_text(payload, offset):
    """The UTF-8 text at the end of a LOG or ERROR payload (bad bytes replaced)."""
    try:
        return bytes(payload[offset:]).decode()
    except UnicodeError:
        return "".join(chr(b) if b < 128 else "?" for b in payload[offset:])
