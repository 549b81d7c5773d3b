"""Analytic geometric IK for a yaw + 3-pitch arm (the paper's structure), compiled with numba.

Geometry (standard DH, all angles below are DH angles theta = joint value + theta offset):
joint 1 turns the arm's vertical plane (alpha1 = +-90 deg, base height d1, radial offset a1);
joints 2..4 are parallel pitch joints with links L2, L3, L4 in that plane. For a tool pitch
gamma = theta2 + theta3 + theta4:

    theta1 = atan2(y, x)            (or + pi: the tip reaching back over the base)
    wrist  = (r, z) - L4 (cos gamma, sin gamma)
    theta3 = +-acos((|wrist|^2 - L2^2 - L3^2) / (2 L2 L3))      (two elbow branches)
    theta2 = atan2(wrist) - atan2(L3 sin theta3, L2 + L3 cos theta3)
    theta4 = gamma - theta2 - theta3

With a pitch given, the 4 (yaw branch x elbow branch) candidates are evaluated and the best
inside the limits wins. Position only, the pitch is searched, of a score that is the largest
limit violation over the joints (negative inside: minus the smallest margin); minimising it
picks, among all in-limit solutions, the one farthest from every limit. The search (a coarse
scan, then Newton on the crossing of the two active margins, to machine precision) is in
ik_net.ik_analytic_jit, as scalar code numba compiles once (cached on disk). Branches whose
closed-form lower bound on the score cannot beat the best branch found (the base yaw turned
away from the target, an elbow sign the elbow's limits exclude) are not searched; ties still
go to the first branch.

Targets with no in-limit solution get their nearest reachable configuration: the best
candidate plus the nearest points of a coarse joint-space grid, each polished by the
limit-aware DLS (ik_net.ik_dls), the closest kept; ``reachable`` is then False.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ik_net import ik_analytic_jit as jit
from ik_net import ik_dls
from ik_net.arm import Arm
from ik_net.ik_result import REACH_TOL_M, IKResult, as_targets, make_result, wrap_angle

GEOMETRY_CACHE_ARMS = 16
PARALLEL_MIN_TARGETS = 256  # below this, starting numba's threads costs more than they save
_NO_PITCH = np.empty(0)
NEAREST_GRID = 9  # joint-space grid per joint for nearest-point seeds (9^4 = 6561 configs)
NEAREST_SEEDS = 6


class AnalyticIKError(ValueError):
    """The arm's structure is not one this closed form solves."""


_GEOMETRY: dict[int, tuple[Arm, Geometry]] = {}  # id(arm) -> (arm, its geometry)


