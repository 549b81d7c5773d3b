"""The firmware IK vectorised over targets: numpy int64, the same bits as the firmware.

Every function mirrors one in firmware_sim/firmware/ik (named in its docstring), operation
for operation, on int64 arrays; a mask replaces each branch. Dense layers use a float64
matrix product, which is exact here: every product and partial sum is an integer below 2^35,
far inside float64's 2^53, so the sum's order does not matter and the result converts back
to int64 without error.

``VecSolver(tables, arm_module).solve(targets_um, pitch_mdeg=None)`` returns the firmware's
(status, joints_mdeg, reached_um, cycles) for N targets at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.firmware.ik.kin import ArmGeom, arm_geom
from firmware_sim.firmware.ik.refine import RAD_TO_MDEG, S_MAX, Y_FRAC
from firmware_sim.firmware.ik.trig import MDEG_TO_BAM_MULT, MDEG_TO_BAM_SHIFT, QUARTER_BAM

I64 = np.int64
UINT32_MASK = 0xFFFFFFFF
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


def round_shift(x: np.ndarray, shift: int) -> np.ndarray:
    """fixed.round_shift."""
    if shift <= 0:
        return x
    return (x + (1 << (shift - 1))) >> shift


def div_trunc(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """fixed.div_trunc: C division, truncating toward zero."""
    q = np.abs(num) // np.abs(den)
    return np.where((num >= 0) == (den >= 0), q, -q)


def tanh_q12_to_q15_vec(x: np.ndarray, table: np.ndarray, seg_shift: int) -> np.ndarray:
    """nn.tanh_q12_to_q15."""
    lim = 8 << 12
    a = np.clip(x, -lim, lim)
    neg = a < 0
    a = np.abs(a)
    idx = a >> seg_shift
    last = len(table) - 1
    top = idx >= last
    idx = np.minimum(idx, last - 1)
    lo = table[idx]
    y = lo + round_shift((table[idx + 1] - lo) * (a & ((1 << seg_shift) - 1)), seg_shift)
    y = np.where(top, table[last], y)
    return np.where(neg, -y, y)


def mdeg_to_bam_vec(a: np.ndarray) -> np.ndarray:
    """trig.mdeg_to_bam."""
    return round_shift(a * MDEG_TO_BAM_MULT, MDEG_TO_BAM_SHIFT) & UINT32_MASK


def sin_bam_q30_vec(bam: np.ndarray, table: np.ndarray, seg_bits: int) -> np.ndarray:
    """trig.sin_bam_q30."""
    quadrant = bam >> 30
    p = bam & (QUARTER_BAM - 1)
    p = np.where(quadrant & 1, QUARTER_BAM - p, p)
    frac_bits = 30 - seg_bits
    idx = p >> frac_bits
    last = len(table) - 1
    top = idx >= last
    idx = np.minimum(idx, last - 1)
    lo = table[idx]
    v = lo + round_shift((table[idx + 1] - lo) * (p & ((1 << frac_bits) - 1)), frac_bits)
    v = np.where(top, table[last], v)
    return np.where(quadrant & 2, -v, v)


def cos_bam_q30_vec(bam: np.ndarray, table: np.ndarray, seg_bits: int) -> np.ndarray:
    return sin_bam_q30_vec((bam + QUARTER_BAM) & UINT32_MASK, table, seg_bits)


def wrap180_vec(a: np.ndarray) -> np.ndarray:
    """refine.wrap180_mdeg."""
    a = a - 360000 * div_trunc(a, np.full_like(a, 360000))
    a = np.where(a > 180000, a - 360000, a)
    return np.where(a <= -180000, a + 360000, a)


@dataclass
class VecFk:
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    r: np.ndarray
    cy: np.ndarray
    sy: np.ndarray
    c3: np.ndarray
    ac: np.ndarray  # (M, 3)
    as_: np.ndarray  # (M, 3)


class VecSolver:
    """firmware_sim.firmware.ik.solver.IkSolver over arrays of targets."""

    def __init__(self, tables, arm) -> None:
        self.t = tables
        self.g: ArmGeom = arm_geom(arm)
        self.sin = np.asarray(tables.SIN_TABLE_Q30, dtype=I64)
        self.tanh = np.asarray(tables.TANH_TABLE_Q15, dtype=I64)
        sizes = tables.LAYER_SIZES
        self.w = [
            np.asarray(tables.W[k], dtype=np.float64).reshape(sizes[k + 1], sizes[k]).T.copy()
            for k in range(len(sizes) - 1)
        ]
        self.b = [np.asarray(tables.B[k], dtype=I64) << tables.B_LSHIFT[k] for k in range(len(sizes) - 1)]
        self.lower = np.asarray(self.g.lower_mdeg, dtype=I64)
        self.upper = np.asarray(self.g.upper_mdeg, dtype=I64)

    # -- network (nn.network_mdeg) -----------------------------------------------------------
    def network_mdeg(self, target_um: np.ndarray) -> np.ndarray:
        t = self.t
        mid = np.asarray(t.IN_MID_UM, dtype=I64)
        x = np.empty(target_um.shape, dtype=I64)
        for i in range(3):
            x[:, i] = round_shift((target_um[:, i] - mid[i]) * t.IN_MULT[i], t.IN_SHIFT[i])
        x = np.clip(x, -32768, 32767)
        for k in range(len(self.w)):
            acc = (x.astype(np.float64) @ self.w[k]).astype(I64) + self.b[k]
            pre = np.clip(round_shift(acc, t.ACC_RSHIFT[k]), INT32_MIN, INT32_MAX)
            x = tanh_q12_to_q15_vec(pre, self.tanh, t.TANH_SEG_SHIFT)
        lo = np.asarray(t.OUT_LOWER_MDEG, dtype=I64)
        rng = np.asarray(t.OUT_RANGE_MDEG, dtype=I64)
        return lo + round_shift((x + 32768) * rng, 16)

    # -- FK (kin.fk_parts) -------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> VecFk:
        g, tab, bits = self.g, self.sin, self.t.SIN_SEG_BITS
        yaw = mdeg_to_bam_vec(q[:, 0] + g.off_mdeg[0])
        cy = cos_bam_q30_vec(yaw, tab, bits)
        sy = sin_bam_q30_vec(yaw, tab, bits)
        c = np.zeros(len(q), dtype=I64)
        ac = np.empty((len(q), 3), dtype=I64)
        as_ = np.empty((len(q), 3), dtype=I64)
        for k in range(3):
            c = c + q[:, k + 1] + g.off_mdeg[k + 1]
            bam = mdeg_to_bam_vec(c)
            ac[:, k] = g.a_um[k] * cos_bam_q30_vec(bam, tab, bits)
            as_[:, k] = g.a_um[k] * sin_bam_q30_vec(bam, tab, bits)
        r_q30 = (g.a1_um << 30) + ac[:, 0] + ac[:, 1] + ac[:, 2]
        h_q30 = as_[:, 0] + as_[:, 1] + as_[:, 2]
        r_q8 = round_shift(r_q30, 22)
        return VecFk(
            x=round_shift(r_q8 * cy, 38),
            y=round_shift(r_q8 * sy, 38),
            z=g.d1_um + g.sgn * round_shift(h_q30, 30),
            r=round_shift(r_q30, 30),
            cy=cy,
            sy=sy,
            c3=c,
            ac=ac,
            as_=as_,
        )

    def fk_um(self, joints_mdeg: np.ndarray) -> np.ndarray:
        q = np.clip(np.asarray(joints_mdeg, dtype=I64).reshape(-1, 4), self.lower, self.upper)
        p = self.fk(q)
        return np.stack([p.x, p.y, p.z], axis=1)

    # -- refinement (refine.refine_step) -----------------------------------------------------
    def _planar(self, jr, jh, active, e_r, e_h):
        t, js = self.t, self.g.jac_shift
        jra, jha = jr * active, jh * active
        a00 = t.LAMBDA2_J + (jra * jra).sum(axis=1)
        a01 = (jra * jha).sum(axis=1)
        a11 = t.LAMBDA2_J + (jha * jha).sum(axis=1)
        det = a00 * a11 - a01 * a01
        den = np.maximum(det >> Y_FRAC, 1)
        y0 = div_trunc(a11 * e_r - a01 * e_h, den)
        y1 = div_trunc(a00 * e_h - a01 * e_r, den)
        s = np.clip(jr * y0[:, None] + jh * y1[:, None], -S_MAX, S_MAX)
        dq = np.clip(round_shift(s * RAD_TO_MDEG, Y_FRAC + js), -t.MAX_STEP_MDEG, t.MAX_STEP_MDEG)
        return np.where(active, dq, 0)

    def _step(self, q, p: VecFk, target, c3_target):
        t, g = self.t, self.g
        e_max, max_step = t.E_MAX_UM, t.MAX_STEP_MDEG
        ex, ey, ez = target[:, 0] - p.x, target[:, 1] - p.y, target[:, 2] - p.z
        e_r = np.clip(round_shift(ex * p.cy + ey * p.sy, 30), -e_max, e_max)
        e_t = np.clip(round_shift(ey * p.cy - ex * p.sy, 30), -e_max, e_max)
        e_h = np.clip(g.sgn * ez, -e_max, e_max)
        lo, hi = self.lower, self.upper
        num = p.r * e_t * RAD_TO_MDEG
        den = p.r * p.r + t.LAMBDA2_YAW_UM2
        d1 = np.clip(div_trunc(num, den), -max_step, max_step)
        q[:, 0] = np.clip(q[:, 0] + d1, lo[0], hi[0])
        n = 2 if c3_target is not None else 3
        shift = 30 + g.jac_shift
        suf_s = np.cumsum(p.as_[:, n - 1 :: -1], axis=1)[:, ::-1]  # sum_{j>=k, j<n}
        suf_c = np.cumsum(p.ac[:, n - 1 :: -1], axis=1)[:, ::-1]
        jr = -round_shift(suf_s, shift)
        jh = round_shift(suf_c, shift)
        active = np.ones((len(q), n), dtype=bool)
        solves = np.zeros(len(q), dtype=I64)
        dq = np.zeros((len(q), n), dtype=I64)
        todo = np.arange(len(q))
        qj = q[:, 1 : n + 1]
        while len(todo):
            d = self._planar(jr[todo], jh[todo], active[todo], e_r[todo], e_h[todo])
            solves[todo] += 1
            qt = qj[todo]
            push = active[todo] & (((qt <= lo[1 : n + 1]) & (d < 0)) | ((qt >= hi[1 : n + 1]) & (d > 0)))
            pushed = push.any(axis=1)
            dq[todo] = d
            act = active[todo] & ~push
            active[todo] = act
            none_left = pushed & ~act.any(axis=1)
            dq[todo[none_left]] = 0
            todo = todo[pushed & ~none_left]
        q[:, 1 : n + 1] = np.clip(qj + dq, lo[1 : n + 1], hi[1 : n + 1])
        if c3_target is not None:
            q[:, 3] = self._slaved_wrist(q, c3_target)
        return solves

    def _slaved_wrist(self, q, c3_target):
        off = self.g.off_mdeg
        q4 = wrap180_vec(c3_target - q[:, 1] - q[:, 2] - off[1] - off[2] - off[3])
        return np.clip(q4, self.lower[3], self.upper[3])

    # -- the solve (solver.IkSolver.solve) ---------------------------------------------------
    def solve(self, targets_um: np.ndarray, pitch_mdeg: np.ndarray | None = None):
        """(N, 3) int targets (um) -> status (N,), joints (N, 4) mdeg, reached (N, 3) um,
        cycles (N,). Inputs must already be integers (int64 range)."""
        t, g = self.t, self.g
        raw = np.asarray(targets_um, dtype=I64).reshape(-1, 3)
        lim = t.TARGET_LIMIT_UM
        target = np.clip(raw, -lim, lim)
        saturated = (target != raw).any(axis=1)
        n = len(target)
        q = self.network_mdeg(target)
        c3t = None
        max_steps = t.MAX_STEPS
        if pitch_mdeg is not None:
            pm = np.broadcast_to(np.asarray(pitch_mdeg, dtype=I64), (n,))
            c3t = g.sgn * wrap180_vec(np.clip(pm, -(1 << 30), 1 << 30))
            q[:, 3] = self._slaved_wrist(q, c3t)
            max_steps = t.MAX_STEPS_PITCH
        reach2 = t.REACH_TOL_UM * t.REACH_TOL_UM
        reached = np.empty((n, 3), dtype=I64)
        err2_out = np.empty(n, dtype=I64)
        pitch_ok_out = np.ones(n, dtype=bool)
        steps_out = np.zeros(n, dtype=I64)
        solves = np.zeros(n, dtype=I64)
        live = np.arange(n)
        steps = 0
        while len(live):
            ql = q[live]
            p = self.fk(ql)
            tl = target[live]
            ex, ey, ez = tl[:, 0] - p.x, tl[:, 1] - p.y, tl[:, 2] - p.z
            err2 = ex * ex + ey * ey + ez * ez
            if c3t is not None:
                pitch_ok = wrap180_vec(p.c3 - c3t[live]) == 0
            else:
                pitch_ok = np.ones(len(live), dtype=bool)
            stop = pitch_ok & (err2 <= t.STOP_UM2)
            if steps >= max_steps:
                stop |= (steps >= t.MAX_STEPS_SLOW) | (err2 <= reach2)
            done = live[stop]
            reached[done] = np.stack([p.x[stop], p.y[stop], p.z[stop]], axis=1)
            err2_out[done] = err2[stop]
            pitch_ok_out[done] = pitch_ok[stop]
            steps_out[done] = steps
            go = ~stop
            live = live[go]
            if not len(live):
                break
            sub = VecFk(*(getattr(p, f)[go] for f in ("x", "y", "z", "r", "cy", "sy", "c3", "ac", "as_")))
            qg = ql[go]
            solves[live] += self._step(qg, sub, tl[go], None if c3t is None else c3t[live])
            q[live] = qg
            steps += 1
        status = np.where((err2_out > reach2) | ~pitch_ok_out, 1, 0)
        on_limit = ((q == self.lower) | (q == self.upper)).any(axis=1)
        status |= np.where(saturated | on_limit, 2, 0)
        cycles = (
            t.CYCLES_BASE + t.CYCLES_NETWORK + (steps_out + 1) * t.CYCLES_FK
            + steps_out * t.CYCLES_STEP + solves * t.CYCLES_SOLVE
        )
        return status.astype(I64), q, reached, cycles
