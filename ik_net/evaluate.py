"""Measuring an IK model: tip error of its joints by float64 forward kinematics.

- `held_out_metrics`: mean, p95, p99, max (mm) and the within-limits fraction on fresh
  random reachable targets (FK of joint-uniform joints, from a seed stream no training set
  uses).
- `paper_points`: the paper's 7 test points (SPEC.md Table 2), with the paper's own errors.
- `averaging_floor`: what the paper's joint-MSE recipe cannot avoid. Every target of this
  redundant arm has a curve of joint solutions; a least-squares regressor on (target, joints)
  pairs converges to their conditional mean, which is not a solution. Estimated by binning a
  large joint-uniform cloud into voxels and taking, per voxel, the FK of the mean joints
  against the mean tip.
- `evaluate`: the `armctl eval` JSON, one block per engine in `EVAL_BLOCKS` ("float" is the
  float64 network, engine ``ann``; the fixed-point work adds ``fixed`` and ``firmware``:
  a block appears as soon as its engine is importable from ``ik_net.engines``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ik_net.arm import Arm
from ik_net.data import held_out_targets, sample_joints
from ik_net.paper import (
    paper_targets_m,
)

# JSON block name -> engine name in ik_net.engines. An engine that is not importable yet is
# skipped. Every engine listed must accept a ``model_path`` keyword (None = shipped default).
EVAL_BLOCKS: dict[str, str] = {"float": "ann", "fixed": "fixed", "firmware": "firmware"}
EVAL_ENGINES: tuple[str, ...] = tuple(EVAL_BLOCKS.values())
DEFAULT_EVAL_N = 10_000
DEFAULT_EVAL_SEED = 2024


def error_summary(error_m: np.ndarray, within_limits: np.ndarray) -> dict[str, float]:
    e = np.asarray(error_m, dtype=float) * 1e3
    return {
        "mean_mm": float(e.mean()),
        "p95_mm": float(np.quantile(e, 0.95)),
        "p99_mm": float(np.quantile(e, 0.99)),
        "max_mm": float(e.max()),
        "within_limits": float(np.mean(within_limits)),
    }


def get_solver(engine: str) -> Callable | None:
    """The engine's solve function, or None when it is not available (yet)."""
    from ik_net.engines import EngineError, get_engine

    try:
        return get_engine(engine)
    except EngineError:
        return None


def held_out_metrics(
    arm: Arm,
    engine: str = "ann",
    model_path: str | Path | None = None,
    n: int = DEFAULT_EVAL_N,
    seed: int = DEFAULT_EVAL_SEED,
    sampling: str = "joint",
) -> dict[str, float]:
    solver = get_solver(engine)
    if solver is None:
        raise ValueError(f"engine {engine!r} is not available")
    targets = held_out_targets(arm, n, seed, sampling).p_m
    res = solver(arm, targets, None, model_path=model_path)
    return error_summary(res.error_m, res.within_limits)


def paper_points(arm: Arm, engine: str = "ann", model_path: str | Path | None = None) -> list[dict]:
    solver = get_solver(engine)
    if solver is None:
        raise ValueError(f"engine {engine!r} is not available")
    res = solver(arm, paper_targets_m(), None, model_path=model_path)
    rows = []
    for k, target in enumerate(paper_targets_m()):
        rows.append(
            {
                "desired_mm": (target * 1e3).tolist(),
                "reached_mm": (res.position_m[k] * 1e3).tolist(),
                "error_mm": float(res.error_m[k] * 1e3),
                "joints_deg": np.rad2deg(res.joints_rad[k]).tolist(),
            }
        )
    return rows


def evaluate(
    arm: Arm,
    model_path: str | Path | None = None,
    n: int = DEFAULT_EVAL_N,
    seed: int = DEFAULT_EVAL_SEED,
) -> dict:
    """The `armctl eval --json` document: a block per available engine, then the 7 points."""
    out: dict = {}
    targets = held_out_targets(arm, n, seed).p_m
    for block, engine in EVAL_BLOCKS.items():
        solver = get_solver(engine)
        if solver is None:
            if block == "float":
                raise ValueError("engine 'ann' is not available")
            continue
        res = solver(arm, targets, None, model_path=model_path)
        out[block] = error_summary(res.error_m, res.within_limits)
    out["paper_points"] = paper_points(arm, "ann", model_path)
    if "firmware" in out:
        from ik_net.eval_fixed import cost_block

        # what one firmware solve costs on a Cortex-M4-class MCU, on the same targets
        out["cost"] = cost_block(arm, targets, model_path)
        out["paper_points_firmware"] = paper_points(arm, "firmware", model_path)
    return out


def averaging_floor(
    arm: Arm,
    n_ref: int = 2_000_000,
    voxel_m: float = 0.005,
    min_count: int = 8,
    seed: int = 7,
) -> dict[str, float]:
    """Error of the ideal joint-MSE regressor (the per-voxel mean of the joint solutions).

    Returns tip error of FK(mean joints) vs mean tip over voxels holding >= min_count points,
    weighted by their counts (so it is the error over joint-uniform targets, the paper's
    distribution), and the RMS spread of the joint solutions around their mean (deg): how
    redundant the data is. The voxel's own size adds about 0.04 mm (FK curvature over 5 mm).
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xA7E]))
    # FK in chunks: arm.fk holds (N, dof + 1, 4, 4) poses, 1.3 GB for 2M points at once.
    q_all = np.concatenate([sample_joints(arm, min(200_000, n_ref - s), rng) for s in range(0, n_ref, 200_000)])
    p_all = np.concatenate([arm.fk(q_all[s : s + 200_000]) for s in range(0, n_ref, 200_000)])
    origin = p_all.min(axis=0)
    idx = np.floor((p_all - origin) / voxel_m).astype(np.int64)
    key = (idx[:, 0] * 4096 + idx[:, 1]) * 4096 + idx[:, 2]
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    dof = arm.dof
    sums_q = np.stack([np.bincount(inv, q_all[:, j]) for j in range(dof)], axis=1)
    sums_q2 = np.stack([np.bincount(inv, q_all[:, j] ** 2) for j in range(dof)], axis=1)
    sums_p = np.stack([np.bincount(inv, p_all[:, j]) for j in range(3)], axis=1)
    keep = counts >= min_count
    c = counts[keep][:, None]
    q_mean, p_mean = sums_q[keep] / c, sums_p[keep] / c
    var = np.maximum(sums_q2[keep] / c - q_mean**2, 0.0)
    err_mm = np.linalg.norm(arm.fk(q_mean) - p_mean, axis=1) * 1e3
    w = counts[keep] / counts[keep].sum()
    order = np.argsort(err_mm)
    cdf = np.cumsum(w[order])

    def wq(p: float) -> float:
        return float(err_mm[order][np.searchsorted(cdf, p)])

    return {
        "mean_mm": float(np.sum(w * err_mm)),
        "p95_mm": wq(0.95),
        "p99_mm": wq(0.99),
        "max_mm": float(err_mm.max()),
        "joint_spread_rms_deg": float(np.rad2deg(np.sqrt(np.sum(w * var.sum(axis=1))))),
        "voxel_mm": voxel_m * 1e3,
        "n_ref": n_ref,
        "voxels": int(keep.sum()),
    }
