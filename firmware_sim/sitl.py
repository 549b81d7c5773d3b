"""Software-in-the-loop board: the firmware on a simulated HAL driving a plant, one clock.

    sim = Sitl(arm="paper4dof", plant="kinematic", servo="ideal", seed=0)
    sim = Sitl(arm="mine", image="path/to/image", arm_hash="...")   # boots that firmware image
    sim.uart_host_write(frame_bytes); sim.run_ms(20); reply = sim.uart_host_read()
    sim.plant.tip_m(), sim.firmware.state, sim.now_us

`SitlBus(node_ids=(1, 2, 3))` puts several MCUs on one CAN bus sharing one clock.

Both are views over a `firmware_sim.world.World` (``sim.world``, and ``sim.board`` for the
one MCU a Sitl shows): the world owns the clock, the bus and the boards, and its
``run_ms`` is the one place simulated time advances (clock, PWM frame latch into the plant,
CAN arbitration and delivery, then each MCU's tick). Same seed and same inputs give the
same bytes out.

Fault knobs (all in the simulated HAL and plant, never in the firmware):
  sim.uart.to_mcu / .to_host .loss_rate / .dup_rate / .bit_error_rate, sim.uart.connected
  sim.can_bus.error_frame_rate, .inject_error_frames(n), .force_bus_off(node), .flood(...),
      .recovery_blocked, .host_attached
  sim.flash.cut_power_at_byte(n), sim.flash.corrupt(addr)
  sim.press_estop(True/False), sim.cpu.hang_ms(ms), sim.plant.stall(joint)
  sim.power_cut(), sim.power_on()
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from firmware_sim.world import PLANTS, Board, ImageBootError, SitlError, World

__all__ = ["PLANTS", "ImageBootError", "Sitl", "SitlBus", "SitlError"]


class Sitl:
    """One simulated MCU with its plant. ``Sitl(...)`` makes a World of its own;
    ``Sitl.view(world, board)`` shows one board of a shared World (a SitlBus node)."""

    def __init__(self, *, arm: str = "paper4dof", plant: str = "kinematic", servo: str = "ideal",
                 seed: int = 0, node_id: int = 1, dry_run: bool = False,
                 telemetry_hz: int | None = None,
                 flash_image: bytes | str | Path | None = None, image: str | Path | None = None,
                 arm_hash: str | None = None) -> None:
        world = World(seed=seed)
        board = world.add_board(arm=arm, plant=plant, servo=servo, seed=seed, node_id=node_id,
                                dry_run=dry_run, telemetry_hz=telemetry_hz, flash_image=flash_image,
                                image=image, arm_hash=arm_hash)
        self._show(world, board)

    @classmethod
    def view(cls, world: World, board: Board) -> Sitl:
        sim = cls.__new__(cls)
        sim._show(world, board)
        return sim

    def _show(self, world: World, board: Board) -> None:
        self.world = world
        self.board = board
        # the parts that live as long as the board, as plain attributes (callers reach in)
        self.clock = world.clock
        self.can_bus = world.can_bus
        self.hal = board.hal
        self.uart = board.uart
        self.can = board.can
        self.pwm = board.pwm
        self.adc = board.adc
        self.gpio = board.gpio
        self.watchdog = board.watchdog
        self.flash = board.flash
        self.cpu = board.cpu
        self.crypto = board.crypto
        self.plant = board.plant
        self.plant_kind = board.plant_kind
        self.arm_name = board.arm_name
        self.arm_module = board.arm_module
        self.geometry = board.geometry
        self.ik_solver = board.ik_solver
        self.table_hash = board.table_hash
        self.seed = board.seed
        self.node_id = board.node_id
        self.telemetry_hz = board.telemetry_hz

    # ------------------------------------------------------------------ power and reset
    def install_plant(self, plant: Any, adc_sample: Any = None) -> None:
        """Board.install_plant: another plant (and ADC source) before the first tick."""
        self.board.install_plant(plant, adc_sample)
        self.plant = plant

    def reset_mcu(self, *, by_watchdog: bool = False) -> None:
        """Reset the MCU: RAM and peripherals restart, flash and the plant stay."""
        self.board.reset_mcu(by_watchdog=by_watchdog)

    def power_cut(self) -> None:
        """Supply off: the MCU stops, PWM pulses vanish (servos go limp and hold)."""
        self.board.power_cut()

    def power_on(self) -> None:
        self.board.power_on()

    def press_estop(self, pressed: bool = True) -> None:
        self.board.press_estop(pressed)

    # ------------------------------------------------------------------ what changes
    @property
    def firmware(self) -> Any:
        """The running firmware (a new instance after each reset)."""
        return self.board.firmware

    @property
    def state(self) -> int:
        return self.board.firmware.state

    @property
    def powered(self) -> bool:
        return self.board.powered

    @property
    def power_losses(self) -> int:
        return self.board.power_losses

    @property
    def resets(self) -> int:
        return self.board.resets

    @property
    def frame_hook(self) -> Callable[[tuple[int, ...]], None] | None:
        """``f(outputs_us)`` at each PWM latch (invariant checkers)."""
        return self.board.frame_hook

    @frame_hook.setter
    def frame_hook(self, hook: Callable[[tuple[int, ...]], None] | None) -> None:
        self.board.frame_hook = hook

    # ------------------------------------------------------------------ time
    @property
    def now_us(self) -> int:
        return self.world.clock.now_us

    def run_ms(self, ms: int, *, plant_every_ms: bool = False) -> None:
        """Advance simulated time by `ms` milliseconds (one control tick each; World.run_ms)."""
        self.world.run_ms(ms, plant_every_ms=plant_every_ms)

    def quiet_ms(self, limit_ms: int) -> int:
        """How many of the next ``limit_ms`` milliseconds nothing happens in (World.quiet_ms)."""
        return self.world.quiet_ms(limit_ms)

    # ------------------------------------------------------------------ host side
    def uart_host_write(self, data: bytes) -> None:
        self.uart.host_write(bytes(data))

    def uart_host_read(self) -> bytes:
        return self.uart.host_read()

    def can_host_send(self, arbitration_id: int, data: bytes) -> bool:
        """False when the host adapter's transmit buffer is full (the frame is dropped)."""
        return self.can_bus.host_send(arbitration_id, bytes(data))

    def can_host_recv(self) -> list[tuple[int, bytes]]:
        return self.can_bus.host_recv()

    # ------------------------------------------------------------------ inspection
    def flash_image(self) -> bytes:
        return self.board.flash_image()

    def save_flash(self, path: str | Path) -> None:
        self.board.save_flash(path)

    def counters(self) -> dict:
        """Firmware, link and HAL counters (what the robustness and dry-run tools report)."""
        return self.board.counters()


