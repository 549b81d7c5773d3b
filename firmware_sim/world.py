"""The simulated world: one clock, one CAN bus, the boards on it, and the ONE place that
advances simulated time (``World.run_ms``).

    world = World(seed=0)
    board = world.add_board(arm="paper4dof", plant="kinematic", servo="ideal", node_id=1)
    board.uart.host_write(frame_bytes); world.run_ms(20); reply = board.uart.host_read()

A board is one simulated MCU: its HAL built from a ``BoardSpec`` (``firmware_sim.board``),
the firmware flashed with an arm's tables, and the plant its PWM pins drive and its ADC
reads. Each simulated millisecond, in this order:

1. the clock advances 1 ms;
2. every board at a PWM frame boundary latches its compare registers, its plant takes the
   pulses and its ``frame_hook(outputs_us)`` (if set) sees them;
3. the CAN bus arbitrates and delivers, when anything is waiting (a frame in a mailbox or
   from the host, a flood, a bus-off recovery);
4. every board's MCU runs one control tick, unless it is powered off or hung; a tick that
   lets the watchdog expire, or a hang that outlasts it, resets the MCU.

Tickless idle (``World.tickless``, on by default): when no frame starts, the bus is idle and
every MCU says it has nothing to do until a known tick (``Firmware.idle_until_ms``: its next
telemetry, heartbeat or host-lost deadline, nothing waiting in its links), the world moves
the clock over those milliseconds in one step and each MCU accounts for its idle ticks at
once (``Firmware.skip_idle``). Every observable is the same as stepping them one by one;
``quiet_ms`` tells a caller how far it may step without missing anything.

At the end of a run every plant is advanced to the clock, so what a caller measures is the
state now (``plant_every_ms``: at every millisecond, as calls of ``run_ms(1)`` would). Same
seeds and same inputs give the same bytes out. ``firmware_sim.sitl.Sitl`` (one board) and
``SitlBus`` (several on one bus) are views over a World.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from firmware_sim.board import BOARD, BoardSpec
from firmware_sim.firmware.app.firmware import Firmware
from firmware_sim.firmware.image import FAULT_ARM, ImageFault
from firmware_sim.generated import protocol_defs as P
from firmware_sim.hal.sim_can import SimCanBus
from firmware_sim.hal.sim_flash import PowerLoss
from firmware_sim.hal.sim_hal import SimHal
from firmware_sim.hal.sim_periph import SimClock
from firmware_sim.plant.geometry import ArmGeometry, load_arm_module
from firmware_sim.plant.presets import load_preset

PLANTS = ("kinematic", "physics")
STEP_US = 1000  # the world's step: one millisecond
NEVER_US = 1 << 62  # a board that never ticks (powered off) sets no deadline
NODE_ID_MAX = 63  # CAN node ids are 6 bits; 0 is the broadcast address


class SitlError(ValueError):
    """Bad simulator options (unknown arm, plant, servo preset, flash image, board)."""


class ImageBootError(SitlError):
    """The MCU refused its firmware image at boot; ``code`` is the boot fault code
    (firmware_sim/firmware/image.py FAULT_*)."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


def flash_image_dir(arm_name: str, image: str | Path | None, arm_hash: str | None) -> tuple[Any, Any, bytes]:
    """Boot an arm's firmware image: (arm config namespace, IK solver, table hash bytes).

    ``image`` is an image directory (docs/IMAGE.md); None finds the image for ``arm_hash``
    (shipped or in the user's cache) or, without a hash, the shipped image of ``arm_name``.
    The board's arm is ``arm_hash`` when given, else the shipped arm's of that name; an image
    built for another arm, a corrupt or mismatched one, is a boot fault (ImageBootError)."""
    from firmware_sim.firmware.ik.solver import IkSolver, TableMismatchError
    from firmware_sim.images import find_image, load_image_dir, shipped_image

    if arm_hash is None:
        try:
            arm_hash = load_arm_module(arm_name).ARM_HASH
        except ValueError:
            arm_hash = None  # not a shipped arm: the image's own arm
    path = Path(image) if image is not None else (find_image(arm_hash) if arm_hash else shipped_image(arm_name))
    if path is None:
        raise SitlError(f"no firmware image for arm {arm_name!r}" + (f" (hash {arm_hash})" if arm_hash else "")
                        + "; make one with `armctl build --arm FILE`")
    try:
        img, _manifest = load_image_dir(path, arm_hash=arm_hash)
        solver = IkSolver(img.tables, img.arm)
    except ImageFault as exc:
        raise ImageBootError(exc.code, str(exc)) from exc
    except TableMismatchError as exc:
        raise ImageBootError(FAULT_ARM, f"boot fault IMAGE_ARM: {path}: {exc}") from exc
    return img.arm, solver, bytes.fromhex(str(img.tables.TABLE_HASH))[:8]


