"""The firmware's inverse kinematics: integer network, integer FK, integer DLS refinement.

    solver = IkSolver(tables_module, arm_module)      # TableMismatchError if arms differ
    sol = solver.solve(x_um, y_um, z_um, pitch_mdeg=None)
    sol.status        0 reached; bit0 UNREACHABLE (joints = nearest point found);
                      bit1 CLAMPED (a joint of the answer sits on a limit, or the target
                      was outside +-TARGET_LIMIT_UM and was saturated)
    sol.joints_mdeg   4 ints, always inside the limits
    sol.reached_um    the integer FK of those joints
    sol.cycles        estimated Cortex-M4 cycles for this solve (ik_net/cost_model.py)

Integers only (no float, no ``/``, no math). The generated C twin (``armctl export --c``)
runs the same algorithm and returns the same bits; ``armik_solve`` mirrors its signature.
Any int input is accepted (huge, negative, the origin): never an exception.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_sim.firmware.ik.kin import ArmGeom, FkParts, arm_geom, fk_parts, project_to_reach
from firmware_sim.firmware.ik.nn import network_mdeg
from firmware_sim.firmware.ik.refine import refine_step, slaved_wrist_mdeg, wrap180_mdeg
from firmware_sim.firmware.ik.seeds import RESEED_STEP_BUDGET, RESEEDS, clamped
from firmware_sim.firmware.ik.spec import (
    REFINE,
    STATUS_CLAMPED,
    STATUS_REACHED,
    STATUS_UNREACHABLE,
    TABLES_FORMAT,
    solve_cycles,
)
from firmware_sim.firmware.intmath import div_round, sat


class TableMismatchError(ValueError):
    """IK tables exported for another arm (or another table format) than the firmware's."""


@dataclass(frozen=True)
class IkSolution:
    status: int
    joints_mdeg: tuple[int, int, int, int]
    reached_um: tuple[int, int, int]
    cycles: int

    @property
    def reached(self) -> bool:
        return not self.status & STATUS_UNREACHABLE


@dataclass
class Pass:
    """One refinement pass: where it ended and what it took."""

    q: list[int]
    p: FkParts
    err2: int  # squared distance to the goal, um^2
    pitch_ok: bool
    steps: int
    solves: int


SNAP_SEARCH_US = 2  # snap_pulses: +-2 us on each pitch joint (125 integer FKs)


