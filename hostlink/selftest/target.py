"""A lean stepping of one ``firmware_sim.sitl.Sitl`` for the fuzz campaign.

The Sitl's own ``run_ms`` is the reference; this does the same per millisecond (clock, PWM
latch into the plant, CAN bus, the MCU's tick with its watchdog and power-loss handling)
but hands every latched PWM frame to the invariant checker. The plant is the closed-form
kinematic servo with the ``ideal`` preset, so stepping it costs nothing between frames.
"""

from __future__ import annotations


class FuzzBoard:
    """One ``Sitl`` stepped lean: ``step_ms`` advances the clock, latches PWM frames into the
    plant (the closed-form kinematic servo, ``ideal`` preset), steps the CAN bus and runs the
    real firmware tick, calling ``on_frame(outputs)`` at each PWM latch."""

    def __init__(self, *, seed: int = 0, node_id: int = 1, arm: str = "paper4dof",
                 servo: str = "ideal") -> None:
        from firmware_sim.sitl import Sitl

        self.sitl = Sitl(arm=arm, plant="kinematic", servo=servo, seed=seed, node_id=node_id)
        s = self.sitl
        self.clock = s.clock
        self.uart = s.uart
        self.bus = s.can_bus
        self.can = s.can
        self.pwm = s.pwm
        self.gpio = s.gpio
        self.flash = s.flash
        self.escaped = 0  # exceptions that escaped Firmware.tick (must stay 0)
        self.on_frame = None  # callback(outputs) at each PWM latch
        # the host drains the UART at every PWM frame, as a host's reader thread would, so
        # the simulated transmit ring never overflows while the campaign is not looking
        self._host_rx = bytearray()
        self.step_ms(1)  # boot

    @property
    def fw(self):
        return self.sitl.firmware

    def step_ms(self, n: int = 1) -> None:
        s = self.sitl
        clock = self.clock
        bus = self.bus
        for _ in range(n):
            t = clock.now_us + 1000
            clock.now_us = t
            if t >= s._next_frame_us:
                s._pwm_frame(t)
                self._host_rx += self.uart.host_read()
                if self.on_frame is not None:
                    self.on_frame(self.pwm.outputs_us)
            if bus.pending or bus.host_tx:
                bus.step_ms(t // 1000)
            try:
                s._mcu_ms(t)
            except Exception:  # noqa: BLE001 - counted: the invariant is that none escape
                self.escaped += 1

    # -- host side --------------------------------------------------------------------------
    def serial_write(self, data: bytes) -> None:
        self.uart.host_write(data)

    def serial_read(self) -> bytes:
        data = bytes(self._host_rx) + self.uart.host_read()
        self._host_rx.clear()
        return data

    def can_send(self, frames) -> None:
        """Put frames on the wire to the firmware's controller (acceptance filter applies)."""
        for arb, data in frames:
            self.can.deliver(arb, bytes(data))

    def can_read(self) -> list[tuple[int, bytes]]:
        return self.bus.host_recv()