@dataclass(frozen=True)
class Geometry:
    offsets: np.ndarray  # (4,) DH theta offsets
    lo: np.ndarray  # (4,) limits in DH-angle space (joint limits + offsets)
    hi: np.ndarray
    d1: float
    a1: float
    up: float  # +1 if alpha1 = +90 deg, -1 if -90 deg
    links: tuple[float, float, float]  # L2, L3, L4
    mid: np.ndarray  # (4,) middle of each joint's range, DH-angle space
    half: np.ndarray  # (4,) half of each range
    kernel: np.ndarray  # the same facts as ik_analytic_jit's constant vector

    @classmethod
    def of(cls, arm: Arm) -> Geometry:
        """The arm's geometry, built once per Arm object (a per-call rebuild cost ~30 us)."""
        hit = _GEOMETRY.get(id(arm))
        if hit is not None and hit[0] is arm:
            return hit[1]
        geo = cls._build(arm)
        if len(_GEOMETRY) >= GEOMETRY_CACHE_ARMS:  # bounded: a long session may load many arms
            _GEOMETRY.clear()
        _GEOMETRY[id(arm)] = (arm, geo)
        return geo

    @classmethod
    def _build(cls, arm: Arm) -> Geometry:
        dh = arm.dh
        if arm.dof != 4:
            raise AnalyticIKError(f"{arm.source}: analytic IK needs 4 joints, arm has {arm.dof}")
        if abs(np.cos(dh[0, 3])) > 1e-9:
            raise AnalyticIKError(f"{arm.source}: analytic IK needs joint[0].alpha_deg = +-90")
        if np.any(np.abs(np.sin(dh[1:, 3])) > 1e-9) or np.any(np.cos(dh[1:, 3]) < 0):
            raise AnalyticIKError(f"{arm.source}: analytic IK needs alpha_deg = 0 on joints 1..3")
        if np.any(np.abs(dh[1:, 1]) > 1e-12):
            raise AnalyticIKError(f"{arm.source}: analytic IK needs d_m = 0 on joints 1..3")
        l2, l3, l4 = (float(v) for v in dh[1:, 2])
        if l2 <= 0 or l3 <= 0:
            raise AnalyticIKError(f"{arm.source}: analytic IK needs a_m > 0 on joints 1 and 2")
        lo, hi = arm.lower_rad + dh[:, 0], arm.upper_rad + dh[:, 0]
        mid, half = (arm.lower_rad + arm.upper_rad) / 2 + dh[:, 0], (arm.upper_rad - arm.lower_rad) / 2
        up = float(np.sign(np.sin(dh[0, 3])))
        k = np.zeros(jit.N_CONSTANTS)
        k[[jit.L2, jit.L3, jit.L4]] = l2, l3, l4
        k[[jit.D1, jit.A1, jit.UP, jit.YAW_LO, jit.YAW_HI]] = dh[0, 1], dh[0, 2], up, lo[0], hi[0]
        k[jit.MID : jit.MID + 4], k[jit.HALF : jit.HALF + 4] = mid, half
        k[[jit.G_LO, jit.G_HI, jit.SCALE]] = np.sum(lo[1:]), np.sum(hi[1:]), 1.0 / (l2 + l3)
        k[[jit.BOUND_ELBOW_UP, jit.BOUND_ELBOW_DOWN]] = _elbow_bound(mid[2], half[2], 1.0), _elbow_bound(mid[2], half[2], -1.0)
        k[jit.OFFSET : jit.OFFSET + 4] = dh[:, 0]
        k[jit.LOWER : jit.LOWER + 4], k[jit.UPPER : jit.UPPER + 4] = arm.lower_rad, arm.upper_rad
        k[jit.REACH_TOL] = REACH_TOL_M
        k[[jit.LINK_SQ_SUM, jit.INV_2_L2_L3]] = l2 * l2 + l3 * l3, 1.0 / (2.0 * l2 * l3)
        # a hair wide, so rounding never skips the exact |wrist| test the kernel makes inside
        k[[jit.REACH_OUTER_SQ, jit.REACH_INNER_SQ]] = (l2 + l3) ** 2 * (1 - 1e-12), (l2 - l3) ** 2 * (1 + 1e-12)
        k[jit.DH : jit.DH + 20] = np.column_stack([dh[:, 0], dh[:, 1], dh[:, 2], np.cos(dh[:, 3]), np.sin(dh[:, 3])]).ravel()
        k.flags.writeable = False
        return cls(offsets=dh[:, 0].copy(), lo=lo, hi=hi, d1=float(dh[0, 1]), a1=float(dh[0, 2]), up=up,
                   links=(l2, l3, l4), mid=mid, half=half, kernel=k)


def _elbow_bound(mid3: float, half3: float, elbow: float) -> float:
    """A lower bound of an elbow branch's score over every pitch: the elbow's violation when
    its sign (acos >= 0 or <= 0) keeps it from the middle of its range."""
    centre = np.pi / 2 if elbow > 0 else -np.pi / 2
    gap = max(abs(float(wrap_angle(mid3 - centre))) - np.pi / 2, 0.0)
    return gap - half3


