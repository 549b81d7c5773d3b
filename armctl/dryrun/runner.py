"""Run a mission through ``ArmClient`` and measure every waypoint.

The runner sees three things, whatever the transport:

- ``client``: an ``ArmClient`` (commands, status, telemetry);
- ``clock``: ``now()`` / ``advance(seconds)``: simulated time for the simulator (in process,
  or lock-step behind a pty/TCP/CAN server), the wall clock for a real device;
- ``probe`` (simulator only): the plant's TRUE state (tip, joint angles, pulses), read in
  process; None on real hardware, where the feedback (ADC -> joints -> FK) is all there is.

Per waypoint: send the command (an UNREACHABLE NACK stops the mission cleanly, with the
firmware's nearest point), poll status until the firmware stops moving, wait for the servos
to settle (tip still to 1 um over ``SETTLE_WINDOW_S``), dwell, then measure.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from armctl.dryrun import budget as budget_mod
from armctl.dryrun.model import REACHED, DryRunReport, WaypointResult, paper_error_mm
from hostlink.errors import ArmLinkError, ArmNack, ArmTimeoutError
from hostlink.mission import Action, Mission

POLL_S = 0.02  # status poll period (clock time)
SETTLE_WINDOW_S = 0.1  # settled: the tip stays within SETTLE_TOL_M (5 um) for this long
SETTLE_TOL_M = 5e-6
MOTION_MARGIN_S = 5.0
FEEDBACK_SETTLE_TOL_M = 0.3e-3  # hardware: settled by ADC feedback, which is noisy (~0.1 mm)
TRIM_MIN_US = 0.75  # a feedback shortfall below this is ADC noise, not dead band  # on top of the firmware's planned duration, before calling it a timeout


class Clock(Protocol):
    def now(self) -> float: ...

    def advance(self, seconds: float) -> None: ...


class Probe(Protocol):
    """The simulated plant's true state, read in process."""

    def tip_m(self) -> np.ndarray: ...

    def joints_rad(self) -> np.ndarray: ...

    def rest_rad(self) -> np.ndarray: ...  # where the servo horns would rest with no load

    def pulses_us(self) -> np.ndarray: ...


@dataclass
class RunOptions:
    progress: Callable[[int, int, str], None] | None = None  # (done, total, label)
    deadband_us: float | None = None  # the servo datasheet's dead band, for the budget's model check
    trim: bool = False  # dead-band trim from ADC feedback on every waypoint (else per mission step)
    # watches the run as it happens (a recorder, a live view): ``action(action, target_m)``
    # before each step is sent, ``waypoint(result)`` after each waypoint is measured
    observer: Any = None
    # ``on_waypoint(report, result)`` after each waypoint is measured (the CLI prints its row)
    on_waypoint: Callable[[DryRunReport, WaypointResult], None] | None = None


