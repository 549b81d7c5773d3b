"""The result every IK engine returns, and the one place that decides what "reachable" means.

Whatever an engine computes internally (float64, fixed point, a neural net), its result is
judged the same way: the float64 forward kinematics of the joints it returned.

- ``within_limits``: every joint inside the arm's limits (1e-9 rad slack for rounding).
- ``reachable``: within limits AND the tip lands within ``REACH_TOL_M`` (0.01 mm) of the
  target AND, when a tool pitch was asked for, the pitch is within ``PITCH_TOL_RAD``.
  For a target outside the workspace an engine returns its nearest reachable configuration;
  ``position_m`` is then the nearest point it found and ``error_m`` the distance to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ik_net.arm import Arm

REACH_TOL_M = 1e-5  # 0.01 mm: far below a servo's 1 us step (about 0.15 mm at the tip)
PITCH_TOL_RAD = 1e-5  # about 0.0006 deg


@dataclass(frozen=True)
class IKResult:
    engine: str
    joints_rad: np.ndarray  # (N, dof)
    reachable: np.ndarray  # (N,) bool
    within_limits: np.ndarray  # (N,) bool
    position_m: np.ndarray  # (N, 3): float64 FK of joints_rad
    error_m: np.ndarray  # (N,): |position_m - target|
    pitch_error_rad: np.ndarray | None = None  # (N,) when a pitch was asked for

    def __len__(self) -> int:
        return len(self.joints_rad)


def tool_pitch_rad(arm: Arm, q: np.ndarray) -> np.ndarray:
    """Tool pitch above the horizontal in the arm's vertical plane: the sum of the pitch joints'
    DH angles (joint values plus theta offsets), as SPEC.md's gamma = t2 + t3 + t4."""
    q = np.asarray(q, dtype=float)
    offsets = arm.dh[1:, 0]
    sign = np.sign(np.sin(arm.dh[0, 3])) or 1.0  # alpha1 = -90 deg flips "up"
    return sign * np.sum(q[..., 1:] + offsets, axis=-1)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2 * np.pi)


def make_result(
    arm: Arm,
    engine: str,
    targets_m: np.ndarray,
    joints_rad: np.ndarray,
    pitch_rad: np.ndarray | None = None,
    tol_m: float = REACH_TOL_M,
) -> IKResult:
    """Judge joints an engine returned: float64 FK, error, limits and the reachable flag."""
    targets = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    q = np.asarray(joints_rad, dtype=float).reshape(len(targets), arm.dof)
    position = arm.fk(q)
    error = np.linalg.norm(position - targets, axis=-1)
    inside = arm.within_limits(q)
    reachable = inside & (error < tol_m)
    pitch_error = None
    if pitch_rad is not None:
        pitch_error = np.abs(wrap_angle(tool_pitch_rad(arm, q) - np.asarray(pitch_rad, dtype=float)))
        reachable &= pitch_error < PITCH_TOL_RAD
    return IKResult(engine, q, reachable, inside, position, error, pitch_error)


def as_targets(targets_m: np.ndarray, pitch_rad: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate and shape engine inputs: (N, 3) finite targets, (N,) finite pitches or None."""
    targets = np.asarray(targets_m, dtype=float)
    if targets.ndim == 1:
        targets = targets[None, :]
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise ValueError(f"targets must have shape (N, 3), got {targets.shape}")
    if not np.all(np.isfinite(targets)):
        raise ValueError("targets must be finite (no NaN or inf)")
    if pitch_rad is None:
        return targets, None
    pitch = np.broadcast_to(np.asarray(pitch_rad, dtype=float), (len(targets),)).copy()
    if not np.all(np.isfinite(pitch)):
        raise ValueError("pitch must be finite (no NaN or inf)")
    return targets, pitch
