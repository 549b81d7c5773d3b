"""Damped least-squares (Levenberg-Marquardt) Jacobian IK, batched in numpy, inside joint limits.

Each step solves ``dq = J^T (J J^T + lambda^2 I)^-1 e`` for every target at once, with a
per-target damping that halves after an accepted step and grows 4x after a rejected one.

Joint limits: a joint sitting at a limit whose step points outward is *frozen* for that step
(its Jacobian column removed and the step re-solved with the others). Plain clamping does
not work: the clamped joint eats the step, the error stops falling and the solver sticks,
e.g. on targets that need the tip reaching back over the base.

Seeds: first both base-yaw branches towards the target (tip in front of / behind the base)
with the pitch joints mid-range; targets still unsolved get rounds of random seeds inside
the limits (fixed RNG seed, so results are deterministic). The best solution over all seeds
is returned; for an unreachable target that is the nearest point the solver found.

Optional pitch constraint: a 4th residual row ``PITCH_WEIGHT_M * (pitch - tool pitch)``.

The descent is scalar code compiled by numba (ik_net.ik_dls_jit, cached on disk), one row at a
time; so is the first round (both azimuth seeds, the better kept) and, when no restart and no
pitch was needed, the verdict make_result would give. Restarts stay in numpy around it.
"""

from __future__ import annotations

import numpy as np

from ik_net import ik_dls_jit as jit
from ik_net.arm import Arm
from ik_net.ik_result import (
    REACH_TOL_M,
    IKResult,
    as_targets,
    make_result,
    wrap_angle,
)

PITCH_WEIGHT_M = 0.1  # metres of residual per radian of pitch error
MAX_STEP_RAD = 0.5
STOP_ERR_M = 1e-10  # a target is done when its residual norm drops below this
RESTART_ROUNDS = (8, 32)  # random seeds per unsolved target, round by round
_CONSTANTS_CACHE_ARMS = 16
_CONSTANTS: dict[int, tuple[Arm, np.ndarray]] = {}  # id(arm) -> (arm, its kernel constants)
_NO_PITCH = np.empty(0)


def solve(
    arm: Arm,
    targets_m: np.ndarray,
    pitch_rad: np.ndarray | None = None,
    *,
    max_iter: int = 60,
    rounds: tuple[int, ...] = RESTART_ROUNDS,
    seed: int = 0,
) -> IKResult:
    """Solve IK for (N, 3) targets (and optional (N,) tool pitches) with restarts."""
    targets, pitch = lean_targets(targets_m, pitch_rad)
    n = len(targets)
    has_pitch = pitch is not None
    # The azimuth seeds' round (see azimuth_seeds), compiled: a descent from each, the best kept.
    best_q, best_res, tip, error, reachable, inside = jit.solve_serial(
        kernel_constants(arm), targets, pitch if has_pitch else _NO_PITCH, has_pitch, PITCH_WEIGHT_M,
        max_iter, STOP_ERR_M, REACH_TOL_M)
    restarted = False
    for count in rounds:
        todo = np.flatnonzero(best_res > STOP_ERR_M * 10)
        if todo.size == 0:
            break
        if not restarted:  # built only when needed: default_rng costs more than a solve
            rng = np.random.default_rng(seed)
        restarted = True
        idx = np.repeat(todo, count)
        seeds = rng.uniform(arm.lower_rad, arm.upper_rad, size=(idx.size, arm.dof))
        q, res = run(arm, targets[idx], None if pitch is None else pitch[idx], seeds, max_iter)
        best_q, best_res = _keep_best(n, idx, q, res, best_q, best_res)
    if restarted or has_pitch:
        return make_result(arm, "dls", targets, best_q, pitch)
    # The kernel judged as make_result does (its FK is Arm.fk's DH chain, the joints are kept
    # inside the limits, reachable is a tip within REACH_TOL_M), without make_result's ~40
    # numpy calls: most of the time of a one-target call (tests/ik_net/test_ik_dls.py).
    return IKResult("dls", best_q, reachable, inside, tip, error)


