"""Integer damped-least-squares refinement on the 3 x 4 position Jacobian.

In the frame turned by the base yaw (radial r, tangential t, height h) the position Jacobian
of a yaw + planar arm is block diagonal: the yaw moves only t (by r per radian), the pitch
joints only r and h. Damped least squares, dq = J^T (J J^T + lambda^2 I)^-1 e, is invariant
under that rotation, so the 3 x 4 solve splits exactly into a scalar (yaw) and a 2 x 2 system
(r, h) over the active pitch columns: the same step, far fewer operations.

With a tool pitch target, joint 4 is slaved (q4 = pitch - q2 - q3 - offsets) and the
2 x 2 system runs over joints 2 and 3 with the wrist point's Jacobian (the last link's
direction held fixed): the 4 x 4 system (position + pitch) reduced the same way.

Limits: a pitch joint on a limit whose step points outward is frozen (its column removed)
and the step re-solved with the others; every joint is clamped after the step.

Scales (int64 everywhere, ranges checked by the tests):
    e (um), clamped to +-E_MAX_UM                             |e| <= 2^15
    J (2^js um/rad), |J| < 2^14; A = J J^T + LAMBDA2_J I      A < 2^30
    det(A) in [LAMBDA2_J^2, 2^61) (>= 2^16);  (inv, s) = recip_q30(det)   one SDIV, no 64-bit divide
    w = adj(A) e < 2^46;  y = w * inv >> (30 + s - Y_FRAC) = 2^Y_FRAC A^-1 e   (w * inv < 2^62)
    s_k = sum J y (sat 2^40);  dq_mdeg = s_k * RAD_TO_MDEG >> (Y_FRAC + js)
    yaw: dt_q20 = (r e_t) * inv >> (30 + s - 20) with (inv, s) = recip_q30(r^2 + lambda^2)

The reciprocal keeps 15 significant bits of the divisor: the step is then exact to about
1e-4, which only slows convergence by that factor; the point converged to is set by the
integer FK of the residual, not by the step's precision.
"""

from __future__ import annotations

from firmware_sim.firmware.ik.kin import TRIG_FRAC, ArmGeom, FkParts
from firmware_sim.firmware.ik.spec import REFINE
from firmware_sim.firmware.intmath import div_trunc, recip_q30, round_shift, sat

RAD_TO_MDEG = REFINE.rad_to_mdeg  # 180000 / pi = 57295.78: a 4e-6 relative step error
Y_FRAC = REFINE.y_frac
YAW_FRAC = REFINE.yaw_frac  # yaw step in rad Q20 before the conversion to mdeg
S_MAX = REFINE.s_max
RECIP_FRAC = REFINE.recip_frac  # recip_q30's inv = 2^30 / d


def wrap180_mdeg(a: int) -> int:
    """Wrap an angle in mdeg (|a| < 2^31) to (-180000, 180000]."""
    a = a - 360000 * div_trunc(a, 360000)
    if a > 180000:
        a -= 360000
    elif a <= -180000:
        a += 360000
    return a


def yaw_step_mdeg(p: FkParts, e_t: int, lambda2_um2: int, max_step: int) -> int:
    """Damped Newton step of the base yaw: r e_t / (r^2 + lambda^2), in mdeg."""
    inv, s = recip_q30(p.r_um * p.r_um + lambda2_um2)
    dt_q20 = (p.r_um * e_t * inv) >> (RECIP_FRAC + s - YAW_FRAC)
    return sat(round_shift(dt_q20 * RAD_TO_MDEG, YAW_FRAC), -max_step, max_step)


def planar_step_mdeg(
    jr: list[int], jh: list[int], active: list[bool], e_r: int, e_h: int, lambda2: int, js: int, max_step: int
) -> list[int]:
    """One 2 x 2 damped least-squares solve over the active columns; dq in mdeg."""
    a00 = lambda2
    a01 = 0
    a11 = lambda2
    for k in range(len(jr)):
        if active[k]:
            a00 += jr[k] * jr[k]
            a01 += jr[k] * jh[k]
            a11 += jh[k] * jh[k]
    inv, s = recip_q30(a00 * a11 - a01 * a01)
    y0 = ((a11 * e_r - a01 * e_h) * inv) >> (RECIP_FRAC + s - Y_FRAC)
    y1 = ((a00 * e_h - a01 * e_r) * inv) >> (RECIP_FRAC + s - Y_FRAC)
    dq = []
    for k in range(len(jr)):
        if active[k]:
            s = sat(jr[k] * y0 + jh[k] * y1, -S_MAX, S_MAX)
            dq.append(sat(round_shift(s * RAD_TO_MDEG, Y_FRAC + js), -max_step, max_step))
        else:
            dq.append(0)
    return dq


