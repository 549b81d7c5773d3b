"""The arm firmware: owns the tick and the state machine, and wires the parts. Integer only;
it sees nothing but the injected HAL, the link layer, the IK engine and the generated tables.

Main loop (``tick``, 1 kHz): kick the hardware watchdog, drain the links, sample the e-stop
input, and on each PWM frame start (50 Hz) run the servo task (ADC feedback, trajectory step,
following-error check, pulse computation). Telemetry and the CAN heartbeat run on their own
period. An idle tick is a handful of integer compares.

The parts (docs/FIRMWARE.md, "Module map"): servo.py (calibration, servo outputs, snapping),
motion.py (joint and straight-line moves), session.py (per-link dispatch, reply cache,
signing), commands.py (the handlers), telemetry.py (periodic frames, cycle accounting),
config.py (parameters, flash), ik_engine.py (the IK interface), probe.py (read-only view).

Units: joint angles mdeg, positions um, pulses us, times ms.
"""

from firmware_sim.board import BOARD
from firmware_sim.firmware.app import config as C
from firmware_sim.firmware.app.commands import Commands
from firmware_sim.firmware.app.config import ConfigStore
from firmware_sim.firmware.app.ik_engine import IkEngine, NullIkSolver, as_engine
from firmware_sim.firmware.app.motion import LineStep, Motion
from firmware_sim.firmware.app.probe import FirmwareProbe, FirmwareTestHooks
from firmware_sim.firmware.app.servo import Calibration, ServoBank
from firmware_sim.firmware.app.session import LinkSession, SessionCounters, SigningKey
from firmware_sim.firmware.app.telemetry import (
    CYCLES_FRAME_RX,
    CYCLES_SERVO_TASK,
    CYCLES_TELEMETRY,
    CYCLES_TICK,
    CycleMeter,
    Snapshot,
    Telemetry,
)
from firmware_sim.firmware.app.trajectory import FRAME_MS
from firmware_sim.firmware.link.can_link import CanLink
from firmware_sim.firmware.link.serial_link import SerialLink
from firmware_sim.generated import protocol_defs as P

__all__ = ["Firmware", "NullIkSolver"]

N_JOINTS = P.N_JOINTS
NO_FAULT = 0xFF  # STATUS.last_fault when nothing has gone wrong
STALL_FAULT_MS = FRAME_MS  # a tick this late has missed a servo frame: FAULT
FOLLOWING_FRAMES = 5  # frames (100 ms) beyond the threshold before the fault trips
CAN_BUS_OFF = 2  # Can.error_state() (interfaces.CAN_BUS_OFF)

LINK_SERIAL = 0
LINK_CAN = 1

ARMED_STATES = (1 << P.STATE_ARMED) | (1 << P.STATE_MOVING) | (1 << P.STATE_HOLD)
OUTPUTS_OFF_STATES = (1 << P.STATE_IDLE) | (1 << P.STATE_ESTOP) | (1 << P.STATE_BOOT)
DISARMED_STATES = (1 << P.STATE_IDLE) | (1 << P.STATE_FAULT) | (1 << P.STATE_ESTOP) | (1 << P.STATE_BOOT)
BOOT_FAULTS = P.FAULT_MASK_FLASH_CRC | P.FAULT_MASK_WATCHDOG_RESET


