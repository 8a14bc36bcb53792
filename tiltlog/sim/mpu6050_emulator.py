"""A register-level MPU6050 for the emulated I2C bus, fed by :class:`SensorModel`.

It behaves as the chip does for a driver: power-on with the SLEEP bit set and zeroed data
registers, WHO_AM_I 0x68, register pointer auto-increment on bursts, data registers that hold the
latest internal sample (refreshed at internal rate / (1 + SMPLRT_DIV)) and freeze while asleep,
DATA_RDY in INT_STATUS, DEVICE_RESET. FIFO, interrupts pins, DMP, I2C master, self-test and
cycle mode are not modelled; their registers read back what was written.

Samples are generated a second at a time and kept as ready-made 14-byte register images, so a
burst read of 0x3B..0x48 is an index computation and a bytes slice.
"""

from __future__ import annotations

from tiltlog.sim.clock import VirtualClock
from tiltlog.sim.sensor_model import ChipConfig, ModelState, SensorModel, register_images

MPU6050_ADDRESS = 0x68
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
INT_STATUS = 0x3A
ACCEL_XOUT_H = 0x3B
DATA_END = 0x49  # one past GYRO_ZOUT_L
PWR_MGMT_1 = 0x6B
WHO_AM_I = 0x75

_REGISTER_COUNT = 128
_SLEEP = 0x40
_DEVICE_RESET = 0x80
_CONFIG_REGISTERS = frozenset((SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG))
_READ_ONLY = frozenset(range(INT_STATUS, DATA_END)) | {WHO_AM_I}
_IMAGE = DATA_END - ACCEL_XOUT_H  # 14 bytes


def _reads_any(memaddr: int, nbytes: int, first: int, stop: int) -> bool:
    """Whether a read of ``nbytes`` from ``memaddr`` (wrapping at 0x7F) touches first..stop-1."""
    return nbytes >= _REGISTER_COUNT or any(
        (reg - memaddr) % _REGISTER_COUNT < nbytes for reg in range(first, stop)
    )


class _SampleStream:
    """Register images for one configuration, from the moment it took effect."""

    def __init__(
        self, model: SensorModel, config: ChipConfig, epoch_ns: int, state: ModelState | None
    ) -> None:
        self.model = model
        self.config = config
        self.epoch_ns = epoch_ns
        self._decimate = 1 + config.smplrt_div
        # sample index k = elapsed_ns * rate / (1e9 * decimate), kept in integers so it is exact
        self._num = config.internal_rate_hz
        self._den = 1_000_000_000 * self._decimate
        self._block_len = max(1, round(config.sample_rate_hz))  # one second of samples
        self._state = state
        self._k0 = 0
        self._count = 0
        self._images = b""
        self._block = None

    def index_at(self, now_ns: int) -> int:
        return (now_ns - self.epoch_ns) * self._num // self._den

    def image_at(self, now_ns: int) -> bytes:
        j = (now_ns - self.epoch_ns) * self._num // self._den - self._k0
        if j >= self._count:
            self._advance_to(j + self._k0)
            j = (now_ns - self.epoch_ns) * self._num // self._den - self._k0
        return self._images[j * _IMAGE : (j + 1) * _IMAGE]

    def state_at(self, now_ns: int) -> ModelState:
        """The filter and bias state at the sample current at ``now_ns`` (to carry it over)."""
        self.image_at(now_ns)
        j = self.index_at(now_ns) - self._k0
        return ModelState(self._block.values[j].copy(), self._block.gyro_walk_dps[j].copy())

    def _advance_to(self, k: int) -> None:
        # Blocks are generated back to back, even across a long sleep_ms, so that the filters
        # and the bias walk stay continuous.
        while k >= self._k0 + self._count:
            self._k0 += self._count
            self._make_block()

    def _make_block(self) -> None:
        # What the block starts from is kept, so that remake() can draw it again.
        self._block_from = (self._state, self.model.rng.bit_generator.state)
        start_s = self.epoch_ns * 1e-9 + self._k0 * self._decimate / self._num
        block = self.model.generate(start_s, self._block_len, self.config, self._state)
        self._state = block.end_state
        self._block = block
        self._count = self._block_len
        self._images = register_images(block.values, self.config)

    def remake(self) -> None:
        """Generate the current block again from the same filter state and the same random
        draws: after the motion changed (its timing), the noise stays what it was."""
        if self._block is None:
            return
        self._state, self.model.rng.bit_generator.state = self._block_from
        self._make_block()