def _make_plant(kind: str, geometry: ArmGeometry, preset: Any, seed: int, spec: BoardSpec) -> Any:
    if kind == "kinematic":
        from firmware_sim.plant.kinematic import KinematicPlant

        return KinematicPlant(geometry, preset, seed=seed, board=spec)
    if kind == "physics":
        from firmware_sim.plant.physics import PhysicsPlant

        return PhysicsPlant(geometry, preset, seed=seed, board=spec)
    raise SitlError(f"unknown plant {kind!r}; choose one of {', '.join(PLANTS)}")


def _check_spec(spec: BoardSpec, dof: int) -> None:
    """What the world's stepping needs of a board: a tick per step, whole-step PWM frames,
    a channel per joint."""
    if spec.tick_hz * STEP_US != 1_000_000:
        raise SitlError(f"board {spec.name}: tick_hz {spec.tick_hz}; the world steps the MCU "
                        f"every {STEP_US} us (tick_hz 1000)")
    if spec.pwm_frame_us <= 0 or spec.pwm_frame_us % STEP_US:
        raise SitlError(f"board {spec.name}: pwm_frame_us {spec.pwm_frame_us} is not a whole "
                        f"number of {STEP_US} us steps")
    if spec.pwm_channels != dof:
        raise SitlError(f"board {spec.name}: {spec.pwm_channels} PWM channels for a {dof}-joint arm")


def _read_image(image: bytes | str | Path | None, spec: BoardSpec) -> bytes | None:
    if image is None:
        return None
    if isinstance(image, (bytes, bytearray)):
        data = bytes(image)
    else:
        path = Path(image)
        if not path.exists():
            return None  # a fresh board: blank flash, saved with save_flash()
        data = path.read_bytes()
    size = spec.flash_page_size * spec.flash_pages
    if len(data) != size:
        raise SitlError(f"flash image is {len(data)} bytes, expected {size}")
    return data


