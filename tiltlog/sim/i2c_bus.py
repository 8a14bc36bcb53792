"""An emulated ``machine.I2C``: the firmware's driver talks to it exactly as to the real bus.

Errors are MicroPython's: no ACK from an address is ``OSError(19)`` (ENODEV), a disturbed
transfer ``OSError(5)`` (EIO). Both are raised as ``OSError(errno, name)`` so ``e.args[0]`` (what
MicroPython code inspects) and CPython's ``e.errno`` both hold the number. Each transfer costs the
virtual time its bits take on the wire at ``freq``.
"""

from __future__ import annotations

import errno
import random
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

from tiltlog.sim.clock import VirtualClock


class I2CDevice(Protocol):
    address: int

    def read(self, memaddr: int, nbytes: int) -> bytes: ...

    def write(self, memaddr: int, data: bytes) -> None: ...


@dataclass(frozen=True)
class EioSchedule:
    """When transfers fail with EIO: fixed windows, and/or random bursts at a mean rate.

    ``windows`` are (start_s, end_s) pairs of virtual time; ``bursts_per_s`` starts bursts of
    ``burst_s`` seconds at exponentially distributed intervals (a loose wire), seeded.
    """

    windows: tuple[tuple[float, float], ...] = ()
    bursts_per_s: float = 0.0
    burst_s: float = 0.005
    seed: int = 0


class _EioInjector:
    def __init__(self, schedule: EioSchedule) -> None:
        self.schedule = schedule
        self.bursts: list[tuple[float, float]] = []  # the random bursts realised so far
        self._rng = random.Random(schedule.seed)
        self._next_burst = self._draw_gap(0.0)
        self._burst_end = -1.0

    def _draw_gap(self, after: float) -> float:
        rate = self.schedule.bursts_per_s
        return after + self._rng.expovariate(rate) if rate > 0 else float("inf")

    def failing(self, now_s: float) -> bool:
        while now_s >= self._next_burst:
            self._burst_end = self._next_burst + self.schedule.burst_s
            self.bursts.append((self._next_burst, self._burst_end))
            self._next_burst = self._draw_gap(self._next_burst)
        if now_s < self._burst_end:
            return True
        return any(start <= now_s < end for start, end in self.schedule.windows)


class EmulatedI2C:
    """``machine.I2C`` look-alike carrying emulated devices, in the clock's virtual time."""

    def __init__(
        self,
        clock: VirtualClock,
        devices: Iterable[I2CDevice] = (),
        *,
        freq: int = 400_000,
        eio: EioSchedule | None = None,
        transfer_time: bool = True,
    ) -> None:
        self.clock = clock
        self.freq = freq
        self._devices: dict[int, I2CDevice] = {}
        self._ns_per_bit = 1e9 / freq if transfer_time else 0.0
        self._eio = _EioInjector(eio) if eio is not None else None
        self._pointer: dict[int, int] = {}
        self._wire: dict[int, int] = {}  # transfer bytes -> its wire time, ns (_wire_ns)
        self.eio_injected = 0  # how many OSError(5) this bus has raised
        self.transfers = 0
        for device in devices:
            self.attach(device)

    def attach(self, device: I2CDevice) -> None:
        self._devices[device.address] = device

    @property
    def eio_bursts(self) -> list[tuple[float, float]]:
        """The random EIO bursts drawn so far, as (start_s, end_s)."""
        return list(self._eio.bursts) if self._eio is not None else []

    def _device(self, addr: int, wire_bytes: int) -> I2CDevice:
        # Called at the start of a transfer: faults and sampling happen at this instant, and
        # the transfer's wire time is charged afterwards by _finish.
        self.transfers += 1
        device = self._devices.get(addr)
        if device is None:
            self._finish(1)  # the address byte goes out, nobody ACKs
            raise OSError(errno.ENODEV, "ENODEV")
        if self._eio is not None and self._eio.failing(self.clock.now_s()):
            self.eio_injected += 1
            self._finish(wire_bytes)
            raise OSError(errno.EIO, "EIO")
        return device

    def _finish(self, wire_bytes: int) -> None:
        # 9 clocks a byte (8 data + ACK) plus start/stop conditions.
        self.clock.advance_ns(int((wire_bytes * 9 + 3) * self._ns_per_bit))

    def _wire_ns(self, wire_bytes: int) -> int:
        """What _finish lets pass, worked out once per transfer size (the burst read's is
        asked for every sample)."""
        ns = self._wire.get(wire_bytes)
        if ns is None:
            ns = self._wire[wire_bytes] = max(0, int((wire_bytes * 9 + 3) * self._ns_per_bit))
        return ns

    # -- machine.I2C API ---------------------------------------------------------------------------

    def scan(self) -> list[int]:
        self._finish(112)  # one address probe for each of 0x08..0x77
        return sorted(self._devices)

    def readfrom_mem_into(self, addr: int, memaddr: int, buf, *, addrsize: int = 8) -> None:
        n = len(buf)
        device = self._device(addr, n + 3)
        buf[:] = device.read(memaddr, n)
        self.clock._now_ns += self._wire_ns(n + 3)  # (_finish, for the hot path)

    def readfrom_mem(self, addr: int, memaddr: int, nbytes: int, *, addrsize: int = 8) -> bytes:
        device = self._device(addr, nbytes + 3)
        data = device.read(memaddr, nbytes)
        self._finish(nbytes + 3)
        return data

    def writeto_mem(self, addr: int, memaddr: int, buf, *, addrsize: int = 8) -> None:
        device = self._device(addr, len(buf) + 2)
        device.write(memaddr, bytes(buf))
        self._finish(len(buf) + 2)

    def writeto(self, addr: int, buf, stop: bool = True) -> int:
        """Raw write: the first byte sets the register pointer, the rest are written from it."""
        data = bytes(buf)
        device = self._device(addr, len(data) + 1)
        if data:
            self._pointer[addr] = data[0]
            if len(data) > 1:
                device.write(data[0], data[1:])
                self._pointer[addr] = (data[0] + len(data) - 1) % 128
        self._finish(len(data) + 1)
        return len(data)  # MicroPython returns the number of ACKs

    def readfrom_into(self, addr: int, buf, stop: bool = True) -> None:
        n = len(buf)
        device = self._device(addr, n + 1)
        pointer = self._pointer.get(addr, 0)
        buf[:] = device.read(pointer, n)
        self._pointer[addr] = (pointer + n) % 128
        self._finish(n + 1)

    def readfrom(self, addr: int, nbytes: int, stop: bool = True) -> bytes:
        buf = bytearray(nbytes)
        self.readfrom_into(addr, buf, stop)
        return bytes(buf)
