"""Software-in-the-loop board: the firmware on a simulated HAL driving a plant, one clock.

    sim = Sitl(arm="paper4dof", plant="kinematic", servo="ideal", seed=0)
    sim.uart_host_write(frame_bytes); sim.run_ms(20); reply = sim.uart_host_read()
    sim.plant.tip_m(), sim.firmware.state, sim.now_us

`SitlBus(node_ids=(1, 2, 3))` puts several MCUs on one CAN bus sharing one clock.

Each simulated millisecond: the clock advances 1 ms; at each 20 ms boundary the PWM timer
latches its compare registers and the plant receives the pulses; the CAN bus arbitrates and
delivers; then the MCU runs one control tick (unless it is hung, powered off or being reset
by the watchdog). Same seed and same inputs give the same bytes out.

Fault knobs (all in the simulated HAL and plant, never in the firmware):
  sim.uart.to_mcu / .to_host .loss_rate / .dup_rate / .bit_error_rate, sim.uart.connected
  sim.can_bus.error_frame_rate, .inject_error_frames(n), .force_bus_off(node), .flood(...),
      .recovery_blocked, .host_attached
  sim.flash.cut_power_at_byte(n), sim.flash.corrupt(addr)
  sim.press_estop(True/False), sim.cpu.hang_ms(ms), sim.plant.stall(joint)
  sim.power_cut(), sim.power_on()
"""

from __future__ import annotations

import importlib
from pathlib import Path

from firmware_sim.firmware.app.firmware import Firmware, NullIkSolver
from firmware_sim.generated import protocol_defs as P
from firmware_sim.hal.interfaces import Hal, NullUart
from firmware_sim.hal.sim_can import SimCanBus
from firmware_sim.hal.sim_flash import PowerLoss, SimFlash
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
from firmware_sim.plant.geometry import ArmGeometry, load_arm_module
from firmware_sim.plant.presets import load_preset

PLANTS = ("kinematic", "physics")
FLASH_PAGE_SIZE = 1024
FLASH_PAGES = 2


class SitlError(ValueError):
    """Bad simulator options (unknown arm, plant, servo preset, flash image)."""


def make_ik_solver(arm_name: str, arm_module):
    """The IK solver flashed with this arm's tables, or a NullIkSolver if none are exported."""
    mod_name = "firmware_sim.generated.ik_tables_" + arm_name.replace("-", "_")
    try:
        tables = importlib.import_module(mod_name)
    except ModuleNotFoundError:
        return NullIkSolver(), bytes(8)
    from firmware_sim.firmware.ik.solver import IkSolver, TableMismatchError

    try:
        solver = IkSolver(tables, arm_module)
    except TableMismatchError as exc:
        raise SitlError(str(exc)) from exc
    table_hash = getattr(tables, "TABLE_HASH", getattr(tables, "MODEL_HASH", ""))
    try:
        hash_bytes = bytes.fromhex(str(table_hash))[:8]
    except ValueError:
        hash_bytes = str(table_hash).encode()[:8]
    return solver, hash_bytes


def _make_plant(kind: str, geometry: ArmGeometry, preset, seed: int):
    if kind == "kinematic":
        from firmware_sim.plant.kinematic import KinematicPlant

        return KinematicPlant(geometry, preset, seed=seed)
    if kind == "physics":
        from firmware_sim.plant.physics import PhysicsPlant

        return PhysicsPlant(geometry, preset, seed=seed)
    raise SitlError(f"unknown plant {kind!r}; choose one of {', '.join(PLANTS)}")