class Board:
    """One simulated MCU on a World: its HAL (``hal``, built from ``spec``), the firmware
    (``firmware``, rebuilt at each reset) and the plant. Fault knobs live on the peripherals
    (``uart``, ``can``, ``flash``, ``cpu``, ``gpio``) and the plant, and here: ``power_cut``,
    ``power_on``, ``reset_mcu``, ``press_estop``.

    Hooks: ``frame_hook(outputs_us)`` at each PWM latch (invariant checkers);
    ``on_escape(exc)`` receives an exception that escaped the firmware's tick (the fuzz
    campaign counts them) instead of it propagating out of ``World.run_ms``."""

    def __init__(self, *, spec: BoardSpec, clock: SimClock, can_bus: SimCanBus, node_id: int,
                 seed: int, arm_name: str, arm_module: Any, ik_solver: Any, table_hash: bytes,
                 plant: Any, plant_kind: str, with_uart: bool, dry_run: bool,
                 flash_image: bytes | None, telemetry_hz: int | None) -> None:
        self.spec = spec
        self.node_id = node_id
        self.seed = seed
        self.arm_name = arm_name
        self.arm_module = arm_module
        self.geometry = plant.geometry
        self.ik_solver = ik_solver
        self.table_hash = table_hash
        self.plant = plant
        self.plant_kind = plant_kind
        self.telemetry_hz = telemetry_hz  # overrides the saved parameter after each boot
        self.hal = hal = SimHal(spec, clock=clock, can_bus=can_bus, node_id=node_id,
                                adc_sample=lambda ch: plant.adc_counts(ch, clock.now_us),
                                seed=seed, with_uart=with_uart, dry_run=dry_run,
                                flash_image=flash_image)
        self.clock = clock
        self.uart = hal.sim_uart
        self.can = hal.can
        self.pwm = hal.pwm
        self.adc = hal.adc
        self.gpio = hal.gpio
        self.watchdog = hal.watchdog
        self.flash = hal.flash
        self.cpu = hal.cpu
        self.crypto = hal.crypto
        self.frame_hook: Callable[[tuple[int, ...]], None] | None = None
        self.on_escape: Callable[[Exception], None] | None = None
        self.powered = True
        self.power_losses = 0
        self.resets = 0
        self.next_frame_us = clock.now_us + self.pwm.frame_us
        self._boot_firmware()

    # ------------------------------------------------------------------ power and reset
    def _boot_firmware(self) -> None:
        self.clock.boot_us = self.clock.now_us
        self.firmware = Firmware(self.hal, self.arm_module, self.ik_solver, table_hash=self.table_hash)
        self._overrides_pending = self.telemetry_hz is not None

    def install_plant(self, plant: Any, adc_sample: Callable[[int], int] | None = None) -> None:
        """Put another plant behind the pins (and, optionally, another source behind the ADC,
        e.g. a built arm's offsets) before the board's first tick, so a campaign can fly a
        different physical arm on the same firmware. Refused once the board has run."""
        if self.clock.now_us or self.adc.conversions:
            raise RuntimeError("install a plant before the board runs")
        self.plant = plant
        self.geometry = plant.geometry
        clock = self.clock
        self.adc.connect(adc_sample or (lambda ch: plant.adc_counts(ch, clock.now_us)))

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

    # ------------------------------------------------------------------ the world's steps
    def _latch_frame(self, t_us: int) -> None:
        """Step 2: a PWM frame starts; the plant takes the pulses."""
        self.next_frame_us += self.pwm.frame_us
        outputs = self.pwm.latch()
        self.plant.set_pulses(t_us, outputs)
        if self.frame_hook is not None:
            self.frame_hook(outputs)

    def _tick(self) -> None:
        """Step 4: one control tick of the MCU, with its watchdog and power-loss handling."""
        if not self.powered:
            return
        cpu = self.cpu
        if cpu.hang_us:
            cpu.hang_us -= STEP_US
            if self.watchdog.expired():
                self.reset_mcu(by_watchdog=True)
            return
        try:
            self.firmware.tick()
        except PowerLoss:
            self.power_cut()
            return
        except Exception as exc:
            if self.on_escape is None:
                raise
            self.on_escape(exc)
            return
        if self._overrides_pending:
            # after the tick that booted the firmware (boot loads the saved parameters)
            self._overrides_pending = False
            self.firmware.config_set(P.PARAM_TELEMETRY_HZ, self.telemetry_hz)
        if self.watchdog.expired():
            self.reset_mcu(by_watchdog=True)

    def _quiet_until_us(self) -> int:
        """The time of the last tick up to which this MCU only idles (tickless idle); at most
        the clock when its next tick may have work."""
        if not self.powered:
            return NEVER_US  # no ticks at all (its PWM frames still latch)
        firmware = self.firmware
        if self.cpu.hang_us or self._overrides_pending or self.pwm.frame_pending \
                or "tick" in vars(firmware):  # a tick replaced from outside (an injected bug)
            return 0
        return self.clock.boot_us + (firmware.idle_until_ms() - 1) * STEP_US

    def _skip_idle(self) -> None:
        """The world skipped this MCU's idle ticks up to now (see _quiet_until_us)."""
        if self.powered:
            self.firmware.skip_idle()

    # ------------------------------------------------------------------ inspection
    @property
    def state(self) -> int:
        return self.firmware.state

    def flash_image(self) -> bytes:
        return self.flash.image()

    def save_flash(self, path: str | Path) -> None:
        Path(path).write_bytes(self.flash.image())

    def counters(self) -> dict:
        """Firmware, link and HAL counters (what the robustness and dry-run tools report)."""
        fw = self.firmware
        pwm = self.pwm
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
            "pwm_frames": pwm.frames,
            "pwm_max_us": pwm.max_pulse_us,
            "pwm_min_us": pwm.min_pulse_us if pwm.frames else 0,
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


