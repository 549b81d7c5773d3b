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

from firmware_sim.firmware.ik.fixed import sat
from firmware_sim.firmware.ik.kin import ArmGeom, FkParts, arm_geom, fk_parts
from firmware_sim.firmware.ik.nn import network_mdeg
from firmware_sim.firmware.ik.refine import refine_step, slaved_wrist_mdeg, wrap180_mdeg

STATUS_REACHED = 0
STATUS_UNREACHABLE = 1  # bit0
STATUS_CLAMPED = 2  # bit1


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


TABLES_FORMAT = 1  # bump with any change of the tables' meaning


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
        if tables.LAMBDA2_J < (1 << 8) or tables.LAMBDA2_YAW_UM2 < (1 << 10):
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
        q = network_mdeg(target, t)
        c3_target = None
        max_steps = t.MAX_STEPS
        if pitch_mdeg is not None:
            c3_target = g.sgn * wrap180_mdeg(sat(int(pitch_mdeg), -(1 << 30), 1 << 30))
            q[3] = slaved_wrist_mdeg(g, q, c3_target)
            max_steps = t.MAX_STEPS_PITCH
        steps = 0
        solves = 0
        reach2 = t.REACH_TOL_UM * t.REACH_TOL_UM
        while True:
            p = fk_parts(g, q, self._sin, self._seg_bits)
            err2 = _err2(p, target)
            pitch_ok = c3_target is None or wrap180_mdeg(p.c3_mdeg - c3_target) == 0
            if pitch_ok and err2 <= t.STOP_UM2:
                break
            if steps >= max_steps and (steps >= t.MAX_STEPS_SLOW or err2 <= reach2):
                break
            solves += refine_step(g, t, q, p, target, c3_target)
            steps += 1
        status = STATUS_REACHED
        if err2 > reach2 or not pitch_ok:
            status |= STATUS_UNREACHABLE
        if saturated or any(q[j] in (g.lower_mdeg[j], g.upper_mdeg[j]) for j in range(4)):
            status |= STATUS_CLAMPED
        cycles = t.CYCLES_BASE + t.CYCLES_NETWORK + (steps + 1) * t.CYCLES_FK + steps * t.CYCLES_STEP + solves * t.CYCLES_SOLVE
        return IkSolution(status, (q[0], q[1], q[2], q[3]), (p.x_um, p.y_um, p.z_um), cycles)

    def armik_solve(self, target_um, joints_mdeg_out: list) -> int:
        """Mirror of ``int armik_solve(const int32_t target_um[3], int32_t joints_mdeg[4])``."""
        sol = self.solve(target_um[0], target_um[1], target_um[2])
        for j in range(4):
            joints_mdeg_out[j] = sol.joints_mdeg[j]
        return sol.status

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