def lean_targets(targets_m, pitch_rad) -> tuple[np.ndarray, np.ndarray | None]:
    """as_targets, with a shortcut for what a caller usually passes: a finite float64 (N, 3)
    array and no pitch. C-contiguous, as numba wants it."""
    if (pitch_rad is None and type(targets_m) is np.ndarray and targets_m.dtype == np.float64
            and targets_m.ndim == 2 and targets_m.shape[1] == 3 and np.isfinite(targets_m).all()):
        targets, pitch = targets_m, None
    else:
        targets, pitch = as_targets(targets_m, pitch_rad)
    return (targets if targets.flags.c_contiguous else np.ascontiguousarray(targets)), pitch


def azimuth_seeds(arm: Arm, targets: np.ndarray) -> np.ndarray:
    """Two seeds per target: base yaw pointing at it (or away, tip behind the base), the
    other joints mid-range. Returns (2N, dof): all first branches, then all second."""
    mid = (arm.lower_rad + arm.upper_rad) / 2
    phi = np.arctan2(targets[:, 1], targets[:, 0]) - arm.dh[0, 0]
    seeds = np.tile(mid, (2 * len(targets), 1))
    lo, hi = arm.lower_rad[0], arm.upper_rad[0]
    seeds[:, 0] = into_range(np.concatenate([phi, phi + np.pi]), lo, hi)
    return seeds


def into_range(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The angle equivalent to a (mod 2 pi) nearest to [lo, hi], clipped into it."""
    centre = (lo + hi) / 2
    return np.clip(centre + wrap_angle(np.asarray(a) - centre), lo, hi)


def _keep_best(n, idx, q, res, best_q, best_res):
    """Per target, keep the lowest-residual solution among the new rows and the old best."""
    order = np.lexsort((res, idx))  # by target, then residual
    first = np.ones(order.size, dtype=bool)
    first[1:] = idx[order][1:] != idx[order][:-1]
    rows = order[first]
    tgt = idx[rows]
    better = res[rows] < best_res[tgt]
    best_q = best_q.copy()
    best_res = best_res.copy()
    best_q[tgt[better]] = q[rows[better]]
    best_res[tgt[better]] = res[rows[better]]
    return best_q, best_res


def run(
    arm: Arm,
    targets: np.ndarray,
    pitch: np.ndarray | None,
    q0: np.ndarray,
    max_iter: int = 60,
    freeze_at_limits: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """One DLS descent per row from q0, inside the limits. Returns (q, residual norm).
    The loop is compiled (ik_net.ik_dls_jit); rows are independent.

    ``freeze_at_limits=False`` is plain clamping, kept to show (in the tests) why it sticks.
    """
    targets = np.ascontiguousarray(targets, dtype=float)
    q0 = np.ascontiguousarray(q0, dtype=float)
    has_pitch = pitch is not None
    pitch = np.ascontiguousarray(pitch, dtype=float) if has_pitch else _NO_PITCH
    return jit.run_serial(kernel_constants(arm), targets, pitch, has_pitch, PITCH_WEIGHT_M, q0, max_iter,
                  STOP_ERR_M, freeze_at_limits)


def kernel_constants(arm: Arm) -> np.ndarray:
    """The arm as ik_dls_jit's constant vector, built once per Arm object."""
    hit = _CONSTANTS.get(id(arm))
    if hit is not None and hit[0] is arm:
        return hit[1]
    if arm.dof != jit.DOF:
        raise ValueError(f"{arm.source}: the DLS kernel needs {jit.DOF} joints, arm has {arm.dof}")
    dh = arm.dh
    k = np.zeros(jit.N_CONSTANTS)
    k[jit.DH : jit.DH + 20] = np.column_stack([dh[:, 0], dh[:, 1], dh[:, 2], np.cos(dh[:, 3]), np.sin(dh[:, 3])]).ravel()
    k[jit.LOWER : jit.LOWER + 4], k[jit.UPPER : jit.UPPER + 4] = arm.lower_rad, arm.upper_rad
    k[jit.PITCH_SIGN] = np.sign(np.sin(dh[0, 3])) or 1.0  # as tool_pitch_rad
    k[jit.PITCH_OFFSET] = np.sum(dh[1:, 0])
    k[jit.MAX_STEP] = MAX_STEP_RAD
    k.flags.writeable = False
    if len(_CONSTANTS) >= _CONSTANTS_CACHE_ARMS:
        _CONSTANTS.clear()
    _CONSTANTS[id(arm)] = (arm, k)
    return k
