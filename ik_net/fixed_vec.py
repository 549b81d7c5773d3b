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

from firmware_sim.firmware.ik import seeds
from firmware_sim.firmware.ik.kin import ArmGeom, arm_geom
from firmware_sim.firmware.ik.seeds import HALF_TURN_MDEG, TURN_SLACK_MDEG
from firmware_sim.firmware.ik.spec import (
    KIN,
    NETWORK,
    REFINE,
    STATUS_CLAMPED,
    STATUS_UNREACHABLE,
    TANH,
    TRIG,
    solve_cycles,
)
from firmware_sim.firmware.intmath import UINT32_MASK

I64 = np.int64
RAD_TO_MDEG, S_MAX, Y_FRAC, YAW_FRAC = REFINE.rad_to_mdeg, REFINE.s_max, REFINE.y_frac, REFINE.yaw_frac
QUARTER_BAM = TRIG.quarter_bam
TRIG_FRAC = TRIG.q.frac  # sin/cos Q30: link products are um Q30
RECIP_FRAC = REFINE.recip_frac


def round_shift(x: np.ndarray, shift: int) -> np.ndarray:
    """intmath.round_shift."""
    if shift <= 0:
        return x
    return (x + (1 << (shift - 1))) >> shift


def div_trunc(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """intmath.div_trunc: C division, truncating toward zero."""
    q = np.abs(num) // np.abs(den)
    return np.where((num >= 0) == (den >= 0), q, -q)


def bit_length(x: np.ndarray) -> np.ndarray:
    """int.bit_length of non-negative int64 values (float estimate, corrected exactly).

    The conversion to float64 rounds to nearest: it can only carry x up to the next power
    of two (frexp's exponent one too high), never below 2^(bit_length - 1), so one correction
    downwards is exact."""
    b = np.frexp(x.astype(np.float64))[1].astype(I64)
    return b - ((x >> np.maximum(b - 1, 0)) == 0) * (b > 0)


def recip_q30(den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """intmath.recip_q30."""
    s = np.maximum(bit_length(den) - REFINE.recip_bits, 0)
    d = np.maximum(den >> s, 1)
    return (1 << REFINE.recip_frac) // d, s


def isqrt_vec(n: np.ndarray) -> np.ndarray:
    """intmath.isqrt, element-wise (0 <= n < 2^62; bit by bit, as the C twin)."""
    n = n.copy()
    res = np.zeros_like(n)
    bit = np.full_like(n, 1 << 60)
    for _ in range(31):
        high = bit > n
        bit = np.where(high, bit >> 2, bit)
    for _ in range(31):
        live = bit != 0
        take = live & (n >= res + bit)
        n = np.where(take, n - (res + bit), n)
        res = np.where(take, (res >> 1) + bit, np.where(live, res >> 1, res))
        bit = bit >> 2
    return res


def tanh_q12_to_q15_vec(x: np.ndarray, table: np.ndarray, seg_shift: int) -> np.ndarray:
    """nn.tanh_q12_to_q15."""
    lim = TANH.in_max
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
    return round_shift(a * TRIG.mdeg_to_bam_mult, TRIG.mdeg_to_bam_shift) & UINT32_MASK


def sin_bam_q30_vec(bam: np.ndarray, table: np.ndarray, seg_bits: int) -> np.ndarray:
    """trig.sin_bam_q30."""
    quadrant = bam >> TRIG.quarter_bits
    p = bam & (QUARTER_BAM - 1)
    p = np.where(quadrant & 1, QUARTER_BAM - p, p)
    frac_bits = TRIG.q.frac - seg_bits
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
        self.b = [
            np.asarray(tables.B[k], dtype=I64) << np.asarray(tables.B_LSHIFT[k], dtype=I64)
            for k in range(len(sizes) - 1)
        ]
        self.rshift = [np.asarray(tables.ACC_RSHIFT[k], dtype=I64) for k in range(len(sizes) - 1)]
        self.rhalf = [np.where(r > 0, np.left_shift(1, np.maximum(r - 1, 0)), 0) for r in self.rshift]
        self._in_mid = np.asarray(tables.IN_MID_UM, dtype=I64)
        self._in_mult = np.asarray(tables.IN_MULT, dtype=I64)
        self._in_shift = np.asarray(tables.IN_SHIFT, dtype=I64)
        self._in_half = np.left_shift(I64(1), self._in_shift - 1)
        lim = TANH.in_max
        self._bias_half = [
            (b + h + (lim << r)).astype(np.float64) for b, h, r in zip(self.b, self.rhalf, self.rshift, strict=True)
        ]
        self._scale = [np.ldexp(1.0, -r.astype(np.int32)) for r in self.rshift]
        # the per-channel 2^-r folded into the weights and the bias: multiplying by a power of
        # two is exact in float64 (no under- or overflow here), so x @ (w 2^-r) + b 2^-r is
        # bit for bit (x @ w + b) 2^-r, one pass over the (block, width) array fewer
        self._w_scaled = [w * s for w, s in zip(self.w, self._scale, strict=True)]
        self._bias_scaled = [b * s for b, s in zip(self._bias_half, self._scale, strict=True)]
        self.lower = np.asarray(self.g.lower_mdeg, dtype=I64)
        self.upper = np.asarray(self.g.upper_mdeg, dtype=I64)
        # Speed: the kernels are pure functions of a bounded integer input, so tabulate them
        # once over their whole domain (same bits by construction): tanh over every clamped
        # Q12 input, sin/cos over every mdeg angle the FK can form inside the limits.
        # compact dtypes keep the tables in cache (int16 tanh: 128 KiB; int32 sin/cos)
        self._tanh_full = tanh_q12_to_q15_vec(
            np.arange(-lim, lim + 1, dtype=I64), self.tanh, tables.TANH_SEG_SHIFT
        ).astype(np.int16)
        self._tanh_full_f = self._tanh_full.astype(np.float64)
        g = self.g
        lo_c = np.cumsum([g.lower_mdeg[k] + g.off_mdeg[k] for k in range(1, 4)])
        hi_c = np.cumsum([g.upper_mdeg[k] + g.off_mdeg[k] for k in range(1, 4)])
        a_min = int(min(g.lower_mdeg[0] + g.off_mdeg[0], lo_c.min(), 0))
        a_max = int(max(g.upper_mdeg[0] + g.off_mdeg[0], hi_c.max(), 0))
        bam = mdeg_to_bam_vec(np.arange(a_min, a_max + 1, dtype=I64))
        self._ang_off = -a_min
        self._sin_full = sin_bam_q30_vec(bam, self.sin, tables.SIN_SEG_BITS).astype(np.int32)
        self._cos_full = cos_bam_q30_vec(bam, self.sin, tables.SIN_SEG_BITS).astype(np.int32)
        # the yaw's range only, as int64 (no conversion per FK); the pitch angles keep int32
        self._sin_full64 = self._sin_full.astype(I64)
        self._cos_full64 = self._cos_full.astype(I64)

    # -- network (nn.network_mdeg) -----------------------------------------------------------
    def network_mdeg(self, target_um: np.ndarray, block: int = 4096) -> np.ndarray:
        """nn.network_mdeg over (N, 3) targets, in blocks (the (block, width) temporaries
        then stay small enough for the allocator's heap and the cache: 2x faster)."""
        if len(target_um) > block:
            return np.concatenate([self.network_mdeg(target_um[i : i + block], block) for i in range(0, len(target_um), block)])
        t = self.t
        x = ((target_um - self._in_mid) * self._in_mult + self._in_half) >> self._in_shift
        x = np.clip(x, NETWORK.input_q.int_min, NETWORK.input_q.int_max).astype(np.float64)
        for k in range(len(self.w)):
            # exact in float64: integer products and sums < 2^46, power-of-two scaling, floor
            # == (acc + 2^(s-1)) >> s; then sat32 and the tanh clamp in one clip
            # (the table offset is folded into the bias: index = pre + 8.0 in Q12; clipping
            # before the float -> int truncation equals floor-then-clip for integer bounds)
            v = x @ self._w_scaled[k]
            v += self._bias_scaled[k]
            # |v| < 2^47, so the int conversion is exact enough to index; for the integer
            # bounds 0 and 2 * off, truncate-then-clip (np.take) equals floor-then-clip
            x = np.take(self._tanh_full_f, v.astype(np.intp), mode="clip")
        x = x.astype(I64)
        lo = np.asarray(t.OUT_LOWER_MDEG, dtype=I64)
        rng = np.asarray(t.OUT_RANGE_MDEG, dtype=I64)
        return lo + round_shift((x + NETWORK.out_offset) * rng, NETWORK.out_shift)

    # -- FK (kin.fk_parts), struct of arrays ------------------------------------------------
    def fk_cols(self, q0, q1, q2, q3) -> VecFk:
        g, off = self.g, self._ang_off  # joints are inside the limits: angles are in the table
        yaw = q0 + (g.off_mdeg[0] + off)
        cy = self._cos_full64.take(yaw)  # the yaw's sin/cos are used as int64 operands
        sy = self._sin_full64.take(yaw)
        c1 = q1 + (g.off_mdeg[1] + off)
        c2 = c1 + q2 + g.off_mdeg[2]
        c3 = c2 + q3 + g.off_mdeg[3]
        a = [I64(v) for v in g.a_um]  # int64 scalars: int32 table values promote to int64
        cos, sin = self._cos_full, self._sin_full
        ac = (a[0] * cos.take(c1), a[1] * cos.take(c2), a[2] * cos.take(c3))
        as_ = (a[0] * sin.take(c1), a[1] * sin.take(c2), a[2] * sin.take(c3))
        r_q30 = ac[0] + ac[1] + ac[2] + (g.a1_um << TRIG_FRAC)
        h_q30 = as_[0] + as_[1] + as_[2]
        r_q8 = round_shift(r_q30, TRIG_FRAC - KIN.r_frac)
        return VecFk(
            x=round_shift(r_q8 * cy, TRIG_FRAC + KIN.r_frac),
            y=round_shift(r_q8 * sy, TRIG_FRAC + KIN.r_frac),
            z=g.d1_um + g.sgn * round_shift(h_q30, TRIG_FRAC),
            r=round_shift(r_q30, TRIG_FRAC),
            cy=cy,
            sy=sy,
            c3=c3 - off,
            ac=ac,
            as_=as_,
        )

    def fk_um(self, joints_mdeg: np.ndarray) -> np.ndarray:
        q = np.clip(np.asarray(joints_mdeg, dtype=I64).reshape(-1, 4), self.lower, self.upper)
        p = self.fk_cols(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
        return np.stack([p.x, p.y, p.z], axis=1)

    # -- refinement (refine.refine_step) -----------------------------------------------------
    def _planar(self, jr, jh, active, e_r, e_h):
        """refine.planar_step_mdeg; jr, jh: lists of column arrays; active: list of bool
        column arrays, or None when every column is active."""
        t, js = self.t, self.g.jac_shift
        a00 = np.full(len(e_r), t.LAMBDA2_J, dtype=I64)
        a01 = np.zeros(len(e_r), dtype=I64)
        a11 = a00.copy()
        for k in range(len(jr)):
            r_k = jr[k] if active is None else jr[k] * active[k]
            h_k = jh[k] if active is None else jh[k] * active[k]
            a00 += r_k * r_k
            a01 += r_k * h_k
            a11 += h_k * h_k
        inv, sh = recip_q30(a00 * a11 - a01 * a01)
        sh = RECIP_FRAC + sh - Y_FRAC
        y0 = ((a11 * e_r - a01 * e_h) * inv) >> sh
        y1 = ((a00 * e_h - a01 * e_r) * inv) >> sh
        m, half, shift = t.MAX_STEP_MDEG, 1 << (Y_FRAC + js - 1), Y_FRAC + js
        out = []
        for k in range(len(jr)):
            s_k = np.minimum(np.maximum(jr[k] * y0 + jh[k] * y1, -S_MAX), S_MAX)
            d = np.minimum(np.maximum((s_k * RAD_TO_MDEG + half) >> shift, -m), m)
            out.append(d if active is None else d * active[k])
        return out

    def _step(self, q, p: VecFk, tx, ty, tz, c3_target):
        """One step for the columns q = [q0, q1, q2, q3] (updated in place); returns solves."""
        t, g = self.t, self.g
        e_max, max_step = t.E_MAX_UM, t.MAX_STEP_MDEG
        ex, ey, ez = tx - p.x, ty - p.y, tz - p.z
        e_r = np.minimum(np.maximum(round_shift(ex * p.cy + ey * p.sy, TRIG_FRAC), -e_max), e_max)
        e_t = np.minimum(np.maximum(round_shift(ey * p.cy - ex * p.sy, TRIG_FRAC), -e_max), e_max)
        e_h = np.minimum(np.maximum(g.sgn * ez, -e_max), e_max)
        lo, hi = g.lower_mdeg, g.upper_mdeg
        inv, sh = recip_q30(p.r * p.r + t.LAMBDA2_YAW_UM2)
        dt_q20 = (p.r * e_t * inv) >> (RECIP_FRAC + sh - YAW_FRAC)
        d1 = np.minimum(np.maximum(round_shift(dt_q20 * RAD_TO_MDEG, YAW_FRAC), -max_step), max_step)
        q[0] = np.minimum(np.maximum(q[0] + d1, lo[0]), hi[0])
        n = 2 if c3_target is not None else 3
        shift = TRIG_FRAC + g.jac_shift
        half = 1 << (shift - 1)
        s_sum = p.as_[n - 1]
        c_sum = p.ac[n - 1]
        jr, jh = [None] * n, [None] * n
        for k in range(n - 1, -1, -1):  # suffix sums over the links k..n-1
            if k < n - 1:
                s_sum = s_sum + p.as_[k]
                c_sum = c_sum + p.ac[k]
            jr[k] = -((s_sum + half) >> shift)
            jh[k] = (c_sum + half) >> shift
        m = len(e_r)
        dq = self._planar(jr, jh, None, e_r, e_h)
        solves = np.ones(m, dtype=I64)
        # pushed outward at a limit: only rows with a joint on a limit can be
        on_lim = np.flatnonzero(np.logical_or.reduce([(q[k + 1] <= lo[k + 1]) | (q[k + 1] >= hi[k + 1]) for k in range(n)]))
        push_s = [
            ((q[k + 1][on_lim] <= lo[k + 1]) & (dq[k][on_lim] < 0)) | ((q[k + 1][on_lim] >= hi[k + 1]) & (dq[k][on_lim] > 0))
            for k in range(n)
        ]
        pushed_s = np.logical_or.reduce(push_s)
        todo = on_lim[pushed_s]
        if len(todo):  # rare: a joint on a limit pushed outward; freeze it and re-solve those
            act = [~push_s[k][pushed_s] for k in range(n)]
            d_sub = [dq[k][todo] for k in range(n)]
            q_sub = [q[k + 1][todo] for k in range(n)]
            jr_s, jh_s = [c[todo] for c in jr], [c[todo] for c in jh]
            er_s, eh_s = e_r[todo], e_h[todo]
            live = np.arange(len(todo))
            while len(live):
                any_left = np.logical_or.reduce([a[live] for a in act])
                for k in range(n):  # none left: no step at all
                    d_sub[k][live[~any_left]] = 0
                live = live[any_left]
                if not len(live):
                    break
                d = self._planar([c[live] for c in jr_s], [c[live] for c in jh_s], [a[live] for a in act], er_s[live], eh_s[live])
                solves[todo[live]] += 1
                pk = [
                    act[k][live] & (((q_sub[k][live] <= lo[k + 1]) & (d[k] < 0)) | ((q_sub[k][live] >= hi[k + 1]) & (d[k] > 0)))
                    for k in range(n)
                ]
                for k in range(n):
                    d_sub[k][live] = d[k]
                    act[k][live] &= ~pk[k]
                live = live[np.logical_or.reduce(pk)]
            for k in range(n):
                dq[k][todo] = d_sub[k]
        self._stall(jr, jh, todo, act if len(todo) else None, e_r, e_h, dq, solves)
        for k in range(n):
            q[k + 1] = np.minimum(np.maximum(q[k + 1] + dq[k], lo[k + 1]), hi[k + 1])
        if c3_target is not None:
            q[3] = self._slaved_wrist(q[1], q[2], c3_target)
        return solves

    def _stall(self, jr, jh, todo, act, e_r, e_h, dq, solves) -> None:
        """refine.stall_step_mdeg on the rows whose every step rounded to 0 with two or more
        columns active (dq, solves in place). Every column is active but on the rows ``todo``
        (sorted), whose active columns are ``act`` (None when todo is empty)."""
        n = len(jr)
        moved = dq[0] | dq[1] if n > 1 else dq[0].copy()
        for d in dq[2:]:
            moved |= d
        rows = np.flatnonzero(moved == 0)  # few: test those only
        if not len(rows):
            return
        active = [np.ones(len(rows), dtype=bool) for _ in range(n)]
        if act is not None:  # the frozen columns of the stalled rows among todo
            at = np.searchsorted(todo, rows)
            hit = at < len(todo)
            hit[hit] = todo[at[hit]] == rows[hit]
            for k in range(n):
                active[k][hit] = act[k][at[hit]]
        keep = np.sum(active, axis=0) > 1
        rows = rows[keep]
        active = [a[keep] for a in active]
        if not len(rows):
            return
        solves[rows] += 1  # one solve per stalled row, even when its step is zero too
        g = np.stack([np.abs(jr[k][rows] * e_r[rows] + jh[k][rows] * e_h[rows]) * active[k] for k in range(n)])
        best = np.argmax(g, axis=0)  # the first of equal maxima, as refine.py's strict >
        rows, best = rows[g.max(axis=0) > 0], best[g.max(axis=0) > 0]
        if not len(rows):
            return
        only = [best == k for k in range(n)]
        d = self._planar([c[rows] for c in jr], [c[rows] for c in jh], only, e_r[rows], e_h[rows])
        for k in range(n):
            dq[k][rows] = d[k]

    def _slaved_wrist(self, q1, q2, c3_target):
        off = self.g.off_mdeg
        q4 = wrap180_vec(c3_target - q1 - q2 - off[1] - off[2] - off[3])
        return np.minimum(np.maximum(q4, self.g.lower_mdeg[3]), self.g.upper_mdeg[3])

    # -- the solve (solver.IkSolver.solve) ---------------------------------------------------
    def solve(self, targets_um: np.ndarray, pitch_mdeg: np.ndarray | None = None, chunk: int = 16384):
        """(N, 3) int targets (um) -> status (N,), joints (N, 4) mdeg, reached (N, 3) um,
        cycles (N,). Inputs must be integers within int64 range. The refinement runs in
        chunks of ``chunk`` targets (numpy is fastest when its temporaries stay in cache)."""
        return self.solve_detail(targets_um, pitch_mdeg, chunk)[:4]

    def solve_detail(self, targets_um: np.ndarray, pitch_mdeg: np.ndarray | None = None, chunk: int = 16384):
        """As solve, plus the path each solve took: (status, joints, reached, cycles, steps,
        solves, projected, reseeds), for the cost model (steps and solves summed over the
        passes; reseeds: the passes from a second seed).

        Every row's arithmetic is independent of the others, so rows are free to move between
        batches: each chunk runs its first MAX_STEPS steps, and the few rows still unsolved then
        (the slow path, up to MAX_STEPS_SLOW) continue together in one batch, which saves the
        per-iteration overhead of many nearly empty chunks.
        """
        t, g = self.t, self.g
        raw = np.asarray(targets_um, dtype=I64).reshape(-1, 3)
        n = len(raw)
        lim = t.TARGET_LIMIT_UM
        target = np.minimum(np.maximum(raw, -lim), lim)
        saturated = (target != raw).any(axis=1)
        goal, projected = self._project(target)
        qn = np.minimum(np.maximum(self.network_mdeg(goal), self.lower), self.upper)
        c3t = None
        max_steps = t.MAX_STEPS
        if pitch_mdeg is not None:
            pm = np.broadcast_to(np.asarray(pitch_mdeg, dtype=I64), (n,))
            lim_p = REFINE.pitch_limit_mdeg
            c3t = g.sgn * wrap180_vec(np.minimum(np.maximum(pm, -lim_p), lim_p))
            qn[:, 3] = self._slaved_wrist(qn[:, 1], qn[:, 2], c3t)
            max_steps = t.MAX_STEPS_PITCH
        out = self._refine_rows(qn, goal, c3t, max_steps, max(max_steps, t.MAX_STEPS_SLOW), chunk)
        reseeds = np.zeros(n, dtype=I64)
        if c3t is None:
            self._reseed(goal, projected, max_steps, chunk, out, reseeds)
        qo = np.stack(out["q"], axis=1)
        reached = np.stack(out["r"], axis=1)
        err2 = out["err2"]
        if projected.any():
            e = target[projected] - reached[projected]
            err2[projected] = (e * e).sum(axis=1)
        reach2 = t.REACH_TOL_UM * t.REACH_TOL_UM
        status = np.where((err2 > reach2) | ~out["pitch_ok"], STATUS_UNREACHABLE, 0)
        on_limit = ((qo == self.lower) | (qo == self.upper)).any(axis=1)
        status |= np.where(saturated | on_limit, STATUS_CLAMPED, 0)
        steps, solves = out["steps"], out["solves"]
        cycles = solve_cycles(t, steps, solves, projected, reseeds)
        return status.astype(I64), qo, reached, cycles, steps, solves, projected, reseeds

    def _refine_rows(self, qn: np.ndarray, goal: np.ndarray, c3t, max_steps: int, slow, chunk: int) -> dict:
        """The refinement loop from the seeds qn (N, 4) towards goal (N, 3): the end of every
        row's pass (joints, reached point, err2, pitch_ok, steps, solves); ``slow``: the
        pass's step limit (solver.IkSolver._refine), an int or one per row."""
        n = len(qn)
        slow = np.broadcast_to(np.asarray(slow, dtype=I64), (n,))
        out = {
            "q": [np.empty(n, dtype=I64) for _ in range(4)],
            "r": [np.empty(n, dtype=I64) for _ in range(3)],
            "err2": np.empty(n, dtype=I64),
            "pitch_ok": np.ones(n, dtype=bool),
            "steps": np.zeros(n, dtype=I64),
            "solves": np.zeros(n, dtype=I64),
        }
        pause = self.t.MAX_STEPS
        pending = []
        for i in range(0, n, chunk):
            rows = {
                "idx": np.arange(i, min(i + chunk, n)),
                "q": [qn[i : i + chunk, j].copy() for j in range(4)],
                "goal": [goal[i : i + chunk, j].copy() for j in range(3)],
                "c3t": None if c3t is None else c3t[i : i + chunk],
                "solves": np.zeros(min(chunk, n - i), dtype=I64),
                "slow": slow[i : i + chunk],
                "before": None,
            }
            left = self._iterate(rows, 0, pause, max_steps, out)
            if left is not None:
                pending.append(left)
        if pending:
            rows = {
                "idx": np.concatenate([r["idx"] for r in pending]),
                "q": [np.concatenate([r["q"][j] for r in pending]) for j in range(4)],
                "goal": [np.concatenate([r["goal"][j] for r in pending]) for j in range(3)],
                "c3t": None if c3t is None else np.concatenate([r["c3t"] for r in pending]),
                "solves": np.concatenate([r["solves"] for r in pending]),
                "slow": np.concatenate([r["slow"] for r in pending]),
                "before": [np.concatenate([r["before"][j] for r in pending]) for j in range(4)],
            }
            self._iterate(rows, pause, None, max_steps, out)
        return out

    def _reseed(self, goal, projected, max_steps: int, chunk: int, out: dict, reseeds) -> None:
        """solver.IkSolver.solve's second seeds (ik/seeds.py) for the position targets inside
        the reach sphere the first pass did not reach; out and reseeds are updated in place."""
        reach2 = self.t.REACH_TOL_UM * self.t.REACH_TOL_UM
        todo = np.flatnonzero((out["err2"] > reach2) & ~projected)
        if not len(todo):
            return
        first = np.stack(out["q"], axis=1)[todo]
        pos = np.arange(len(todo))  # rows of first still to do
        left = np.full(len(todo), seeds.RESEED_STEP_BUDGET, dtype=I64)  # steps left, per row
        makers = (self._seed_other_branch_wrist, self._seed_released, self._seed_other_branch,
                  self._seed_elbow_mirrored, self._seed_turned)
        for make_seed in makers:
            seed, exists = make_seed(first[pos])
            use = pos[exists]
            rows = todo[use]
            if len(rows):
                seed = np.clip(seed[exists], self.lower, self.upper)
                slow = np.minimum(left[use], self.t.MAX_STEPS_SLOW)
                run = self._refine_rows(seed, goal[rows], None, max_steps, slow, chunk)
                left[use] -= run["steps"]
                reseeds[rows] += 1
                out["steps"][rows] += run["steps"]
                out["solves"][rows] += run["solves"]
                better = run["err2"] < out["err2"][rows]
                won = rows[better]
                for j in range(4):
                    out["q"][j][won] = run["q"][j][better]
                for j in range(3):
                    out["r"][j][won] = run["r"][j][better]
                out["err2"][won] = run["err2"][better]
            pos = pos[(out["err2"][todo[pos]] > reach2) & (left[pos] > 0)]
            if not len(pos):
                return

    # -- second seeds (ik/seeds.py): first pass's (N, 4) joints -> (seed, exists (N,)) -------
    def _turned_yaw(self, yaw):
        """seeds.turned_yaw_mdeg: (yaw, exists)."""
        turned = np.where(yaw > 0, yaw - HALF_TURN_MDEG, yaw + HALF_TURN_MDEG)
        inside = np.minimum(np.maximum(turned, self.g.lower_mdeg[0]), self.g.upper_mdeg[0])
        return inside, np.abs(inside - turned) <= TURN_SLACK_MDEG

    def _mirrored_pitches(self, q):
        off = self.g.off_mdeg
        m = q.copy()
        m[:, 1] = HALF_TURN_MDEG - q[:, 1] - 2 * off[1]
        m[:, 2] = -q[:, 2] - 2 * off[2]
        m[:, 3] = -q[:, 3] - 2 * off[3]
        return m

    def _mirrored_wrist(self, q):
        m = q.copy()
        m[:, 3] = -q[:, 3] - 2 * self.g.off_mdeg[3]
        return m

    def _released_pitches(self, q):
        eighth = (self.upper - self.lower) >> 3
        m = q.copy()
        m[:, 1:3] = np.minimum(np.maximum(q[:, 1:3], (self.lower + eighth)[1:3]), (self.upper - eighth)[1:3])
        return m

    def _other_branch(self, q):
        yaw, exists = self._turned_yaw(q[:, 0])
        m = self._mirrored_pitches(q)
        m[:, 0] = yaw
        return m, exists

    def _seed_other_branch_wrist(self, first):
        m, exists = self._other_branch(first)
        return self._mirrored_wrist(m), exists

    def _seed_released(self, first):
        return self._mirrored_wrist(self._released_pitches(first)), np.ones(len(first), dtype=bool)

    def _seed_other_branch(self, first):
        return self._other_branch(first)

    def _seed_elbow_mirrored(self, first):
        off = self.g.off_mdeg
        m = first.copy()
        m[:, 2] = -first[:, 2] - 2 * off[2]
        m[:, 3] = -first[:, 3] - 2 * off[3]
        return m, np.ones(len(first), dtype=bool)

    def _seed_turned(self, first):
        yaw, exists = self._turned_yaw(first[:, 0])
        m = first.copy()
        m[:, 0] = yaw
        return m, exists

    def _iterate(self, rows: dict, steps: int, pause: int | None, max_steps: int, out: dict) -> dict | None:
        """The solver's loop (solver.IkSolver.solve) for a batch of rows, from ``steps`` on;
        ``max_steps`` is the solve's step budget (MAX_STEPS, or MAX_STEPS_PITCH with a pitch).
        Finished rows go to ``out``; with ``pause``, the rows still going when that step count
        is reached (after its stop test) are returned instead of stepped. Reads nothing but
        its arguments and the solver's constant tables, so solves may run concurrently."""
        t = self.t
        reach2 = t.REACH_TOL_UM * t.REACH_TOL_UM
        idx, q, c3t, solves = rows["idx"], rows["q"], rows["c3t"], rows["solves"]
        slow, before = rows["slow"], rows["before"]
        tx, ty, tz = rows["goal"]
        while True:
            p = self.fk_cols(*q)
            ex, ey, ez = tx - p.x, ty - p.y, tz - p.z
            err2 = ex * ex + ey * ey + ez * ez
            pitch_ok = None if c3t is None else wrap180_vec(p.c3 - c3t) == 0
            stop = err2 <= t.STOP_UM2
            if pitch_ok is not None:
                stop &= pitch_ok
            stop |= steps >= slow
            if steps >= max_steps:
                stop |= err2 <= reach2
            if before is not None:  # the last step left the joints unchanged
                stop |= (q[0] == before[0]) & (q[1] == before[1]) & (q[2] == before[2]) & (q[3] == before[3])
            if stop.any():
                # row numbers once, then integer gathers: a boolean mask is rescanned by
                # every one of the ~25 arrays it selects from
                sel = np.flatnonzero(stop)
                go = np.flatnonzero(~stop)
                stop = sel
                done = idx[stop]
                for j in range(4):
                    out["q"][j][done] = q[j][stop]
                out["r"][0][done], out["r"][1][done], out["r"][2][done] = p.x[stop], p.y[stop], p.z[stop]
                out["err2"][done] = err2[stop]
                if pitch_ok is not None:
                    out["pitch_ok"][done] = pitch_ok[stop]
                out["steps"][done] = steps
                out["solves"][done] = solves[stop]
                if not len(go):
                    return None
                idx = idx[go]
                q = [c[go] for c in q]
                tx, ty, tz, solves, slow = tx[go], ty[go], tz[go], solves[go], slow[go]
                if before is not None:
                    before = [c[go] for c in before]
                if c3t is not None:
                    c3t = c3t[go]
                p = VecFk(  # c3 is read by the stop test only
                    p.x[go], p.y[go], p.z[go], p.r[go], p.cy[go], p.sy[go], None,
                    tuple(c[go] for c in p.ac), tuple(c[go] for c in p.as_),
                )
            if pause is not None and steps >= pause:
                return {"idx": idx, "q": q, "goal": [tx, ty, tz], "c3t": c3t, "solves": solves, "slow": slow,
                        "before": before}
            before = list(q)  # _step replaces the column arrays, so these stay the old joints
            solves = solves + self._step(q, p, tx, ty, tz, c3t)
            steps += 1

    def _project(self, target: np.ndarray):
        """kin.project_to_reach."""
        g = self.g
        v = target - np.array([0, 0, g.d1_um], dtype=I64)
        d2 = (v * v).sum(axis=1)
        r = g.reach_um
        far = d2 > r * r
        if not far.any():
            return target, far
        goal = target.copy()
        d = isqrt_vec(d2[far])[:, None]
        goal[far] = div_trunc(v[far] * r, d) + np.array([0, 0, g.d1_um], dtype=I64)
        return goal, far