class SitlBus:
    """Several MCUs on one CAN bus, one clock, no host UARTs. Node i gets seed + i."""

    def __init__(self, node_ids: Iterable[int] = (1, 2, 3), **kwargs: Any) -> None:
        node_ids = tuple(node_ids)
        if not node_ids or len(set(node_ids)) != len(node_ids):
            raise SitlError(f"node ids must be distinct and non-empty, got {node_ids}")
        if "node_id" in kwargs:
            raise SitlError("SitlBus takes node_ids=, not node_id=")
        seed = kwargs.pop("seed", 0)
        self.world = World(seed=seed)
        self.clock = self.world.clock
        self.can_bus = self.world.can_bus
        self.nodes = {
            nid: Sitl.view(self.world, self.world.add_board(node_id=nid, seed=seed + i, uart=False,
                                                            **kwargs))
            for i, nid in enumerate(node_ids)
        }

    @property
    def now_us(self) -> int:
        return self.world.clock.now_us

    def node(self, node_id: int) -> Sitl:
        return self.nodes[node_id]

    def run_ms(self, ms: int, *, plant_every_ms: bool = False) -> None:
        self.world.run_ms(ms, plant_every_ms=plant_every_ms)

    def quiet_ms(self, limit_ms: int) -> int:
        return self.world.quiet_ms(limit_ms)

    def can_host_send(self, arbitration_id: int, data: bytes) -> bool:
        """False when the host adapter's transmit buffer is full (the frame is dropped)."""
        return self.can_bus.host_send(arbitration_id, bytes(data))

    def can_host_recv(self) -> list[tuple[int, bytes]]:
        return self.can_bus.host_recv()


def make_sim(
    *,
    nodes: tuple[int, ...] = (1,),
    can: bool = False,
    **sitl_kwargs: Any,
) -> Any:
    """A Sitl (one node on serial) or a SitlBus (CAN, one or more nodes)."""
    if can or len(nodes) > 1:
        return SitlBus(node_ids=tuple(nodes), **sitl_kwargs)
    return Sitl(node_id=nodes[0], **sitl_kwargs)
