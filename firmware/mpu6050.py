# MPU6050 register driver in the micropython-lib style: the I2C bus is passed in, the data
# buffer is allocated once and filled with readfrom_mem_into, registers are const().

try:
    from micropython import const
except ImportError:  # CPython

    def const(value):
        return value


_SMPLRT_DIV = const(0x19)
_CONFIG = const(0x1A)
_GYRO_CONFIG = const(0x1B)
_ACCEL_CONFIG = const(0x1C)
_ACCEL_XOUT_H = const(0x3B)  # first of the 14 data bytes: accel xyz, temp, gyro xyz
_PWR_MGMT_1 = const(0x6B)
_WHO_AM_I = const(0x75)

_CLKSEL_PLL_XGYRO = const(0x01)  # SLEEP cleared, clock from the x gyro's PLL (more stable)
_ENODEV = const(19)
DATA_SIZE = const(14)

# WHO_AM_I answers. The MPU6500/9250 share the registers used here (their temperature scale
# differs), so they are accepted with a note; anything else is refused.
CHIP_IDS = {0x68: "MPU6050", 0x70: "MPU6500", 0x71: "MPU9250"}

# Sensitivity per full-scale range, from the register map (sections 4.4 and 4.5).
GYRO_LSB_PER_DPS = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
ACCEL_LSB_PER_G = {2: 16384, 4: 8192, 8: 4096, 16: 2048}
_GYRO_RANGES = (250, 500, 1000, 2000)
_ACCEL_RANGES = (2, 4, 8, 16)


class SensorError(OSError):
    """The MPU6050 is absent, not an MPU6050, or refused a setting; the message says which."""


class MPU6050:
    """MPU6050 on an I2C bus: probe, configure, burst-read the 14 data bytes."""

    def __init__(self, i2c, addr=0x68):
        self.i2c = i2c
        self.addr = addr
        self.buf = bytearray(DATA_SIZE)  # the latest burst read, reused by every read
        self._b1 = bytearray(1)
        self.chip = None
        self.who_am_i = None

    def _write(self, reg, value):
        self._b1[0] = value
        self.i2c.writeto_mem(self.addr, reg, self._b1)

    def _read(self, reg):
        self.i2c.readfrom_mem_into(self.addr, reg, self._b1)
        return self._b1[0]

    def probe(self):
        """Read WHO_AM_I; return the chip name or raise SensorError saying what answered."""
        try:
            ident = self._read(_WHO_AM_I)
        except OSError as err:
            code = err.args[0] if err.args else None
            if code == _ENODEV:
                raise SensorError(
                    "no device answers at I2C address 0x%02x (OSError %d ENODEV): check the "
                    "MPU6050's wiring and power" % (self.addr, _ENODEV)
                )
            raise SensorError(
                "the I2C read of WHO_AM_I at address 0x%02x failed (OSError %s): check the "
                "wiring" % (self.addr, code)
            )
        self.who_am_i = ident
        if ident not in CHIP_IDS:
            raise SensorError(
                "the device at I2C address 0x%02x answers WHO_AM_I 0x%02x, not an MPU6050 "
                "(0x68)" % (self.addr, ident)
            )
        self.chip = CHIP_IDS[ident]
        return self.chip

    def configure(self, accel_range_g=2, gyro_range_dps=250, dlpf_cfg=3, smplrt_div=0):
        """Wake the sensor and set its sample divider, low-pass filter and full-scale ranges."""
        if gyro_range_dps not in GYRO_LSB_PER_DPS:
            raise ValueError("gyro range must be 250, 500, 1000 or 2000 deg/s")
        if accel_range_g not in ACCEL_LSB_PER_G:
            raise ValueError("accelerometer range must be 2, 4, 8 or 16 g")
        if not 0 <= dlpf_cfg <= 6:
            raise ValueError("DLPF_CFG must be 0..6")
        if not 0 <= smplrt_div <= 255:
            raise ValueError("SMPLRT_DIV must be 0..255")
        self._write(_PWR_MGMT_1, _CLKSEL_PLL_XGYRO)
        self._write(_SMPLRT_DIV, smplrt_div)
        self._write(_CONFIG, dlpf_cfg)
        self._write(_GYRO_CONFIG, _GYRO_RANGES.index(gyro_range_dps) << 3)  # FS_SEL, bits 3-4
        self._write(_ACCEL_CONFIG, _ACCEL_RANGES.index(accel_range_g) << 3)  # AFS_SEL, bits 3-4
        # Read one back: a bus that acknowledges writes but stores nothing is caught here.
        if self._read(_GYRO_CONFIG) & 0x18 != _GYRO_RANGES.index(gyro_range_dps) << 3:
            raise SensorError("the MPU6050 did not keep its GYRO_CONFIG setting")

    def read_raw(self):
        """Burst-read the 14 data bytes (big-endian int16 x7) into self.buf and return it."""
        self.i2c.readfrom_mem_into(self.addr, _ACCEL_XOUT_H, self.buf)
        return self.buf