class Sitl:
    """One simulated MCU with its plant (and, unless shared, its own clock and CAN bus)."""

    def __init__(self, *, arm: str = "paper4dof", plant: str = "kinematic", servo: str = "ideal",
                 seed: int = 0, node_id: int = 1, dry_run: bool = False,
                 telemetry_hz: int | None = None, flash_image: bytes | str | Path | None = None,
                 _clock: SimClock | None = None, _bus: SimCanBus | None = None,
                 _with_uart: bool = True) -> None:
        try:
            self.arm_module = load_arm_module(arm)
            preset = load_preset(servo)
        except ValueError as exc:
            raise SitlError(str(exc)) from exc
        if not 1 <= node_id <= 63:
            raise SitlError(f"node id {node_id} out of range 1..63")
        if telemetry_hz is not None and not 0 <= telemetry_hz <= P.PARAM_TELEMETRY_HZ_MAX:
            raise SitlError(f"telemetry_hz {telemetry_hz} out of range 0..{P.PARAM_TELEMETRY_HZ_MAX}")
        self.arm_name = arm
        self.seed = seed
        self.node_id = node_id
        self.telemetry_hz = telemetry_hz
        self.geometry = ArmGeometry.from_module(self.arm_module)
        self.ik_solver, self.table_hash = make_ik_solver(arm, self.arm_module)
        self._owns_clock = _clock is None
        self.clock = _clock if _clock is not None else SimClock()
        self.can_bus = _bus if _bus is not None else SimCanBus(seed=seed)
        self.can = self.can_bus.add_controller(node_id)
        self.uart = SimUart(seed=seed) if _with_uart else None
        self.plant = _make_plant(plant, self.geometry, preset, seed)
        self.plant_kind = plant
        self.pwm = SimPwm()
        self.gpio = SimGpio(node_id=node_id, dry_run=dry_run)
        self.watchdog = SimWatchdog(self.clock)
        self.flash = SimFlash(page_size=FLASH_PAGE_SIZE, page_count=FLASH_PAGES,
                              image=_read_image(flash_image))
        self.cpu = SimCpu()
        self.crypto = SimCrypto()
        plant_ref = self.plant
        clock = self.clock
        self.adc = SimAdc(lambda ch: plant_ref.adc_counts(ch, clock.now_us))
        self.hal = Hal(clock=self.clock, uart=self.uart if self.uart else NullUart(), can=self.can,
                       pwm=self.pwm, adc=self.adc, gpio=self.gpio, watchdog=self.watchdog,
                       flash=self.flash, crypto=self.crypto, cpu=self.cpu)
        self.frame_hook = None  # callable(outputs_us) at each PWM latch (invariant checkers)
        self.powered = True
        self.power_losses = 0
        self.resets = 0
        self._next_frame_us = self.clock.now_us + self.pwm.frame_us
        self._boot_firmware()

    # ------------------------------------------------------------------ power and reset
    def _boot_firmware(self) -> None:
        self.clock.boot_us = self.clock.now_us
        self.firmware = Firmware(self.hal, self.arm_module, self.ik_solver, table_hash=self.table_hash)
        self._overrides_pending = self.telemetry_hz is not None

    def _apply_overrides(self) -> None:
        self._overrides_pending = False
        if self.telemetry_hz is not None:
            self.firmware.config_set(P.PARAM_TELEMETRY_HZ, self.telemetry_hz)

    def reset_mcu(self, *, by_watchdog: bool = False) -> None:
        """Reset the MCU: RAM and peripherals restart, flash and the plant stay."""
        self.resets += 1
        self.watchdog.on_reset(by_watchdog)
        self.pwm.reset()
        if self.uart is not None:
            self.uart.reset_mcu_side()
        self.can.reset()
        self.cpu.hang_us = 0
        self._boot_firmware()

    def power_cut(self) -> None:
        """Supply off: the MCU stops, PWM pulses vanish (servos go limp and hold)."""
        self.powered = False
        self.power_losses += 1
        self.pwm.reset()

    def power_on(self) -> None:
        if not self.powered:
            self.powered = True
            self.reset_mcu(by_watchdog=False)

    def press_estop(self, pressed: bool = True) -> None:
        self.gpio.estop_pressed = pressed

    # ------------------------------------------------------------------ time
    @property
    def now_us(self) -> int:
        return self.clock.now_us

    def run_ms(self, ms: int) -> None:
        """Advance simulated time by `ms` milliseconds (one control tick each)."""
        clock = self.clock
        bus = self.can_bus
        for _ in range(int(ms)):
            t = clock.now_us + 1000
            clock.now_us = t
            if t >= self._next_frame_us:
                self._pwm_frame(t)
            if bus.pending or bus.host_tx or bus.busy:
                bus.step_ms(t // 1000)
            self._mcu_ms(t)
        self.plant.advance(clock.now_us)

    def _pwm_frame(self, t: int) -> None:
        self._next_frame_us += self.pwm.frame_us
        outputs = self.pwm.latch()
        self.plant.set_pulses(t, outputs)
        if self.frame_hook is not None:
            self.frame_hook(outputs)

    def _mcu_ms(self, t: int) -> None:
        if not self.powered:
            return
        cpu = self.cpu
        if cpu.hang_us:
            cpu.hang_us -= 1000
            if self.watchdog.expired():
                self.reset_mcu(by_watchdog=True)
            return
        fw = self.firmware
        try:
            fw.tick()
        except PowerLoss:
            self.power_cut()
            return
        if self._overrides_pending:
            self._apply_overrides()
        if self.watchdog.expired():
            self.reset_mcu(by_watchdog=True)

    # ------------------------------------------------------------------ host side
    def uart_host_write(self, data: bytes) -> None:
        self.uart.host_write(bytes(data))

    def uart_host_read(self) -> bytes:
        return self.uart.host_read()

    def can_host_send(self, arbitration_id: int, data: bytes) -> None:
        self.can_bus.host_send(arbitration_id, bytes(data))

    def can_host_recv(self) -> list[tuple[int, bytes]]:
        return self.can_bus.host_recv()

    # ------------------------------------------------------------------ inspection
    def flash_image(self) -> bytes:
        return self.flash.image()

    def save_flash(self, path: str | Path) -> None:
        Path(path).write_bytes(self.flash.image())

    @property
    def state(self) -> int:
        return self.firmware.state

    def counters(self) -> dict:
        """Firmware, link and HAL counters (what the robustness and dry-run tools report)."""
        fw = self.firmware
        out = {
            "state": fw.state,
            "fault_flags": fw.fault_flags,
            "tick_overruns": fw.tick_overruns,
            "missed_ticks": fw.missed_ticks,
            "exceptions": fw.exceptions,
            "duplicates": fw.duplicates,
            "auth_failures": fw.auth_failures,
            "commands_executed": fw.commands_executed,
            "clamps": fw.clamps,
            "telemetry_sent": fw.telemetry_sent,
            "watchdog_resets": self.watchdog.resets,
            "resets": self.resets,
            "power_losses": self.power_losses,
            "pwm_frames": self.pwm.frames,
            "pwm_max_us": self.pwm.max_pulse_us,
            "pwm_min_us": self.pwm.min_pulse_us if self.pwm.frames else 0,
            "can_tec": self.can.tec,
            "can_rec": self.can.rec,
            "can_bus_off_events": self.can.bus_off_events,
        }
        if fw.booted:
            out["serial_link"] = dict(fw.links[0].counters)
            out["can_link"] = dict(fw.links[1].counters)
        if self.uart is not None:
            out["uart_rx_overflows"] = self.uart.rx_overflows
            out["uart_tx_overflows"] = self.uart.tx_overflows
        return out


def _read_image(image: bytes | str | Path | None) -> bytes | None:
    if image is None:
        return None
    if isinstance(image, (bytes, bytearray)):
        data = bytes(image)
    else:
        path = Path(image)
        if not path.exists():
            return None  # a fresh board: blank flash, saved with save_flash()
        data = path.read_bytes()
    if len(data) != FLASH_PAGE_SIZE * FLASH_PAGES:
        raise SitlError(f"flash image is {len(data)} bytes, expected {FLASH_PAGE_SIZE * FLASH_PAGES}")
    return data


class SitlBus:
    """Several MCUs on one CAN bus, one clock. Node i gets seed + i."""

    def __init__(self, node_ids=(1, 2, 3), **kwargs) -> None:
        node_ids = tuple(node_ids)
        if not node_ids or len(set(node_ids)) != len(node_ids):
            raise SitlError(f"node ids must be distinct and non-empty, got {node_ids}")
        if "node_id" in kwargs:
            raise SitlError("SitlBus takes node_ids=, not node_id=")
        seed = kwargs.pop("seed", 0)
        self.clock = SimClock()
        self.can_bus = SimCanBus(seed=seed)
        self.nodes = {
            nid: Sitl(node_id=nid, seed=seed + i, _clock=self.clock, _bus=self.can_bus,
                      _with_uart=False, **kwargs)
            for i, nid in enumerate(node_ids)
        }

    @property
    def now_us(self) -> int:
        return self.clock.now_us

    def node(self, node_id: int) -> Sitl:
        return self.nodes[node_id]

    def run_ms(self, ms: int) -> None:
        clock = self.clock
        bus = self.can_bus
        nodes = list(self.nodes.values())
        for _ in range(int(ms)):
            t = clock.now_us + 1000
            clock.now_us = t
            for n in nodes:
                if t >= n._next_frame_us:
                    n._pwm_frame(t)
            if bus.pending or bus.host_tx or bus.busy:
                bus.step_ms(t // 1000)
            for n in nodes:
                n._mcu_ms(t)
        for n in nodes:
            n.plant.advance(clock.now_us)

    def can_host_send(self, arbitration_id: int, data: bytes) -> None:
        self.can_bus.host_send(arbitration_id, bytes(data))

    def can_host_recv(self) -> list[tuple[int, bytes]]:
        return self.can_bus.host_recv()
