"""Compiled kernel of ik_net.ik_dls.run: one damped-least-squares descent per row, scalar code
compiled by numba, with the same steps, damping, limit freezing and stopping rules as the
numpy loop it replaced (ik_dls's docstring states them).

Per step: the residual (tip error, and the weighted pitch error when a pitch is asked for)
and its Jacobian from one pass along the DH chain; dq = J^T (J J^T + lambda^2 I)^-1 e with
the Jacobian columns of joints at a limit that the step pushes outward removed and the step
re-solved; the step capped at MAX_STEP_RAD; accepted if the residual falls (lambda^2 x 1/4,
floor 1e-12), else rejected (lambda^2 x 16); a row stops below STOP_ERR_M or at lambda^2 1e4.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Compiled once and cached on disk (__pycache__); a division by zero gives inf / nan (which the
# code guards against) instead of Python's check-and-raise on every division.
JIT = {"cache": True, "error_model": "numpy"}

# Layout of the per-arm constant vector (built by ik_dls.kernel_constants).
DH = 0  # DH + 5 j + (0..4): theta offset, d, a, cos alpha, sin alpha of joint j
LOWER = 20
UPPER = 24
PITCH_SIGN = 28  # tool pitch = PITCH_SIGN * (sum of joints 1..3 + their theta offsets)
PITCH_OFFSET = 29  # sum of the pitch joints' theta offsets
MAX_STEP = 30  # ik_dls.MAX_STEP_RAD
N_CONSTANTS = 31
DOF = 4
LIMIT_EPS = 1e-12  # a joint this near a limit counts as at it
PI = math.pi
TWO_PI = 2.0 * math.pi


@njit(**JIT)
def _residual(k, target, pitch, has_pitch, weight, q, err, jac):
    """err (m,) = target - tip [, weight * wrap(pitch - tool pitch)] and jac (m, 4) at q; m is
    3, or 4 with a pitch. Columns z_(i-1) x (tip - o_(i-1)), as Arm.fk_jacobian."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    zs = np.empty((DOF, 3))
    os = np.empty((DOF, 3))
    for j in range(DOF):
        zs[j, 0], zs[j, 1], zs[j, 2] = r02, r12, r22
        os[j, 0], os[j, 1], os[j, 2] = px, py, pz
        base = DH + 5 * j
        th = q[j] + k[base]
        d, a, ca, sa = k[base + 1], k[base + 2], k[base + 3], k[base + 4]
        ct, st = math.cos(th), math.sin(th)
        lx, ly = a * ct, a * st
        px, py, pz = (r00 * lx + r01 * ly + r02 * d + px, r10 * lx + r11 * ly + r12 * d + py,
                      r20 * lx + r21 * ly + r22 * d + pz)
        n00, n10, n20 = r00 * ct + r01 * st, r10 * ct + r11 * st, r20 * ct + r21 * st
        n01 = -r00 * st * ca + r01 * ct * ca + r02 * sa
        n11 = -r10 * st * ca + r11 * ct * ca + r12 * sa
        n21 = -r20 * st * ca + r21 * ct * ca + r22 * sa
        n02 = r00 * st * sa - r01 * ct * sa + r02 * ca
        n12 = r10 * st * sa - r11 * ct * sa + r12 * ca
        n22 = r20 * st * sa - r21 * ct * sa + r22 * ca
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = n00, n01, n02, n10, n11, n12, n20, n21, n22
    err[0], err[1], err[2] = target[0] - px, target[1] - py, target[2] - pz
    for j in range(DOF):
        rx, ry, rz = px - os[j, 0], py - os[j, 1], pz - os[j, 2]
        zx, zy, zz = zs[j, 0], zs[j, 1], zs[j, 2]
        jac[0, j] = zy * rz - zz * ry
        jac[1, j] = zz * rx - zx * rz
        jac[2, j] = zx * ry - zy * rx
    if has_pitch:
        total = k[PITCH_OFFSET]
        for j in range(1, DOF):
            total += q[j]
        diff = pitch - k[PITCH_SIGN] * total
        err[3] = weight * (PI - (PI - diff) % TWO_PI)
        jac[3, 0] = 0.0
        for j in range(1, DOF):
            jac[3, j] = weight * k[PITCH_SIGN]


@njit(**JIT)
def _solve_spd(a, b, m, x):
    """x = a^-1 b for the symmetric positive definite m x m matrix a (Cholesky; a is
    overwritten by its factor)."""
    for i in range(m):
        for j in range(i + 1):
            s = a[i, j]
            for p in range(j):
                s -= a[i, p] * a[j, p]
            if i == j:
                a[i, i] = math.sqrt(max(s, 1e-300))
            else:
                a[i, j] = s / a[j, j]
    for i in range(m):  # forward: L y = b
        s = b[i]
        for p in range(i):
            s -= a[i, p] * x[p]
        x[i] = s / a[i, i]
    for i in range(m - 1, -1, -1):  # back: L^T x = y
        s = x[i]
        for p in range(i + 1, m):
            s -= a[p, i] * x[p]
        x[i] = s / a[i, i]


@njit(**JIT)
def _limited_step(k, jac, err, m, lam2, q, freeze, dq, free, a, y):
    """The DLS step into dq, freezing every joint at a limit that it would push outward."""
    for j in range(DOF):
        free[j] = True
    for _ in range(DOF + 1):  # freezing only grows: at most dof re-solves
        for r in range(m):
            for c in range(r + 1):
                s = 0.0
                for j in range(DOF):
                    if free[j]:
                        s += jac[r, j] * jac[c, j]
                a[r, c] = s
            a[r, r] += lam2
        _solve_spd(a, err, m, y)
        pushed = False
        for j in range(DOF):
            s = 0.0
            if free[j]:
                for r in range(m):
                    s += jac[r, j] * y[r]
            dq[j] = s
        for j in range(DOF):
            at_lo = q[j] <= k[LOWER + j] + LIMIT_EPS
            at_hi = q[j] >= k[UPPER + j] - LIMIT_EPS
            if free[j] and ((at_lo and dq[j] < 0.0) or (at_hi and dq[j] > 0.0)):
                pushed = True
                if freeze:
                    free[j] = False
        if not freeze or not pushed:
            break
    big = 0.0
    for j in range(DOF):
        big = max(big, abs(dq[j]))
    scale = min(1.0, k[MAX_STEP] / max(big, 1e-300))
    for j in range(DOF):
        dq[j] *= scale