class EmulatedMPU6050:
    """The chip on the bus: registers, with data registers backed by a :class:`SensorModel`."""

    def __init__(
        self, model: SensorModel, clock: VirtualClock, *, address: int = MPU6050_ADDRESS
    ) -> None:
        self.model = model
        self.clock = clock
        self.address = address
        self.regs = bytearray(_REGISTER_COUNT)
        self._stream: _SampleStream | None = None
        self._status_index = -1
        self._power_on()

    @property
    def config(self) -> ChipConfig:
        r = self.regs
        return ChipConfig(
            dlpf_cfg=r[CONFIG] & 0x07,
            smplrt_div=r[SMPLRT_DIV],
            gyro_fs_sel=(r[GYRO_CONFIG] >> 3) & 0x03,
            accel_fs_sel=(r[ACCEL_CONFIG] >> 3) & 0x03,
        )

    @property
    def asleep(self) -> bool:
        return self._stream is None

    def _power_on(self) -> None:
        # RM 3: every register resets to 0x00 except PWR_MGMT_1 (0x40, asleep) and WHO_AM_I.
        self.regs[:] = bytes(_REGISTER_COUNT)
        self.regs[PWR_MGMT_1] = _SLEEP
        self.regs[WHO_AM_I] = MPU6050_ADDRESS
        self._stream = None

    # -- bus side --------------------------------------------------------------------------------

    def read(self, memaddr: int, nbytes: int) -> bytes:
        """Bytes from ``memaddr`` on, the register pointer auto-incrementing (wrapping at 0x7F)."""
        stream = self._stream
        if memaddr == ACCEL_XOUT_H and nbytes == _IMAGE and stream is not None:
            return stream.image_at(self.clock.now_ns())  # the driver's burst read, fast path
        end = memaddr + nbytes
        if stream is not None and _reads_any(memaddr, nbytes, ACCEL_XOUT_H, DATA_END):
            self.regs[ACCEL_XOUT_H:DATA_END] = stream.image_at(self.clock.now_ns())
        if _reads_any(memaddr, nbytes, INT_STATUS, INT_STATUS + 1):
            self._update_data_ready()
        if end <= _REGISTER_COUNT:
            return bytes(self.regs[memaddr:end])
        return bytes(self.regs[(memaddr + i) % _REGISTER_COUNT] for i in range(nbytes))

    def write(self, memaddr: int, data: bytes) -> None:
        touched_config = False
        for i, value in enumerate(data):
            reg = (memaddr + i) % _REGISTER_COUNT
            if reg == PWR_MGMT_1:
                self._write_power(value)
            elif reg not in _READ_ONLY:
                touched_config |= reg in _CONFIG_REGISTERS and self.regs[reg] != value
                self.regs[reg] = value
        if touched_config and self._stream is not None:
            now = self.clock.now_ns()
            state = self._stream.state_at(now)
            self._stream = _SampleStream(self.model, self.config, now, state)

    def remake_ahead(self) -> None:
        """The samples generated ahead of now, made again (see _SampleStream.remake)."""
        if self._stream is not None:
            self._stream.remake()

    def _write_power(self, value: int) -> None:
        if value & _DEVICE_RESET:
            self._power_on()  # the reset bit clears itself; the chip comes back asleep
            return
        was_asleep = self._stream is None
        self.regs[PWR_MGMT_1] = value
        now = self.clock.now_ns()
        if value & _SLEEP and not was_asleep:
            # Asleep the data registers keep their last sample.
            self.regs[ACCEL_XOUT_H:DATA_END] = self._stream.image_at(now)
            self._stream = None
        elif not value & _SLEEP and was_asleep:
            self._stream = _SampleStream(self.model, self.config, now, None)
            self._status_index = -1

    def _update_data_ready(self) -> None:
        # DATA_RDY_INT (bit 0) is set by each new sample and cleared by reading INT_STATUS.
        if self._stream is None:
            self.regs[INT_STATUS] = 0
            return
        k = self._stream.index_at(self.clock.now_ns())
        self.regs[INT_STATUS] = 0x01 if k != self._status_index else 0x00
        self._status_index = k
