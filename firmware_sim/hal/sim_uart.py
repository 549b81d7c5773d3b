"""Simulated UART: bounded byte rings in each direction, overflow counters, and the fault
knobs of a bad cable (byte loss, duplication, bit errors, unplugged), applied on the wire as
ArduPilot SITL does, never in the application."""

from __future__ import annotations

import random

from firmware_sim.board import BOARD
from firmware_sim.hal.interfaces import Uart


class LineFaults:
    """Per-direction wire faults; rates are probabilities per byte."""

    def __init__(self, rng: random.Random) -> None:
        self.loss_rate = 0.0
        self.dup_rate = 0.0
        self.bit_error_rate = 0.0
        self.bytes_lost = 0
        self.bytes_duplicated = 0
        self.bits_flipped = 0
        self._rng = rng

    @property
    def active(self) -> bool:
        return bool(self.loss_rate or self.dup_rate or self.bit_error_rate)

    def apply(self, data: bytes) -> bytes:
        rng = self._rng
        out = bytearray()
        for byte in data:
            if self.loss_rate and rng.random() < self.loss_rate:
                self.bytes_lost += 1
                continue
            if self.bit_error_rate and rng.random() < self.bit_error_rate:
                byte ^= 1 << rng.randrange(8)
                self.bits_flipped += 1
            out.append(byte)
            if self.dup_rate and rng.random() < self.dup_rate:
                out.append(byte)
                self.bytes_duplicated += 1
        return bytes(out)


class SimUart(Uart):
    """The MCU side is the `Uart` interface; the host side is `host_write` / `host_read`."""

    def __init__(self, *, rx_capacity: int = BOARD.uart_rx_capacity,
                 tx_capacity: int = BOARD.uart_tx_capacity, seed: int = 0) -> None:
        self.rx_capacity = rx_capacity
        self.tx_capacity = tx_capacity
        self._rx = bytearray()  # host -> MCU, waiting for the firmware
        self._tx = bytearray()  # MCU -> host, waiting for the host
        self.rx_overflows = 0  # bytes dropped because the MCU's receive ring was full
        # Where in the receive stream bytes were dropped (the overrun flag, with the count
        # the driver keeps): [absolute stream offset, bytes dropped there]. ``read`` stops at
        # the next mark, so the firmware learns of a gap exactly where it lies.
        self._rx_head = 0  # bytes the MCU has read since reset
        self._gaps: list[list[int]] = []
        self.tx_overflows = 0  # bytes dropped because the transmit ring was full
        self.rx_bytes = 0
        self.tx_bytes = 0
        self.connected = True  # False: cable pulled, every byte in both directions is lost
        rng = random.Random(seed ^ 0x5A17)
        self.to_mcu = LineFaults(rng)
        self.to_host = LineFaults(rng)

    # --- MCU side ------------------------------------------------------------------------
    def rx_available(self) -> int:
        return len(self._rx)

    def read(self, max_bytes: int) -> bytes:
        rx = self._rx
        if not rx:
            return b""
        if self._gaps:  # never read across an overrun: the bytes after it are another run
            max_bytes = min(max_bytes, self._gaps[0][0] - self._rx_head)
        data = bytes(rx[:max_bytes])
        del rx[:max_bytes]
        self._rx_head += len(data)
        return data

    def take_overrun(self) -> int:
        gaps = self._gaps
        if gaps and gaps[0][0] == self._rx_head:
            return gaps.pop(0)[1]
        return 0

    def tx_free(self) -> int:
        return self.tx_capacity - len(self._tx)

    def write(self, data: bytes) -> int:
        """Queue what fits in the transmit ring; returns the bytes accepted. The rest is
        dropped and counted in ``tx_overflows``. Wire faults act after the ring (on the
        cable), so they never change the count the firmware sees."""
        n = len(data)
        room = self.tx_capacity - len(self._tx)
        if n > room:
            self.tx_overflows += n - room
            data = data[:room]
            n = room
        if not self.connected:
            return n  # the UART still shifts the bytes out; they reach nobody
        if self.to_host.active:
            data = self.to_host.apply(data)
        self._tx += data
        self.tx_bytes += len(data)
        return n

    # --- host side -----------------------------------------------------------------------
    def host_write(self, data: bytes) -> None:
        if not self.connected or not data:
            return
        if self.to_mcu.active:
            data = self.to_mcu.apply(data)
        room = self.rx_capacity - len(self._rx)
        if len(data) > room:
            dropped = len(data) - room
            self.rx_overflows += dropped
            data = data[:room]
            at = self._rx_head + len(self._rx) + len(data)
            if self._gaps and self._gaps[-1][0] == at:
                self._gaps[-1][1] += dropped  # the ring stayed full: one longer gap
            else:
                self._gaps.append([at, dropped])
        self._rx += data
        self.rx_bytes += len(data)

    @property
    def host_pending(self) -> int:
        """Bytes the MCU sent that the host has not read yet."""
        return len(self._tx)

    def host_read(self) -> bytes:
        data = bytes(self._tx)
        self._tx.clear()
        return data

    def reset_mcu_side(self) -> None:
        """MCU reset: the receive ring is cleared; bytes already sent stay on the wire."""
        self._rx.clear()
        self._gaps.clear()
        self._rx_head = 0