class WallClock:
    """A real device: real time."""

    def now(self) -> float:
        return time.monotonic()

    def advance(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class _Recorder:
    """Time series for the plots: plant truth when there is a probe, telemetry otherwise."""

    def __init__(self, arm: Any, probe: Probe | None) -> None:
        self.arm = arm
        self.probe = probe
        self.series: dict[str, list] = {
            "t_s": [], "plant_deg": [], "commanded_deg": [], "pulses_us": [], "tip_mm": [], "tip_error_mm": [],
        }
        self.target_m: np.ndarray | None = None
        self.last_tm: Any = None
        self.tm_log: list[Any] = []
        self.cycles: list[int] = []
        self.overruns = 0
        self.fw_link_errors = 0
        # instants the plots mark: {"t_s", "kind": "waypoint" | "fault", "label"}
        self.series["marks"] = []
        self._faults: tuple[str, ...] = ()

    def on_telemetry(self, tm: Any) -> None:
        self.last_tm = tm
        self.tm_log.append(tm)
        self.cycles.append(tm.cycles_per_tick)
        self.overruns = max(self.overruns, tm.tick_overruns)
        self.fw_link_errors = max(self.fw_link_errors, tm.link_errors)
        if tm.faults and not self._faults:  # a fault latched (the firmware's own tick time)
            self.mark(tm.time_s, "fault", ",".join(tm.faults))
        self._faults = tuple(tm.faults)
        if self.probe is None:  # real device: the telemetry IS the series
            self._append(tm.time_s, np.asarray(tm.meas_rad), np.asarray(tm.pulses_us), np.asarray(tm.tip_m))

    def mark(self, t: float, kind: str, label: str) -> None:
        self.series["marks"].append({"t_s": round(t, 6), "kind": kind, "label": label})

    def sample(self, t: float) -> None:
        if self.probe is None:
            return
        self._append(t, self.probe.joints_rad(), self.probe.pulses_us(), self.probe.tip_m())

    def _append(self, t: float, q: np.ndarray, pulses: np.ndarray, tip: np.ndarray) -> None:
        s = self.series
        # Python floats (tolist), not numpy scalars: the same values, rounded as before, faster
        s["t_s"].append(round(t, 6))
        s["plant_deg"].append([round(math.degrees(v), 5) for v in q.tolist()])
        cmd = self.last_tm.cmd_rad if self.last_tm is not None else q.tolist()
        s["commanded_deg"].append([round(math.degrees(v), 5) for v in cmd])
        s["pulses_us"].append([int(p) for p in pulses.tolist()])
        s["tip_mm"].append([round(v * 1000, 5) for v in tip.tolist()])
        err = None if self.target_m is None else float(np.linalg.norm(tip - self.target_m) * 1000)
        s["tip_error_mm"].append(err)


class MissionRunner:
    def __init__(
        self,
        client: Any,
        clock: Clock,
        arm: Any,
        probe: Probe | None = None,
        options: RunOptions | None = None,
    ) -> None:
        self.client = client
        self.clock = clock
        self.arm = arm
        self.probe = probe
        self.options = options or RunOptions()
        self.rec = _Recorder(arm, probe)
        self._before_us = np.zeros(arm.dof)
        self._tm_mark = 0
        self._hold_window = (0.0, 0.0)
        self.dry = False

    # -- time ----------------------------------------------------------------------------------
    def advance(self, seconds: float) -> None:
        """Let ``seconds`` pass, sampling the plant every poll period."""
        end = self.clock.now() + seconds
        while True:
            left = end - self.clock.now()
            if left <= 1e-9:
                return
            step = min(POLL_S, left)
            self.clock.advance(step)
            self.rec.sample(self.clock.now())

    # -- the mission ---------------------------------------------------------------------------
    def run(self, mission: Mission, report: DryRunReport) -> DryRunReport:
        wall0 = time.monotonic()
        t0 = self.clock.now()
        unsubscribe = self.client.on_telemetry(self.rec.on_telemetry)
        total = len(mission.actions)
        try:
            self._prepare(report)
            index = 0
            for n, action in enumerate(mission.actions, start=1):
                if self.options.progress:
                    self.options.progress(n - 1, total, action.label)
                result = self._do(action, index + 1 if action.measure and action.kind in ("move", "joints") else 0)
                if result is not None:
                    index += 1
                    report.waypoints.append(result)
                    self.rec.mark(self.clock.now(), "waypoint", result.label)
                    if self.options.observer is not None:
                        self.options.observer.waypoint(result)
                    if self.options.on_waypoint is not None:
                        self.options.on_waypoint(report, result)
                    for f in result.faults:
                        if f not in report.faults:
                            report.faults.append(f)
                    if result.status not in REACHED:
                        report.stopped = True
                        report.stop_reason = f"{result.label} (line {result.line}): {result.status}: {result.message}"
                        break
            if self.options.progress:
                self.options.progress(total, total, "done")
        finally:
            unsubscribe()
            report.sim_time_s = self.clock.now() - t0
            report.wall_time_s = time.monotonic() - wall0
        self._finish(report)
        return report

    def _prepare(self, report: DryRunReport) -> None:
        info = self.client.info()
        report.firmware = {"fw_version": info.fw_version_text, "arm_name": info.arm_name, "node_id": info.node_id,
                           "layout_ok": info.layout_ok, "table_hash": info.table_hash}
        st = self.client.status()
        self.dry = bool(st.dry_run)  # firmware dry-run mode: pulses computed, no PWM, nothing moves
        report.dry_run = report.dry_run or self.dry
        if st.state in ("FAULT", "ESTOP"):
            self.client.reset_fault()
        if st.state in ("IDLE", "FAULT", "ESTOP", "BOOT"):
            self.client.arm()
        self.rec.sample(self.clock.now())

    def _send(self, action: Action) -> Any:
        speed = action.options.speed_pct / 100.0
        if action.kind == "move":
            target = [v / 1000.0 for v in action.target_mm]
            pitch = None if action.pitch_deg is None else math.radians(action.pitch_deg)
            return self.client.move_to(target, pitch_rad=pitch, speed=speed,
                                       allow_clamp=action.options.allow_clamp, linear=action.linear)
        if action.kind == "joints":
            return self.client.move_joints([math.radians(v) for v in action.joints_deg], speed=speed)
        return self.client.home(speed=speed)

    def _target_m(self, action: Action) -> np.ndarray | None:
        if action.kind == "move":
            return np.asarray(action.target_mm, dtype=float) / 1000.0
        if action.kind == "joints":
            return self.arm.fk(np.radians(action.joints_deg))
        if action.kind == "home":
            return self.arm.fk(self.arm.home_rad)
        return None

    def _do(self, action: Action, index: int) -> WaypointResult | None:
        if action.kind == "dwell":
            self.advance(action.options.dwell_s)
            return None
        target = self._target_m(action)
        self.rec.target_m = target
        if self.options.observer is not None:
            self.options.observer.action(action, target)
        before = self.client.status()
        self._before_us = self._horn_us(before)
        result = WaypointResult(
            index=index, label=action.label, line=action.line, kind=action.kind, status="reached",
            desired_mm=None if target is None else [round(float(v) * 1000, 4) for v in target],
        )
        result.paper_error_mm = paper_error_mm(tuple(action.target_mm)) if action.target_mm else None
        t_cmd = self.clock.now()
        try:
            ack = self._send(action)
        except ArmNack as nack:
            return self._refused(action, result, nack) if index else self._raise_unmeasured(action, nack)
        st = self._hold(action, result, ack, t_cmd)
        if st is None:  # timeout or fault while moving
            return result if index else self._raise_unmeasured(action, ArmLinkError(result.message))
        result.clamps = st.clamps - before.clamps
        new_faults = [f for f in st.faults if f not in before.faults]  # flags stay latched: report new ones
        if action.options.allow_clamp and (result.clamps or "UNREACHABLE" in new_faults):
            # moved to the firmware's nearest reachable point: the settled error is measured
            # against that point; how far it is from the desired one is reported on its own
            result.status = "clamped"
            result.nearest_mm = [round(v * 1000, 3) for v in st.nearest_m]
            if target is not None and result.desired_mm is not None:
                result.clamp_distance_mm = round(math.dist(result.nearest_mm, result.desired_mm), 4)
                target = np.asarray(st.nearest_m, dtype=float)
        result.faults = new_faults
        if st.state in ("FAULT", "ESTOP"):
            result.status = "fault"
            result.message = f"firmware went to {st.state} while holding ({', '.join(st.faults) or st.last_fault})"
            if not index:
                return self._raise_unmeasured(action, ArmLinkError(result.message))
        if not index:
            return None
        ik_q = self._commanded(self.rec.last_tm, st)  # the firmware's solution, before any trim
        pulses0 = self._pulses_now()
        if self.dry:
            result.status = "planned"
        elif (action.options.trim or self.options.trim) and result.status in ("reached", "clamped"):
            st = self._trim(action, result, pulses0) or st
        self._measure(result, target, st, ik_q, pulses0)
        return result

    def _hold(self, action: Action, result: WaypointResult, ack: Any, t_cmd: float) -> Any | None:
        """Wait for the motion to end and the servos to settle, dwell, and return the status
        (None, with result.status set, if the move timed out or faulted)."""
        planned_s = max(0, ack.result) / 1000.0
        try:
            st = self._wait_motion(planned_s + MOTION_MARGIN_S)
        except ArmTimeoutError as exc:
            result.status, result.message = "timeout", str(exc)
            return None
        if st.state in ("FAULT", "ESTOP"):
            result.status = "fault"
            result.faults = list(st.faults) or [st.last_fault]
            result.message = f"firmware went to {st.state} while moving"
            self._measure(result, None, st)
            return None
        settle = True if self.dry else self._settle(action.options.settle_timeout_s)
        result.settle_time_s = round(self.clock.now() - t_cmd, 4) if settle else None
        if not settle:
            result.message = f"servos still moving after settle_timeout_s = {action.options.settle_timeout_s:g} s"
        k0 = len(self.rec.series["tip_mm"])
        self._tm_mark = len(self.rec.tm_log)
        t_hold = self.clock.now()
        self.advance(action.options.dwell_s)
        self._hold_window = (t_hold, self.clock.now())
        held = np.asarray(self.rec.series["tip_mm"][k0:], dtype=float)
        if len(held) > 1:  # how much the tip still moves while holding (hunting, sag creep)
            result.hold_jitter_mm = round(float(np.max(np.linalg.norm(held - held.mean(axis=0), axis=1))), 6)
        return self.client.status()

    def _held_feedback_rad(self) -> np.ndarray | None:
        """ADC feedback averaged over the telemetry of the last dwell (noise averages out)."""
        if self.probe is not None:
            # simulated: pick by firmware tick time, not by arrival (over a real pty or socket
            # telemetry arrives on the client's receive thread, a little after it was sent)
            t0, t1 = self._hold_window
            samples = []
            for tm in reversed(self.rec.tm_log):
                if tm.time_s < t0 - 1.0:
                    break
                if t0 <= tm.time_s <= t1:
                    samples.append(tm)
        else:
            samples = self.rec.tm_log[self._tm_mark:]
        if not samples:
            return None
        return np.mean([tm.meas_rad for tm in samples], axis=0)

    def _trim(self, action: Action, result: WaypointResult, pulses0: np.ndarray) -> Any | None:
        """Dead-band trim from ADC feedback: the horn rests short of its pulse on the side it
        came from; command the pulse plus that shortfall, so the servo moves past and stops
        (half a band short again) on the pulse itself. One extra small move."""
        fb = self._held_feedback_rad()
        if fb is None:
            return None
        short_us = pulses0 - budget_mod.rad_to_pulses(self.arm, fb)
        step_us = np.where(np.abs(short_us) >= TRIM_MIN_US, np.round(short_us), 0.0)
        result.trim_us = [float(v) for v in step_us]
        if not np.any(step_us):
            return None
        # a joint on its calibrated end cannot be pushed past it: it keeps its pulse
        lo = np.array([j.servo.pulse_min_us for j in self.arm.joints], dtype=float)
        hi = np.array([j.servo.pulse_max_us for j in self.arm.joints], dtype=float)
        trimmed = np.clip(pulses0 + step_us, lo, hi)
        result.trim_us = [float(v) for v in trimmed - pulses0]
        if not np.any(trimmed != pulses0):
            return None
        q = budget_mod.pulses_to_rad(self.arm, trimmed)
        self._before_us = self._horn_us(None)
        t_cmd = self.clock.now()
        try:
            ack = self.client.move_joints(list(q), speed=action.options.speed_pct / 100.0)
        except ArmNack as nack:
            result.message = f"trim refused: {nack}"
            return None
        trim_result = WaypointResult(index=0, label="", line=0, kind="joints", status="reached", desired_mm=None)
        st = self._hold(action, trim_result, ack, t_cmd)
        result.trim_settle_s = trim_result.settle_time_s
        return st

    def _raise_unmeasured(self, action: Action, exc: Exception):
        raise ArmLinkError(f"{action.label} (line {action.line}): {exc}") from exc

    def _refused(self, action: Action, result: WaypointResult, nack: ArmNack) -> WaypointResult:
        st = self.client.status()
        result.status = "unreachable" if nack.error_name == "UNREACHABLE" else "refused"
        result.faults = list(st.faults) or ([nack.error_name] if nack.error_name == "UNREACHABLE" else [])
        result.message = str(nack)
        if nack.error_name == "UNREACHABLE":
            result.nearest_mm = [round(v * 1000, 3) for v in st.nearest_m]
            if result.desired_mm is not None:
                result.message += f"; nearest reachable point {math.dist(result.nearest_mm, result.desired_mm):.2f} mm away"
                exact = _exact_nearest_mm(self.arm, result.desired_mm)
                if exact is not None:
                    result.exact_nearest_mm = exact
                    result.message += f" (exact nearest: {math.dist(exact, result.desired_mm):.2f} mm)"
        self._measure(result, None, st)
        result.error_mm = None  # not reached: no settled error to average
        return result

    def _wait_motion(self, timeout_s: float) -> Any:
        deadline = self.clock.now() + timeout_s
        while True:
            st = self.client.status()
            if st.state != "MOVING" and st.state != "BOOT":
                return st
            if self.clock.now() >= deadline:
                raise ArmTimeoutError(f"still {st.state} after {timeout_s:.1f} s")
            self.advance(POLL_S)

    def _tip_now(self) -> np.ndarray:
        if self.probe is not None:
            return np.asarray(self.probe.tip_m(), dtype=float)
        tm = self.rec.last_tm
        return self.arm.fk(np.asarray(tm.meas_rad)) if tm is not None else np.zeros(3)

    def _settle(self, timeout_s: float) -> bool:  # noqa: C901 - one loop
        """Wait until the tip stays put (plant truth, or feedback on a real device)."""
        deadline = self.clock.now() + timeout_s
        anchor, anchor_t = self._tip_now(), self.clock.now()
        tol = SETTLE_TOL_M if self.probe is not None else FEEDBACK_SETTLE_TOL_M
        while self.clock.now() < deadline:
            self.advance(POLL_S)
            tip = self._tip_now()
            if np.linalg.norm(tip - anchor) > tol:
                anchor, anchor_t = tip, self.clock.now()
            elif self.clock.now() - anchor_t >= SETTLE_WINDOW_S:
                return True
        return False

    def _horn_us(self, st: Any) -> np.ndarray:
        """Where the horns are now, in pulse units: plant truth, else ADC feedback."""
        if self.probe is not None:
            q = self.probe.joints_rad()
        else:
            tm = self.rec.last_tm
            q = np.asarray(tm.meas_rad if tm is not None else st.joints_rad, dtype=float)
        return budget_mod.rad_to_pulses(self.arm, q)

    def _commanded(self, tm: Any, st: Any) -> np.ndarray:
        """The firmware's solved joints: from the MCU in process, else the last telemetry."""
        get = getattr(self.probe, "commanded_rad", None)
        if get is not None:
            q = get()
            if q is not None:
                return np.asarray(q, dtype=float)
        return np.asarray(tm.cmd_rad if tm is not None else st.joints_rad, dtype=float)

    def _pulses_now(self) -> np.ndarray:
        if self.probe is not None:
            get = getattr(self.probe, "firmware_pulses_us", None) if self.dry else None
            return np.asarray(get() if get is not None else self.probe.pulses_us(), dtype=float)
        tm = self.rec.last_tm
        if tm is None:
            return np.zeros(self.arm.dof)
        if self.dry or not any(tm.pulses_us):
            # a device in dry run (or with its outputs off) reports no pulse on its pins: the
            # pulses it would drive are its commanded joints through the servo calibration
            return np.round(budget_mod.rad_to_pulses(self.arm, tm.cmd_rad))
        return np.asarray(tm.pulses_us, dtype=float)

    def _measure(self, result: WaypointResult, target: np.ndarray | None, st: Any,
                 ik_q: np.ndarray | None = None, pulses0: np.ndarray | None = None) -> None:
        arm = self.arm
        tm = self.rec.last_tm
        fb_q = self._held_feedback_rad()
        if fb_q is None:
            fb_q = np.asarray(tm.meas_rad if tm is not None else st.joints_rad, dtype=float)
        fb_tip = arm.fk(fb_q)
        result.feedback_deg = [round(math.degrees(v), 4) for v in fb_q]
        result.reached_feedback_mm = [round(float(v) * 1000, 4) for v in fb_tip]
        cmd_q = self._commanded(tm, st) if ik_q is None else ik_q
        result.commanded_deg = [round(math.degrees(v), 4) for v in cmd_q]
        if self.probe is not None:
            pulses = self._pulses_now()
            plant_q = np.asarray(self.probe.joints_rad(), dtype=float)
            rest_q = np.asarray(self.probe.rest_rad(), dtype=float)
            tip = np.asarray(self.probe.tip_m(), dtype=float)
            result.reached_plant_mm = [round(float(v) * 1000, 4) for v in tip]
            result.plant_deg = [round(math.degrees(v), 4) for v in plant_q]
            sag = getattr(self.probe, "sag_rad", None)
            if sag is not None and sag() is not None:
                result.sag_deg = [round(math.degrees(v), 4) for v in sag()]
        else:
            pulses = self._pulses_now()
            tip = fb_tip
            rest_q = plant_q = fb_q
            result.error_source = "feedback"
        result.pulses_us = [int(p) for p in pulses]
        if target is None:
            return
        pulse_tip = arm.fk(budget_mod.pulses_to_rad(arm, pulses))
        if self.dry:
            # nothing moves: the result is the plan, the tip the pulses would give ideal servos
            tip = rest_tip = pulse_tip
            result.error_source = "pulses (dry run: no PWM)"
        elif self.probe is not None:
            rest_tip = arm.fk(rest_q)
        else:
            rest_tip = fb_tip  # hardware: everything after the pulses shows up as one servo part
        result.error_mm = round(float(np.linalg.norm(tip - target) * 1000), 6)
        result.feedback_error_mm = round(float(np.linalg.norm(fb_tip - target) * 1000), 6)
        if self.probe is not None or tm is not None:
            p0 = pulses if pulses0 is None else pulses0
            b = budget_mod.decompose(
                target, arm.fk(cmd_q), arm.fk(budget_mod.pulses_to_rad(arm, p0)), pulse_tip, rest_tip, tip,
            )
            result.budget = b.as_dict()
            result._budget = b  # type: ignore[attr-defined]  # kept for the summary, not serialised
            result.rounding_error_mm = round(budget_mod.rounding_error_mm(arm, cmd_q, target), 6)
            _, result.snap_error_mm = budget_mod.best_snap_pulses(arm, target, cmd_q)
            result.snap_error_mm = round(result.snap_error_mm, 6)
        if self.options.deadband_us is not None and result.pulses_us and not self.dry:
            result.budget = dict(result.budget or {})
            result.budget["model"] = budget_mod.model_check(
                arm, target, pulses, self._before_us, self.options.deadband_us, tip)

    def _finish(self, report: DryRunReport) -> None:
        budgets = [w._budget for w in report.waypoints if getattr(w, "_budget", None) is not None]
        report.budget_summary = budget_mod.summarise(budgets)
        measured = [w for w in report.waypoints if w.rounding_error_mm is not None and w.budget]
        if measured:
            out = [float(np.linalg.norm(np.asarray(w.budget["parts_vec_mm"]["ik"]) + np.asarray(w.budget["parts_vec_mm"]["quantisation"]))) for w in measured]
            report.snapping = {
                "rounding_mean_mm": float(np.mean([w.rounding_error_mm for w in measured])),
                "output_mean_mm": float(np.mean(out)),
                "best_snap_mean_mm": float(np.mean([w.snap_error_mm for w in measured])),
                # the firmware snaps if its pulses beat plain rounding of its own joints
                "snapping": bool(np.mean(out) < np.mean([w.rounding_error_mm for w in measured]) - 1e-4),
            }
        models = [w.budget["model"] for w in report.waypoints if w.budget and "model" in w.budget]
        if models:
            report.budget_summary["model"] = {
                "deadband_us": self.options.deadband_us,
                "mean_predicted_mm": float(np.mean([m["predicted_error_mm"] for m in models])),
                "mean_measured_mm": float(np.mean([m["measured_error_mm"] for m in models])),
                "mean_unexplained_mm": float(np.mean([m["unexplained_mm"] for m in models])),
                "accounted_pct": 100.0 * float(np.mean([m["predicted_error_mm"] for m in models]))
                / max(1e-12, float(np.mean([m["measured_error_mm"] for m in models]))),
            }
        cycles = self.rec.cycles
        cb: dict = {"tick_overruns": self.rec.overruns}
        if cycles:
            cb.update(max_cycles=max(cycles), mean_cycles=float(np.mean(cycles)), samples=len(cycles))
        get = getattr(self.probe, "cycles", None)
        if get is not None:
            fw = get()
            cb["budget_cycles"] = fw["budget_cycles"]
            cb["max_cycles"] = max(cb.get("max_cycles", 0), fw["max_cycles_fw"])
            cb["tick_overruns"] = max(cb["tick_overruns"], fw["tick_overruns"])
        if cb.get("budget_cycles") and "max_cycles" in cb:
            cb["max_pct"] = 100.0 * cb["max_cycles"] / cb["budget_cycles"]
            if "mean_cycles" in cb:
                cb["mean_pct"] = 100.0 * cb["mean_cycles"] / cb["budget_cycles"]
        report.cycle_budget = cb
        stats = self.client.stats
        report.link = {**stats, "retries": stats.get("retried", 0), "firmware_link_errors": self.rec.fw_link_errors}
        report.series = self.rec.series


def _exact_nearest_mm(arm: Any, desired_mm: list[float]) -> list[float] | None:
    """The truly nearest reachable point (float64 analytic IK, host side), to judge the
    firmware's answer; None when ik_net's engine is not available."""
    try:
        from ik_net.engines import solve
    except ImportError:
        return None
    r = solve(arm, np.asarray([desired_mm], dtype=float) / 1000.0)
    return [round(float(v) * 1000, 3) for v in r.position_m[0]]