def solve(arm: Arm, targets_m: np.ndarray, pitch_rad: np.ndarray | None = None) -> IKResult:
    """IK for (N, 3) targets; with (N,) tool pitches if given, else the pitch is searched."""
    geo = Geometry.of(arm)
    targets, pitch = _inputs(targets_m, pitch_rad)
    kernel = jit.solve_parallel if len(targets) >= PARALLEL_MIN_TARGETS else jit.solve_serial
    has_pitch = pitch is not None
    q, tip, error, reachable, inside, unreachable = kernel(geo.kernel, targets, pitch if has_pitch else _NO_PITCH, has_pitch)
    if unreachable < 0:
        raise ValueError("targets must be finite (no NaN or inf)")
    if has_pitch or unreachable:
        result = make_result(arm, "analytic", targets, q, pitch)
        bad = np.flatnonzero(~result.reachable)
        if bad.size == 0:
            return result
        q[bad] = _nearest(arm, targets[bad], None if pitch is None else pitch[bad], q[bad])
        return make_result(arm, "analytic", targets, q, pitch)
    # The kernel judged as make_result does (its FK is Arm.fk's DH chain, the joints are clipped
    # into the limits, reachable is a tip within REACH_TOL_M), without make_result's ~40 numpy
    # calls: most of the time of a one-target call (tests/ik_net/test_ik_analytic.py).
    return IKResult("analytic", q, reachable, inside, tip, error)


def _inputs(targets_m, pitch_rad) -> tuple[np.ndarray, np.ndarray | None]:
    """as_targets, with a shortcut for what a caller usually passes: a float64 (N, 3) array
    and no pitch (the kernel checks that the targets are finite). C-contiguous for numba."""
    if (pitch_rad is None and type(targets_m) is np.ndarray and targets_m.dtype == np.float64
            and targets_m.ndim == 2 and targets_m.shape[1] == 3):
        targets, pitch = targets_m, None
    else:
        targets, pitch = as_targets(targets_m, pitch_rad)
    return (targets if targets.flags.c_contiguous else np.ascontiguousarray(targets)), pitch


@lru_cache(maxsize=8)
def _joint_grid(arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    """A joint-space grid over the limits and its tips: a property of the arm, built once."""
    axes = [np.linspace(lo, hi, NEAREST_GRID) for lo, hi in zip(arm.lower_rad, arm.upper_rad, strict=True)]
    grid_q = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, arm.dof)
    return grid_q, arm.fk(grid_q)


def _nearest(arm: Arm, targets: np.ndarray, pitch: np.ndarray | None, q_best: np.ndarray) -> np.ndarray:
    """Nearest in-limit configuration for targets with no exact solution: seeds from the
    analytic candidate and the closest points of a joint-space grid, polished by DLS."""
    grid_q, grid_p = _joint_grid(arm)
    seeds = []
    for start in range(0, len(targets), 256):  # bounded memory: 256 x 6561 distances
        part = targets[start : start + 256]
        d2 = np.sum((part[:, None, :] - grid_p[None, :, :]) ** 2, axis=-1)
        near = np.argsort(d2, axis=1)[:, :NEAREST_SEEDS]
        seeds.append(grid_q[near].reshape(-1, arm.dof))
    n = len(targets)
    grid_seeds = np.concatenate(seeds).reshape(n, NEAREST_SEEDS, arm.dof)
    all_seeds = np.concatenate([q_best[:, None, :], grid_seeds], axis=1).reshape(-1, arm.dof)
    idx = np.repeat(np.arange(n), NEAREST_SEEDS + 1)
    q, res = ik_dls.run(arm, targets[idx], None if pitch is None else pitch[idx], all_seeds, max_iter=100)
    best = np.argmin(res.reshape(n, NEAREST_SEEDS + 1), axis=1)
    return q.reshape(n, NEAREST_SEEDS + 1, arm.dof)[np.arange(n), best]