class IkSolver:
    def __init__(self, tables, arm) -> None:
        if getattr(tables, "TABLES_FORMAT", None) != TABLES_FORMAT:
            raise TableMismatchError(
                f"IK tables {getattr(tables, '__name__', tables)!r} have format "
                f"{getattr(tables, 'TABLES_FORMAT', None)}, this firmware reads format {TABLES_FORMAT}; "
                "regenerate them with `armctl export`"
            )
        if tables.ARM_HASH != arm.ARM_HASH:
            raise TableMismatchError(
                f"IK tables were exported for arm {tables.ARM_NAME!r} (hash {tables.ARM_HASH}), "
                f"but the firmware is configured for arm {arm.ARM_NAME!r} (hash {arm.ARM_HASH}); "
                "export tables for this arm with `armctl export --arm ...`"
            )
        if tables.LAMBDA2_J < REFINE.lambda2_j_min or tables.LAMBDA2_YAW_UM2 < REFINE.lambda2_yaw_min_um2:
            # the reciprocal shifts (refine.py) need det(A) >= 2^16 and r^2 + lambda^2 >= 2^10
            raise TableMismatchError("IK tables: damping constants below the supported range")
        self.tables = tables
        self.arm = arm
        self.geom: ArmGeom = arm_geom(arm)
        self._sin = tables.SIN_TABLE_Q30
        self._seg_bits = tables.SIN_SEG_BITS

    # -- the API ---------------------------------------------------------------------------
    def fk_um(self, joints_mdeg) -> tuple[int, int, int]:
        """Integer FK (um) of 4 joint angles (mdeg), clamped to the limits first as the
        solver would command them."""
        q = self._clamp_joints(joints_mdeg)
        p = fk_parts(self.geom, q, self._sin, self._seg_bits)
        return (p.x_um, p.y_um, p.z_um)

    def solve(self, x_um: int, y_um: int, z_um: int, pitch_mdeg: int | None = None) -> IkSolution:
        t = self.tables
        g = self.geom
        lim = t.TARGET_LIMIT_UM
        target = (sat(int(x_um), -lim, lim), sat(int(y_um), -lim, lim), sat(int(z_um), -lim, lim))
        saturated = target != (x_um, y_um, z_um)
        goal, projected = project_to_reach(g, target)
        # the head keeps the network inside the limits it was trained for; the configured
        # limits may be narrower
        q = [sat(v, g.lower_mdeg[j], g.upper_mdeg[j]) for j, v in enumerate(network_mdeg(goal, t))]
        c3_target = None
        max_steps = t.MAX_STEPS
        if pitch_mdeg is not None:
            lim_p = REFINE.pitch_limit_mdeg
            c3_target = g.sgn * wrap180_mdeg(sat(int(pitch_mdeg), -lim_p, lim_p))
            q[3] = slaved_wrist_mdeg(g, q, c3_target)
            max_steps = t.MAX_STEPS_PITCH
        reach2 = t.REACH_TOL_UM * t.REACH_TOL_UM
        first = self._refine(q, goal, c3_target, max_steps, max(max_steps, t.MAX_STEPS_SLOW))
        best = first
        steps, solves, reseeds = first.steps, first.solves, 0
        if c3_target is None and not projected:
            # a position target the first pass did not reach: other seeds (seeds.py)
            left = RESEED_STEP_BUDGET
            for make_seed in RESEEDS:
                if best.err2 <= reach2 or left == 0:
                    break
                seed = make_seed(g, first.q)
                if seed is None:
                    continue
                run = self._refine(clamped(g, seed), goal, None, max_steps, min(t.MAX_STEPS_SLOW, left))
                left -= run.steps
                reseeds += 1
                steps += run.steps
                solves += run.solves
                if run.err2 < best.err2:
                    best = run
        q, p, err2, pitch_ok = best.q, best.p, best.err2, best.pitch_ok
        status = STATUS_REACHED
        if projected:
            err2 = _err2(p, target)
        if err2 > reach2 or not pitch_ok:
            status |= STATUS_UNREACHABLE
        if saturated or any(q[j] in (g.lower_mdeg[j], g.upper_mdeg[j]) for j in range(4)):
            status |= STATUS_CLAMPED
        cycles = solve_cycles(t, steps, solves, projected, reseeds)
        return IkSolution(status, (q[0], q[1], q[2], q[3]), (p.x_um, p.y_um, p.z_um), cycles)

    def _refine(
        self, seed: list[int], goal: tuple[int, int, int], c3_target: int | None, max_steps: int, slow: int
    ) -> Pass:
        """The refinement loop from one seed (its joints are not modified): it stops at STOP_UM2,
        after ``max_steps`` steps once within REACH_TOL_UM, after ``slow`` steps in any case,
        and when a step left the joints unchanged (every further step would repeat it)."""
        t, g = self.tables, self.geom
        q = list(seed)
        steps = 0
        solves = 0
        reach2 = t.REACH_TOL_UM * t.REACH_TOL_UM
        before = None
        while True:
            p = fk_parts(g, q, self._sin, self._seg_bits)
            err2 = _err2(p, goal)
            pitch_ok = c3_target is None or wrap180_mdeg(p.c3_mdeg - c3_target) == 0
            if pitch_ok and err2 <= t.STOP_UM2:
                break
            if steps >= slow or (steps >= max_steps and err2 <= reach2) or q == before:
                break
            before = list(q)
            solves += refine_step(g, t, q, p, goal, c3_target)
            steps += 1
        return Pass(q, p, err2, pitch_ok, steps, solves)

    def armik_solve(self, target_um, joints_mdeg_out: list) -> int:
        """Mirror of ``int armik_solve(const int32_t target_um[3], int32_t joints_mdeg[4])``."""
        sol = self.solve(target_um[0], target_um[1], target_um[2])
        for j in range(4):
            joints_mdeg_out[j] = sol.joints_mdeg[j]
        return sol.status

    def snap_pulses(
        self,
        joints_mdeg,
        target_um,
        pulse_at_lower_us,
        pulse_at_upper_us,
        lower_mdeg,
        upper_mdeg,
        search_us: int = SNAP_SEARCH_US,
    ) -> tuple[int, int, int, int]:
        """Integer servo pulses (1 us steps) whose joint angles land the tip closest to the
        target.

        Plain rounding of each joint's pulse leaves up to half a step per joint (about
        0.05 deg, 0.2 mm at the tip); the pitch joints are redundant, so a neighbouring
        pulse on one can cancel another's rounding. The base yaw keeps its rounded pulse
        (no pitch joint moves the tip sideways); the three pitch joints search
        +-``search_us`` around theirs, judged by the integer FK of the angles those pulses
        command (the calibration's linear map, rounded to mdeg). Pulses stay within the
        calibrated range. Deterministic: ties keep the first candidate (rounded first).
        """
        lo_p = [min(pulse_at_lower_us[j], pulse_at_upper_us[j]) for j in range(4)]
        hi_p = [max(pulse_at_lower_us[j], pulse_at_upper_us[j]) for j in range(4)]
        base = []
        for j in range(4):
            q = sat(int(joints_mdeg[j]), lower_mdeg[j], upper_mdeg[j])
            span_us = pulse_at_upper_us[j] - pulse_at_lower_us[j]
            p = pulse_at_lower_us[j] + div_round((q - lower_mdeg[j]) * span_us, upper_mdeg[j] - lower_mdeg[j])
            base.append(sat(p, lo_p[j], hi_p[j]))

        def angle(j: int, p: int) -> int:
            span_us = pulse_at_upper_us[j] - pulse_at_lower_us[j]
            return lower_mdeg[j] + div_round((p - pulse_at_lower_us[j]) * (upper_mdeg[j] - lower_mdeg[j]), span_us)

        tx, ty, tz = (int(v) for v in target_um[:3])
        offsets = [0]
        for d in range(1, search_us + 1):
            offsets += [d, -d]
        best = None
        best_e2 = -1
        a0 = angle(0, base[0])
        for d1 in offsets:
            p1 = base[1] + d1
            if not lo_p[1] <= p1 <= hi_p[1]:
                continue
            a1 = angle(1, p1)
            for d2 in offsets:
                p2 = base[2] + d2
                if not lo_p[2] <= p2 <= hi_p[2]:
                    continue
                a2 = angle(2, p2)
                for d3 in offsets:
                    p3 = base[3] + d3
                    if not lo_p[3] <= p3 <= hi_p[3]:
                        continue
                    x, y, z = self.fk_um((a0, a1, a2, angle(3, p3)))
                    e2 = (x - tx) * (x - tx) + (y - ty) * (y - ty) + (z - tz) * (z - tz)
                    if best is None or e2 < best_e2:
                        best, best_e2 = (base[0], p1, p2, p3), e2
        return best

    def network_mdeg(self, target_um) -> list[int]:
        """The network's answer alone (no refinement), inside the limits by construction."""
        lim = self.tables.TARGET_LIMIT_UM
        return network_mdeg(tuple(sat(int(v), -lim, lim) for v in target_um[:3]), self.tables)

    # -- helpers ---------------------------------------------------------------------------
    def _clamp_joints(self, joints_mdeg) -> list[int]:
        g = self.geom
        return [sat(int(joints_mdeg[j]), g.lower_mdeg[j], g.upper_mdeg[j]) for j in range(4)]


def _err2(p: FkParts, target: tuple[int, int, int]) -> int:
    ex = target[0] - p.x_um
    ey = target[1] - p.y_um
    ez = target[2] - p.z_um
    return ex * ex + ey * ey + ez * ez
