"""A lean simulated board around the real firmware, for the fuzz campaign.

It wires the firmware application (``firmware_sim.firmware.app.firmware.Firmware``) to the
simulated HAL pieces (UART, CAN controller on a simulated bus, PWM timer, flash, e-stop
GPIO, crypto) and to an *ideal* servo: each ADC channel reads back the last pulse the PWM
put on the pin, so a commanded motion is measured exactly and no following-error fault
hides the behaviour under test. The full plant (``firmware_sim.sitl``) is for the fault
scenarios; fuzzing the link and the command handler only needs the real firmware tick at
1 kHz, the PWM frame latch at 50 Hz and the invariant check at each latch.
"""

from __future__ import annotations

import importlib

from firmware_sim.firmware.app.firmware import Firmware
from firmware_sim.hal.interfaces import Hal
from firmware_sim.hal.sim_can import SimCanBus
from firmware_sim.hal.sim_flash import SimFlash
from firmware_sim.hal.sim_periph import (
    SimAdc,
    SimClock,
    SimCpu,
    SimCrypto,
    SimGpio,
    SimPwm,
    SimWatchdog,
)
from firmware_sim.hal.sim_uart import SimUart

ADC_FULL_SCALE = 4095
ADC_US_AT_ZERO = 500  # the board's potentiometer wiring (firmware.py: ADC_PULSE_AT_ZERO_US)
ADC_US_SPAN = 2000
FRAME_US = 20_000


class FuzzBoard:
    """One simulated MCU: ``step_ms`` advances the clock, latches PWM frames, runs a tick."""

    def __init__(self, *, seed: int = 0, node_id: int = 1, arm: str = "paper4dof",
                 with_ik: bool = True) -> None:
        arm_mod = importlib.import_module(f"firmware_sim.generated.arm_{arm}")
        self.arm = arm_mod
        self.clock = SimClock()
        self.uart = SimUart(seed=seed, rx_capacity=1024, tx_capacity=1 << 16)
        self.bus = SimCanBus(seed=seed)
        self.can = self.bus.add_controller(node_id)
        self.pwm = SimPwm()
        self.flash = SimFlash()
        self.gpio = SimGpio(node_id=node_id)
        self.watchdog = SimWatchdog(self.clock)
        # ideal servos start at home, in pulse units
        self.servo_us = [self._home_pulse(j) for j in range(4)]
        self.adc = SimAdc(self._sample)
        hal = Hal(clock=self.clock, uart=self.uart, can=self.can, pwm=self.pwm, adc=self.adc,
                  gpio=self.gpio, watchdog=self.watchdog, flash=self.flash, crypto=SimCrypto(),
                  cpu=SimCpu())
        self.hal = hal
        ik = None
        if with_ik:
            from firmware_sim.firmware.ik.solver import IkSolver

            tables = importlib.import_module(f"firmware_sim.generated.ik_tables_{arm}")
            ik = IkSolver(tables, arm_mod)
        else:
            from firmware_sim.firmware.app.firmware import NullIkSolver

            ik = NullIkSolver()
        self.fw = Firmware(hal, arm_mod, ik)
        self.escaped = 0  # exceptions that escaped Firmware.tick (must stay 0)
        self.on_frame = None  # callback(outputs) at each PWM latch
        self.fw.tick()  # boot

    def _home_pulse(self, j: int) -> int:
        a = self.arm
        lo, hi = a.LOWER_MDEG[j], a.UPPER_MDEG[j]
        pl, pu = a.PULSE_AT_LOWER_US[j], a.PULSE_AT_UPPER_US[j]
        return pl + (a.HOME_MDEG[j] - lo) * (pu - pl) // (hi - lo)

    def _sample(self, channel: int) -> int:
        us = self.servo_us[channel]
        return ((us - ADC_US_AT_ZERO) * ADC_FULL_SCALE + ADC_US_SPAN // 2) // ADC_US_SPAN

    def step_ms(self, n: int = 1) -> None:
        clock = self.clock
        pwm = self.pwm
        fw = self.fw
        for _ in range(n):
            clock.now_us += 1000
            if clock.now_us % FRAME_US == 0:
                out = pwm.latch()
                for j in range(4):
                    if out[j]:
                        self.servo_us[j] = out[j]
                if self.on_frame is not None:
                    self.on_frame(out)
            self.bus.step_ms(clock.now_us // 1000)
            try:
                fw.tick()
            except Exception:  # noqa: BLE001 - counted: the invariant is that none escape
                self.escaped += 1

    # -- host side --------------------------------------------------------------------------
    def serial_write(self, data: bytes) -> None:
        self.uart.host_write(data)

    def serial_read(self) -> bytes:
        return self.uart.host_read()

    def can_send(self, frames) -> None:
        """Put frames on the wire to the firmware's controller (acceptance filter applies)."""
        for arb, data in frames:
            self.can.deliver(arb, bytes(data))

    def can_read(self) -> list[tuple[int, bytes]]:
        return self.bus.host_recv()