def stall_step_mdeg(
    jr: list[int], jh: list[int], active: list[bool], e_r: int, e_h: int, lambda2: int, js: int, max_step: int
) -> list[int]:
    """The step when every active joint's step rounded to 0 mdeg: the same solve on one column.

    The minimum-norm step shares a small error among the redundant joints, each share under
    half a millidegree, so the joints stop a few um short (10-11 um seen: just over
    REACH_TOL_UM, typically with a joint pinned at a limit, which leaves fewer joints to share
    the correction). One column (the active joint whose column has the largest |J_k . e|;
    ties: the first) takes the whole correction in its direction, a step that survives
    the rounding. Returns all zeros when that step rounds to zero too (nothing left to do).
    """
    best = -1
    best_g = 0
    for k in range(len(jr)):
        if active[k]:
            g = jr[k] * e_r + jh[k] * e_h
            if g < 0:
                g = -g
            if g > best_g:
                best, best_g = k, g
    only = [k == best for k in range(len(jr))]
    if best < 0:
        return [0] * len(jr)
    return planar_step_mdeg(jr, jh, only, e_r, e_h, lambda2, js, max_step)


def refine_step(g: ArmGeom, t, q: list[int], p: FkParts, target: tuple[int, int, int], c3_target: int | None) -> int:
    """Move q (in place) by one DLS step towards target; returns the number of 2x2 solves."""
    e_max = t.E_MAX_UM
    ex = target[0] - p.x_um
    ey = target[1] - p.y_um
    ez = target[2] - p.z_um
    e_r = sat(round_shift(ex * p.cos_yaw_q30 + ey * p.sin_yaw_q30, TRIG_FRAC), -e_max, e_max)
    e_t = sat(round_shift(ey * p.cos_yaw_q30 - ex * p.sin_yaw_q30, TRIG_FRAC), -e_max, e_max)
    e_h = sat(g.sgn * ez, -e_max, e_max)
    lo, hi = g.lower_mdeg, g.upper_mdeg
    max_step = t.MAX_STEP_MDEG

    d1 = yaw_step_mdeg(p, e_t, t.LAMBDA2_YAW_UM2, max_step)
    q[0] = sat(q[0] + d1, lo[0], hi[0])

    # Jacobian columns of the pitch joints in the (r, h) plane: suffix sums of the links.
    n = 2 if c3_target is not None else 3
    shift = TRIG_FRAC + g.jac_shift
    jr = []
    jh = []
    for k in range(n):
        s_sum = 0
        c_sum = 0
        for j in range(k, n):
            s_sum += p.as_q30[j]
            c_sum += p.ac_q30[j]
        jr.append(-round_shift(s_sum, shift))
        jh.append(round_shift(c_sum, shift))
    active = [True] * n
    solves = 0
    while True:
        dq = planar_step_mdeg(jr, jh, active, e_r, e_h, t.LAMBDA2_J, g.jac_shift, max_step)
        solves += 1
        pushed = False
        for k in range(n):
            if active[k] and ((q[k + 1] <= lo[k + 1] and dq[k] < 0) or (q[k + 1] >= hi[k + 1] and dq[k] > 0)):
                active[k] = False
                pushed = True
        if not pushed:
            break
        if not any(active):
            dq = [0] * n
            break
    if not any(dq) and sum(active) > 1:  # on one column the stall step is this very solve
        dq = stall_step_mdeg(jr, jh, active, e_r, e_h, t.LAMBDA2_J, g.jac_shift, max_step)
        solves += 1
    for k in range(n):
        q[k + 1] = sat(q[k + 1] + dq[k], lo[k + 1], hi[k + 1])
    if c3_target is not None:
        q[3] = slaved_wrist_mdeg(g, q, c3_target)
    return solves


def slaved_wrist_mdeg(g: ArmGeom, q: list[int], c3_target: int) -> int:
    """Joint 4 that gives the last link the cumulative angle c3_target, clamped to its limits."""
    off = g.off_mdeg
    q4 = wrap180_mdeg(c3_target - q[1] - q[2] - off[1] - off[2] - off[3])
    return sat(q4, g.lower_mdeg[3], g.upper_mdeg[3])