@njit(**JIT)
def _norm(err, m):
    s = 0.0
    for i in range(m):
        s += err[i] * err[i]
    return math.sqrt(s)


@njit(**JIT)
def descend(k, target, pitch, has_pitch, weight, q0, max_iter, stop_err, freeze, q):
    """One descent from q0 into q; returns the residual norm."""
    m = 4 if has_pitch else 3
    err, t_err = np.empty(4), np.empty(4)
    jac, t_jac = np.empty((4, DOF)), np.empty((4, DOF))
    trial, dq, free = np.empty(DOF), np.empty(DOF), np.empty(DOF, dtype=np.bool_)
    a, y = np.empty((4, 4)), np.empty(4)
    for j in range(DOF):
        q[j] = min(max(q0[j], k[LOWER + j]), k[UPPER + j])
    _residual(k, target, pitch, has_pitch, weight, q, err, jac)
    res = _norm(err, m)
    if not res > stop_err:
        return res
    lam2 = 1e-4  # lambda^2 in m^2; J entries are ~0.1..0.3 m
    for _ in range(max_iter):
        _limited_step(k, jac, err, m, lam2, q, freeze, dq, free, a, y)
        for j in range(DOF):
            trial[j] = min(max(q[j] + dq[j], k[LOWER + j]), k[UPPER + j])
        _residual(k, target, pitch, has_pitch, weight, trial, t_err, t_jac)
        t_res = _norm(t_err, m)
        if t_res < res:
            q[:], err[:], jac[:, :], res = trial, t_err, t_jac, t_res
            lam2 = max(lam2 * 0.25, 1e-12)
        else:
            lam2 *= 16.0
        # Done, or the damping says no step helps any more (a limit or the workspace
        # boundary: a local minimum of the error inside the limits).
        if not (res > stop_err and lam2 < 1e4):
            break
    return res


@njit(**JIT)
def _run_row(k, targets, pitch, has_pitch, weight, q0, max_iter, stop_err, freeze, row, q, res):
    p = pitch[row] if has_pitch else 0.0
    res[row] = descend(k, targets[row], p, has_pitch, weight, q0[row], max_iter, stop_err, freeze, q[row])


@njit(**JIT)
def run_serial(k, targets, pitch, has_pitch, weight, q0, max_iter, stop_err, freeze):
    """(q (n, 4), residual norms (n,)): descend for every row, one after another."""
    n = targets.shape[0]
    q, res = np.empty((n, DOF)), np.empty(n)
    for row in range(n):
        _run_row(k, targets, pitch, has_pitch, weight, q0, max_iter, stop_err, freeze, row, q, res)
    return q, res


@njit(**JIT)
def _wrap(a):
    """ik_result.wrap_angle: into (-pi, pi]."""
    return PI - (PI - a) % TWO_PI


@njit(**JIT)
def _solve_row(k, targets, pitch, has_pitch, weight, max_iter, stop_err, reach_tol, row, q, res, tip, error, reachable):
    """ik_dls.solve's first round for one target: a descent from each base-yaw seed (towards
    the target, then away), the other joints mid-range; the lower residual kept (the first
    on a tie). Then the tip, its error and whether it is within reach_tol."""
    seed, q_try, err, jac = np.empty(DOF), np.empty(DOF), np.empty(4), np.empty((4, DOF))
    for j in range(DOF):
        seed[j] = 0.5 * (k[LOWER + j] + k[UPPER + j])
    phi = math.atan2(targets[row, 1], targets[row, 0]) - k[DH]
    centre, p = seed[0], (pitch[row] if has_pitch else 0.0)
    res[row] = np.inf
    for branch in range(2):
        seed[0] = min(max(centre + _wrap(phi + branch * PI - centre), k[LOWER]), k[UPPER])
        r = descend(k, targets[row], p, has_pitch, weight, seed, max_iter, stop_err, True, q_try)
        if r < res[row]:
            res[row] = r
            q[row, :] = q_try
    _residual(k, targets[row], p, False, weight, q[row], err, jac)
    for c in range(3):
        tip[row, c] = targets[row, c] - err[c]
    error[row] = _norm(err, 3)
    reachable[row] = error[row] < reach_tol


@njit(**JIT)
def _solve_outputs(n):
    return (np.zeros((n, DOF)), np.empty(n), np.empty((n, 3)), np.empty(n),
            np.empty(n, dtype=np.bool_), np.ones(n, dtype=np.bool_))


@njit(**JIT)
def solve_serial(k, targets, pitch, has_pitch, weight, max_iter, stop_err, reach_tol):
    """(q, residual norms, tips, tip errors, reachable, within limits: all True, the joints
    being clipped into them) of _solve_row for every target, one after another (no parallel
    twin: it would double the first call's compile time, and no figure asks for it)."""
    q, res, tip, error, reachable, inside = _solve_outputs(targets.shape[0])
    for row in range(targets.shape[0]):
        _solve_row(k, targets, pitch, has_pitch, weight, max_iter, stop_err, reach_tol, row, q, res, tip, error, reachable)
    return q, res, tip, error, reachable, inside