class Firmware:
    def __init__(self, hal, arm, ik_solver, *, table_hash: bytes = bytes(8)) -> None:
        self.hal = hal
        self.arm = arm
        self.ik: IkEngine = as_engine(ik_solver)
        self.table_hash = bytes(table_hash[:8]).ljust(8, b"\x00")
        self.state = P.STATE_BOOT
        self.booted = False
        # counters that the host and the tests read (through ``probe``)
        self.tick_overruns = 0  # late ticks and ticks over the cycle budget
        self.missed_ticks = 0
        self.exceptions = 0  # exceptions the tick's catch-all caught
        self.clamps = 0
        self.arms = 0  # ARMs from IDLE (a checker tells the first frame after one by it)
        self.last_fault = NO_FAULT
        self.fault_flags = 0
        self.session_counters = SessionCounters()
        self.probe = FirmwareProbe(self)
        self.test_hooks = FirmwareTestHooks(self)

    # ------------------------------------------------------------------ boot
    def _boot(self) -> None:
        hal = self.hal
        hal.watchdog.start(BOARD.watchdog_timeout_ms)
        self.store = ConfigStore(hal.flash)
        status, values, key, key_set = self.store.load()
        self.values = values if values is not None else C.factory_defaults(self.arm, hal.gpio.node_id_straps())
        self.signing = SigningKey(key, key_set)
        if status == C.LOAD_CORRUPT:
            self.flag(P.FAULT_BIT_FLASH_CRC)
        if hal.watchdog.reset_was_watchdog():
            self.flag(P.FAULT_BIT_WATCHDOG_RESET)
        self.node_id = self.values[C.I_NODE_ID]  # a changed node id applies after a reboot
        self.now_ms = hal.clock.millis()
        self.last_tick_ms = self.now_ms
        self.last_host_ms = self.now_ms
        self.host_lost_latched = False
        self.can_off_latched = False
        self.following_count = 0
        self.frames_off = 1 << 30  # PWM frames latched since the outputs went off
        self.meter = CycleMeter()
        self.telemetry = Telemetry(self.now_ms)
        self.motion = Motion(self.ik, self.meter)
        self.handlers = Commands(self).table()
        serial = SerialLink(hal.uart, self.node_id)
        can = CanLink(hal.can, self.node_id)
        self.links = (serial, can)
        # serial is point to point: telemetry flows from boot; CAN only once the host spoke
        self.sessions = (
            self._session(serial, hal.uart.rx_available, lambda n, _now: serial.poll(n), active=True),
            self._session(can, hal.can.rx_pending, can.poll, active=False),
        )
        self.dry_run = 0
        self.servo = ServoBank(self._apply_config())
        hal.pwm.enable_outputs(False)
        self.servo.read_feedback(hal.adc)
        self._track_measured()
        self.booted = True
        self.state = P.STATE_FAULT if self.fault_flags & BOOT_FAULTS else P.STATE_IDLE

    def _session(self, link, has_input, poll, *, active: bool) -> LinkSession:
        return LinkSession(link, has_input, poll, active=active, handlers=self.handlers,
                           counters=self.session_counters, signing=self.signing,
                           hmac_sha256=self.hal.crypto.hmac_sha256, on_host_seen=self._host_seen,
                           persist_timestamp=self.store.persist_hwm, timestamp_floor=self.store.hwm_ts)

    def _apply_config(self) -> Calibration:
        """Derive what the hot paths use from the parameter table."""
        v = self.values
        self.cal = Calibration.from_values(v, self.arm.HOME_MDEG)
        if self.booted:
            self.servo.cal = self.cal
        self.telemetry.set_rate(v[C.I_TELEMETRY_HZ], self.now_ms)
        self.heartbeat_timeout_ms = v[C.I_HEARTBEAT_TIMEOUT_MS]
        self.following_error_mdeg = v[C.I_FOLLOWING_ERROR_MDEG]
        self.pulse_snap = v[C.I_PULSE_SNAP]
        self.dry_run = 1 if (v[C.I_DRY_RUN] or self.hal.gpio.dry_run_strap()) else 0
        return self.cal

    # ------------------------------------------------------------------ main loop
    def tick(self) -> None:
        """One 1 kHz control tick."""
        if not self.booted:
            self._boot()
            return
        try:
            self._tick()
        except Exception:  # a firmware bug must not stop the loop: count it, stay safe
            self.exceptions += 1
            self._halt(None)

    def _tick(self) -> None:
        hal = self.hal
        hal.watchdog.kick()
        now = hal.clock.millis()
        self.now_ms = now
        late = now - self.last_tick_ms - 1
        self.last_tick_ms = now
        cycles = CYCLES_TICK
        self.meter.start_tick()
        if late > 0:
            self.missed_ticks += late
            self._overrun()
            if late >= STALL_FAULT_MS and self.state != P.STATE_ESTOP:
                self._halt(P.FAULT_BIT_TICK_OVERRUN)
        for session in self.sessions:  # an idle link costs one compare (has_input)
            if session.more or session.has_input():
                cycles += CYCLES_FRAME_RX * session.drain(now)
        if hal.gpio.estop_active() and self.state != P.STATE_ESTOP:
            self.enter_estop()
        if hal.pwm.frame_started():
            cycles += CYCLES_SERVO_TASK
            self._servo_task()
        telemetry = self.telemetry
        if now >= telemetry.next_ms:
            telemetry.schedule_next(now)
            cycles += CYCLES_TELEMETRY
            self._send_telemetry()
        if now >= telemetry.next_heartbeat_ms:
            seq, payload = telemetry.heartbeat(self.state, self.fault_flags, now)
            self.links[LINK_CAN].send(P.MSG_HEARTBEAT, seq, payload)
        if (ARMED_STATES >> self.state) & 1 and self.heartbeat_timeout_ms \
                and now - self.last_host_ms > self.heartbeat_timeout_ms and not self.host_lost_latched:
            self._host_lost()
        if self.meter.end_tick(cycles):
            self._overrun()

    def _overrun(self) -> None:
        self.tick_overruns += 1
        self.flag(P.FAULT_BIT_TICK_OVERRUN)

    # ------------------------------------------------------------------ tickless idle
    def idle_until_ms(self) -> int:
        """The first tick (ms since boot) with work to do if no input arrives and no PWM
        frame starts before it: the next TELEMETRY frame, CAN heartbeat or host-lost check.
        Every tick before it would only kick the watchdog and close an idle tick, which
        ``skip_idle`` does for all of them at once (tickless idle, as FreeRTOS's
        configUSE_TICKLESS_IDLE). 0 when the next tick may have work: frames waiting in a
        link, the e-stop newly pressed, a tick missed, not booted yet."""
        if not self.booted or self.hal.clock.millis() != self.last_tick_ms or not self.meter.idle_fits:
            return 0
        for session in self.sessions:
            if session.more or session.has_input():
                return 0
        if self.hal.gpio.estop_active() and self.state != P.STATE_ESTOP:
            return 0
        telemetry = self.telemetry
        wake = telemetry.next_ms
        if telemetry.next_heartbeat_ms < wake:
            wake = telemetry.next_heartbeat_ms
        if (ARMED_STATES >> self.state) & 1 and self.heartbeat_timeout_ms and not self.host_lost_latched:
            lost = self.last_host_ms + self.heartbeat_timeout_ms + 1  # first tick past the timeout
            if lost < wake:
                wake = lost
        return wake

    def skip_idle(self) -> None:
        """Stand for the idle ticks up to the clock's millisecond, which the world skipped
        (``idle_until_ms``): leave what the last of them would have left (the watchdog kicked
        now, the tick time, an idle tick's cycles in the meter)."""
        self.hal.watchdog.kick()
        self.now_ms = self.last_tick_ms = self.hal.clock.millis()
        self.meter.idle_ticks()

    # ------------------------------------------------------------------ servo task (50 Hz)
    def _track_measured(self) -> None:
        """While disarmed the setpoint follows the arm (clamped into the limits), so arming
        starts where it stands."""
        target = self.servo.measured_clamped_mdeg()
        self.motion.traj.reset_at(target)
        self.servo.track(target)

    def _servo_task(self) -> None:
        servo = self.servo
        servo.read_feedback(self.hal.adc)
        state = self.state
        if (DISARMED_STATES >> state) & 1:
            self.frames_off += 1
            if state == P.STATE_IDLE:
                self._track_measured()
            elif state == P.STATE_FAULT:
                self._check_can()
            return  # FAULT holds the last pulses; IDLE/ESTOP outputs are off
        # following error: the setpoint already on the pins vs the potentiometers
        if not self.dry_run:
            if servo.worst_following_mdeg() > self.following_error_mdeg:
                self.following_count += 1
                if self.following_count >= FOLLOWING_FRAMES:
                    self._halt(P.FAULT_BIT_FOLLOWING_ERROR)
                    return
            else:
                self.following_count = 0
        if state == P.STATE_MOVING or state == P.STATE_HOLD:
            self._step_motion(state)
        servo.output(self.motion.traj.position_mdeg, self.hal.pwm)
        self._check_can()

    def _step_motion(self, state: int) -> None:
        motion = self.motion
        if motion.linear is not None:
            step = motion.step_linear(self.cal)
            if step is LineStep.DONE:
                self.state = P.STATE_HOLD
                self._move_done()
            elif step is LineStep.BLOCKED:
                self.flag(P.FAULT_BIT_UNREACHABLE)
                self.controlled_stop()
        elif not motion.traj.step() and state == P.STATE_MOVING:
            self.state = P.STATE_HOLD
            self._move_done()

    def _move_done(self) -> None:
        """A move has reached its final target. After a Cartesian one, hold the integer
        pulses that land the tip closest to it (once per move: 125 integer FKs)."""
        servo = self.servo
        if not self.pulse_snap:
            servo.snap_goal_um = None
            return
        traj = self.motion.traj
        final = [self.cal.clamp_mdeg(j, traj.position_mdeg(j)) for j in range(N_JOINTS)]
        self.meter.charge(servo.snap(final, self.ik))

    def _check_can(self) -> None:
        can = self.hal.can
        if can.error_state() == CAN_BUS_OFF:
            if not self.can_off_latched:
                self.can_off_latched = True
                self.flag(P.FAULT_BIT_CAN_BUS_OFF)
                if self.state == P.STATE_MOVING:
                    self.controlled_stop()
            can.request_recovery()
        elif self.can_off_latched:
            self.can_off_latched = False

    # ------------------------------------------------------------------ state machine
    def is_armed(self) -> bool:
        return bool((ARMED_STATES >> self.state) & 1)

    def flag(self, bit: int) -> None:
        self.fault_flags |= 1 << bit
        self.last_fault = bit

    def _halt(self, bit: int | None) -> None:
        """FAULT: no more motion, the PWM keeps the last pulses (outputs held). ``bit`` is the
        fault bit; None for a caught exception, which has no bit of its own (``exceptions``
        counts it)."""
        if bit is not None:
            self.flag(bit)
        self.motion.halt()
        self.servo.snap_goal_um = None
        if self.state != P.STATE_ESTOP:
            self.state = P.STATE_FAULT

    def enter_estop(self) -> None:
        self.flag(P.FAULT_BIT_ESTOP)
        self.servo.clear_snap()
        if self.is_armed() or self.state == P.STATE_FAULT:
            self.frames_off = 0  # the pins were live until now
        self.hal.pwm.enable_outputs(False)
        self.motion.hold_at(self.servo.cmd_mdeg)
        self.state = P.STATE_ESTOP

    def controlled_stop(self) -> None:
        if self.state == P.STATE_MOVING:  # an arm already holding keeps its snapped pulses
            self.servo.clear_snap()
        self.motion.stop(self.cal)
        self.state = P.STATE_HOLD

    def _host_seen(self) -> None:
        self.last_host_ms = self.now_ms
        self.host_lost_latched = False

    def _host_lost(self) -> None:
        self.host_lost_latched = True
        self.flag(P.FAULT_BIT_HOST_LOST)
        self.controlled_stop()

    def arm_outputs(self) -> int:
        """IDLE -> ARMED; -1, or the joint standing too far outside its range to arm."""
        servo = self.servo
        # outputs switched off within this PWM frame (DISARM or RESET_FAULT, then ARM):
        # the pins never stopped, and a servo still on its way to the last pulse keeps
        # going there; otherwise start from where each servo stands
        last = list(servo.pulses_us) if self.frames_off == 0 else None
        servo.read_feedback(self.hal.adc)
        self._track_measured()
        first = servo.first_pulses_us(last)
        # A servo standing outside its calibrated range by more than one slew step (pushed
        # by hand, or calibration narrowed while disarmed) can be neither jumped in (slew
        # limit) nor driven out there (calibration limit): refuse, naming the joint.
        joint = servo.outside_slew_reach(first)
        if joint >= 0:
            return joint
        # within a slew step of the range: start on the nearest calibrated pulse
        servo.start_at(first, self.hal.pwm)
        self.hal.pwm.enable_outputs(not self.dry_run)
        self.following_count = 0
        self.arms += 1
        self.state = P.STATE_ARMED
        return -1

    def disarm(self) -> None:
        self.motion.linear = None
        if self.state != P.STATE_IDLE:
            self.frames_off = 0
        self.hal.pwm.enable_outputs(False)
        self.state = P.STATE_IDLE

    def reset_fault(self) -> None:
        s = self.state
        keep = P.FAULT_MASK_CAN_BUS_OFF if self.can_off_latched else 0
        self.fault_flags &= keep
        self.last_fault = NO_FAULT if not keep else P.FAULT_BIT_CAN_BUS_OFF
        self.following_count = 0
        if s == P.STATE_FAULT or s == P.STATE_ESTOP:
            if s == P.STATE_FAULT:  # FAULT held the pulses on the pins until now
                self.frames_off = 0
            self.hal.pwm.enable_outputs(False)
            self.state = P.STATE_IDLE

    def _speed_limits(self, speed_pct: int) -> list[int]:
        pct = speed_pct or 100
        return [max(1, self.cal.speed_mdeg_s[j] * pct // 100) for j in range(N_JOINTS)]

    def start_joint_move(self, target_mdeg: list[int], duration_ms: int, speed_pct: int,
                         smooth: bool = False) -> int:
        self.servo.clear_snap()
        t_ms = self.motion.start_joint_move(target_mdeg, self._speed_limits(speed_pct), self.cal, duration_ms,
                                            smooth)
        self.state = P.STATE_MOVING
        return t_ms

    def start_linear(self, goal_um, pitch_mdeg: int | None, goal_mdeg: list[int], duration_ms: int,
                     speed_pct: int, allow_clamp: bool) -> int:
        self.servo.clear_snap()
        self.state = P.STATE_MOVING
        total_ms, reachable = self.motion.start_linear(goal_um, pitch_mdeg, goal_mdeg, self.servo.cmd_mdeg,
                                                       duration_ms, speed_pct, allow_clamp, self.cal)
        if not reachable:
            self.flag(P.FAULT_BIT_UNREACHABLE)
            self.controlled_stop()
        return total_ms

    # ------------------------------------------------------------------ config and key
    def config_set(self, param: int, value: int) -> int:
        """Set a parameter in RAM; 0 or a NACK error code (also the board's boot hook)."""
        entry = C.PARAM_INDEX.get(param)
        if entry is None:
            return P.ERR_UNKNOWN_PARAM
        if entry[0] in C.MOTION_PARAMS and not (OUTPUTS_OFF_STATES >> self.state) & 1:
            return P.ERR_WRONG_STATE  # calibration only while no pulse is on the pins
        err = C.check_set(self.values, param, value)
        if err:
            return err
        self.values[entry[0]] = value
        self._apply_config()
        if C.I_SPEED <= entry[0] < C.I_SPEED + N_JOINTS and self.is_armed():
            self.servo.limit_preload(entry[0] - C.I_SPEED, self.hal.pwm)
        return 0

    def save_config(self) -> bool:
        """Write the parameters and the key to flash (CONFIG_SAVE)."""
        return self.store.save(self.values, self.signing.key, self.signing.key_set)

    def set_key(self, key: bytes, key_set: int) -> None:
        self.signing.key = key
        self.signing.key_set = key_set
        self.signing.epoch += 1
        for session in self.sessions:
            session.guard.reset(self.store.hwm_ts)

    # ------------------------------------------------------------------ periodic output
    def link_errors(self) -> int:
        return self.links[LINK_SERIAL].error_total + self.links[LINK_CAN].error_total

    def pin_pulses_us(self) -> list[int]:
        """The pulse on each pin: the compare values while the outputs drive the servos
        (ARMED, MOVING, HOLD, and FAULT, which holds them), 0 while they are off (IDLE,
        ESTOP, BOOT, and always in dry run)."""
        if self.dry_run or (OUTPUTS_OFF_STATES >> self.state) & 1:
            return [0] * N_JOINTS
        return self.servo.pulses_us

    def uart_overrun_bytes(self) -> int:
        return self.links[LINK_SERIAL].counters["rx_overrun_bytes"]

    def can_overrun_frames(self) -> int:
        return self.links[LINK_CAN].counters["rx_overrun_frames"]

    def tx_dropped_frames(self) -> int:
        return self.links[LINK_SERIAL].counters["tx_fail"] + self.links[LINK_CAN].counters["tx_fail"]

    def _send_telemetry(self) -> None:
        active = [s for s in self.sessions if s.active]
        if not active:
            return
        servo = self.servo
        snap = Snapshot(now_ms=self.now_ms, state=self.state, dry_run=self.dry_run, fault_flags=self.fault_flags,
                        cmd_mdeg=servo.cmd_mdeg, meas_mdeg=servo.meas_mdeg, pulses_us=self.pin_pulses_us(),
                        tip_um=self.motion.tip_um(servo.cmd_mdeg), tick_overruns=self.tick_overruns,
                        link_errors=self.link_errors(), uart_overrun_bytes=self.uart_overrun_bytes(),
                        can_overrun_frames=self.can_overrun_frames(), tx_dropped_frames=self.tx_dropped_frames())
        payload = self.telemetry.frame(snap, self.meter.take_max())
        seq = self.telemetry.next_seq()
        for session in active:
            session.link.send(P.MSG_TELEMETRY, seq, payload)
            self.telemetry.sent += 1

    # ------------------------------------------------------------------ counters kept by the parts
    @property
    def duplicates(self) -> int:
        return self.session_counters.duplicates

    @property
    def auth_failures(self) -> int:
        return self.session_counters.auth_failures

    @property
    def commands_executed(self) -> int:
        return self.session_counters.commands_executed

    @property
    def telemetry_sent(self) -> int:
        return self.telemetry.sent if self.booted else 0