class World:
    """One clock, one CAN bus (seeded with ``seed``) and the boards on it. ``tickless``
    False steps every millisecond (the reference the tickless stepping must equal)."""

    def __init__(self, *, seed: int = 0, tickless: bool = True) -> None:
        self.seed = seed
        self.tickless = tickless
        self.skipped_ms = 0  # milliseconds stepped over by tickless idle
        self.clock = SimClock()
        self.can_bus = SimCanBus(seed=seed)
        self.boards: list[Board] = []

    @property
    def now_us(self) -> int:
        return self.clock.now_us

    def add_board(self, *, arm: str = "paper4dof", plant: str = "kinematic", servo: str = "ideal",
                  seed: int | None = None, node_id: int = 1, dry_run: bool = False,
                  telemetry_hz: int | None = None, flash_image: bytes | str | Path | None = None,
                  uart: bool = True, spec: BoardSpec = BOARD, image: str | Path | None = None,
                  arm_hash: str | None = None) -> Board:
        """Put one MCU on the bus: ``spec`` is its hardware, ``arm`` the tables flashed into
        it, ``plant``/``servo`` what its pins drive; ``seed`` (default: the world's) seeds
        its UART wire faults and ADC noise; ``uart=False`` leaves it without a host UART;
        ``telemetry_hz`` overrides that parameter after boot; ``flash_image`` is bytes or a
        file (a missing file is a blank flash); ``image`` the firmware image directory to
        boot (default: the arm's shipped or cached image, see flash_image_dir) and
        ``arm_hash`` the hash of the arm the board drives (checked against the image)."""
        arm_module, ik_solver, table_hash = flash_image_dir(arm, image, arm_hash)
        try:
            preset = load_preset(servo)
        except ValueError as exc:
            raise SitlError(str(exc)) from exc
        if not 1 <= node_id <= NODE_ID_MAX:
            raise SitlError(f"node id {node_id} out of range 1..{NODE_ID_MAX}")
        if any(b.node_id == node_id for b in self.boards):
            raise SitlError(f"node id {node_id} is already on this bus")
        if telemetry_hz is not None and not 0 <= telemetry_hz <= P.PARAM_TELEMETRY_HZ_MAX:
            raise SitlError(f"telemetry_hz {telemetry_hz} out of range 0..{P.PARAM_TELEMETRY_HZ_MAX}")
        geometry = ArmGeometry.from_module(arm_module)
        _check_spec(spec, geometry.dof)
        seed = self.seed if seed is None else seed
        board = Board(spec=spec, clock=self.clock, can_bus=self.can_bus, node_id=node_id,
                      seed=seed, arm_name=arm, arm_module=arm_module, ik_solver=ik_solver,
                      table_hash=table_hash,
                      plant=_make_plant(plant, geometry, preset, seed, spec), plant_kind=plant,
                      with_uart=uart, dry_run=dry_run,
                      flash_image=_read_image(flash_image, spec), telemetry_hz=telemetry_hz)
        self.boards.append(board)
        return board

    def board(self, node_id: int) -> Board:
        for b in self.boards:
            if b.node_id == node_id:
                return b
        raise KeyError(f"no board with node id {node_id}")

    def quiet_ms(self, limit_ms: int) -> int:
        """How many of the next ``limit_ms`` milliseconds are quiet: no PWM frame starts,
        the bus is idle and every MCU only idles, so nothing leaves a board (0 with tickless
        off). A host sending input at a known time limits the span to it."""
        now = self.clock.now_us
        quiet = self._quiet_until_us(now + int(limit_ms) * STEP_US) if self.tickless else now
        return (quiet - now) // STEP_US

    def _quiet_until_us(self, end_us: int) -> int:
        """The last millisecond up to ``end_us`` before which nothing but idle ticks
        happen (the clock itself when the next millisecond is not quiet)."""
        now = self.clock.now_us
        bus = self.can_bus
        if bus.pending or bus.host_tx or bus.busy:
            return now
        until = end_us
        for b in self.boards:
            frame = b.next_frame_us - STEP_US  # the latch millisecond is not quiet
            if frame < until:
                until = frame
            if until <= now:
                return now
            board = b._quiet_until_us()
            if board < until:
                until = board
        return until if until > now else now

    def run_ms(self, ms: int, *, plant_every_ms: bool = False) -> None:
        """Advance simulated time by ``ms`` milliseconds: the only loop that moves time.
        ``plant_every_ms``: advance the plants at every millisecond, so the plants' state
        (a kinematic plant's floats) is what ``ms`` calls of ``run_ms(1)`` leave."""
        clock = self.clock
        boards = self.boards
        tickless = self.tickless
        end_us = clock.now_us + int(ms) * STEP_US
        while clock.now_us < end_us:
            t = clock.now_us + STEP_US
            quiet = self._quiet_until_us(end_us) if tickless else 0
            skip = quiet >= t  # tickless idle: the quiet milliseconds in one step
            if skip:
                if plant_every_ms:
                    for at in range(t, quiet, STEP_US):  # the last one below, as for a step
                        for b in boards:
                            b.plant.advance(at)
                self.skipped_ms += (quiet - clock.now_us) // STEP_US
                t = quiet
            clock.now_us = t
            if skip:
                for b in boards:
                    b._skip_idle()
            else:
                self._step_ms(t)
            if plant_every_ms:
                for b in boards:
                    b.plant.advance(t)
        if not plant_every_ms:
            now = clock.now_us
            for b in boards:
                b.plant.advance(now)

    def _step_ms(self, t: int) -> None:
        """The millisecond ending at ``t`` (the clock already there): PWM latches, the bus,
        the MCU ticks."""
        bus = self.can_bus
        for b in self.boards:
            if t >= b.next_frame_us:
                b._latch_frame(t)
        if bus.pending or bus.host_tx or bus.busy:
            bus.step_ms(t // 1000)
        for b in self.boards:
            b._tick()
