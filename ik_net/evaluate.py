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
  float64 network, engine ``ann``; ``fixed`` the vectorised integer engine, ``firmware`` the
  firmware's own solver), each with the keys of `error_summary`, measured by float64 FK of
  the joints the engine returns; then the paper's 7 points through the float network and the
  firmware, and the ``cost`` block (`cost_block`). Every block is required: an engine that
  cannot run is an `EvaluationError`, never a missing block.
- Edges: the same engines on near-limit targets (``near_limit``: one or more joints at or
  within 1e-3 rad of a limit, `ik_net.data.sample_near_limits`, from the held-out seed
  stream) and on their union with the uniform ones (``mix``, NEAR_LIMIT_EVAL_SHARE of it
  near-limit); ``uniform`` repeats the top-level engine blocks. Each engine summary there
  adds ``reachable`` (float64 FK within 0.01 mm and within limits) and, for the firmware,
  ``reported_reachable`` (the firmware's own status said reached) and ``n``.
- `cost_block`: the path every firmware solve took (refinement steps, 2 x 2 solves, far-target
  projection) as operation counts and estimated Cortex-M4 cycles (ik_net.cost_model), with
  the tables' flash and the solve's stack, at the reference and the board clocks.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_sim.board import BOARD
from ik_net import cost_model
from ik_net.arm import Arm
from ik_net.data import held_out_targets, sample_joints
from ik_net.ik_result import IKResult
from ik_net.paper import (
    paper_targets_m,
)

# JSON block name -> engine name in ik_net.engines. Every engine listed must run (else
# EvaluationError) and accept a ``model_path`` keyword (None = shipped default).
EVAL_BLOCKS: dict[str, str] = {"float": "ann", "fixed": "fixed", "firmware": "firmware"}
EVAL_ENGINES: tuple[str, ...] = tuple(EVAL_BLOCKS.values())
DEFAULT_EVAL_N = 10_000
DEFAULT_EVAL_SEED = 2024
NEAR_LIMIT_EVAL_SHARE = 0.25  # of the mix block's targets, this share is near a limit
TARGET_SETS = ("uniform", "near_limit", "mix")  # the edge blocks of `evaluate`

OP_NAMES = {  # cost_model op -> the public key of the cost block
    "mul": "multiplies",
    "mul64": "multiplies_64bit",
    "mac": "macs",
    "lookup": "table_lookups",
    "div32": "divides_32bit",
    "div64": "divides_64bit",
    "branch": "branches",
    "alu": "alu_ops",
    "load": "loads",
    "call": "calls",
}


class EvaluationError(ValueError):
    """An evaluation block whose engine is unavailable or failed."""


def error_summary(error_m: np.ndarray, within_limits: np.ndarray) -> dict[str, float]:
    e = np.asarray(error_m, dtype=float) * 1e3
    return {
        "mean_mm": float(e.mean()),
        "p95_mm": float(np.quantile(e, 0.95)),
        "p99_mm": float(np.quantile(e, 0.99)),
        "max_mm": float(e.max()),
        "within_limits": float(np.mean(within_limits)),
    }


def get_solver(engine: str) -> Callable:
    """The engine's solve function; EvaluationError (with the reason) when it is unavailable."""
    from ik_net.engines import EngineError, get_engine

    try:
        return get_engine(engine)
    except EngineError as exc:
        raise EvaluationError(str(exc)) from exc


def held_out_metrics(
    arm: Arm,
    engine: str = "ann",
    model_path: str | Path | None = None,
    n: int = DEFAULT_EVAL_N,
    seed: int = DEFAULT_EVAL_SEED,
    sampling: str = "joint",
) -> dict[str, float]:
    solver = get_solver(engine)
    targets = held_out_targets(arm, n, seed, sampling).p_m
    res = solver(arm, targets, None, model_path=model_path)
    return error_summary(res.error_m, res.within_limits)


def paper_points(arm: Arm, engine: str = "ann", model_path: str | Path | None = None) -> list[dict]:
    res = get_solver(engine)(arm, paper_targets_m(), None, model_path=model_path)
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
    """The `armctl eval --json` document: a block per engine of EVAL_BLOCKS, the paper's 7
    points (float network and firmware) and the firmware's cost. EvaluationError names the
    block whose engine is unavailable or failed."""
    out: dict = {}
    targets = held_out_targets(arm, n, seed).p_m
    n_near = max(1, round(n * NEAR_LIMIT_EVAL_SHARE / (1.0 - NEAR_LIMIT_EVAL_SHARE)))
    mix = np.concatenate([targets, held_out_targets(arm, n_near, seed, "limits").p_m])
    rows = {"uniform": slice(0, n), "near_limit": slice(n, n + n_near), "mix": slice(0, n + n_near)}
    edges: dict[str, dict] = {name: {} for name in TARGET_SETS}
    for block, engine in EVAL_BLOCKS.items():
        solver = get_solver(engine)
        # one solve over the mix; the engines solve each target on its own, so the uniform
        # rows give the same numbers as a solve of the uniform targets alone
        res = _run_block(block, lambda s=solver: s(arm, mix, None, model_path=model_path))
        reported = _run_block(block, lambda: _reported_reachable(arm, mix, model_path)) if engine == "firmware" else None
        out[block] = error_summary(res.error_m[:n], res.within_limits[:n])
        for name, sl in rows.items():
            edges[name][block] = _edge_summary(res, sl, None if reported is None else reported[sl])
    edges["mix"]["near_limit_share"] = n_near / (n + n_near)
    out.update(edges)
    out["paper_points"] = _run_block("paper_points", lambda: paper_points(arm, "ann", model_path))
    # what one firmware solve costs on a Cortex-M4-class MCU, on the same targets
    out["cost"] = _run_block("cost", lambda: cost_block(arm, targets, model_path))
    out["paper_points_firmware"] = _run_block("paper_points_firmware", lambda: paper_points(arm, "firmware", model_path))
    return out


def _reported_reachable(arm: Arm, targets_m: np.ndarray, model_path: str | Path | None) -> np.ndarray:
    """(N,) bool: the firmware's status said reached (bit-exact vectorised firmware)."""
    from ik_net.engine_fixed import solve_firmware_ints

    status = solve_firmware_ints(arm, targets_m, None, model_path)[0]
    return (status & 1) == 0


def _edge_summary(res: IKResult, rows: slice, reported: np.ndarray | None) -> dict:
    out = error_summary(res.error_m[rows], res.within_limits[rows])
    out["reachable"] = float(np.mean(res.reachable[rows]))
    if reported is not None:
        out["reported_reachable"] = float(np.mean(reported))
    out["n"] = int(len(res.error_m[rows]))
    return out


def _run_block(block: str, compute: Callable):
    """One block's computation; a failure becomes an EvaluationError that names the block."""
    try:
        return compute()
    except EvaluationError:
        raise
    except (ValueError, ArithmeticError, OSError, ImportError) as exc:
        raise EvaluationError(f"evaluation block {block!r} failed: {exc}") from exc


def cost_block(arm: Arm, targets_m: np.ndarray, model_path: str | Path | None = None) -> dict:
    """Per-solve operation counts, cycles, flash and RAM of the firmware IK on these targets.

    Times are given at the issue's 100 MHz reference clock (``us_at_100mhz_mean``,
    ``share_of_1khz_tick_mean``: the public keys since issue 4) and at the modelled board's
    clock (``board_cpu_hz``, ``us_at_board_clock_mean``, ``share_of_board_tick_mean``)."""
    from ik_net.engine_fixed import get_solver as fixed_solver
    from ik_net.engine_fixed import targets_to_um

    vs = fixed_solver(arm, model_path)
    status, _, _, cycles, steps, solves, projected, reseeds = vs.solve_detail(targets_to_um(targets_m))
    t = vs.t
    mean_ops = cost_model.solve_ops(float(steps.mean()), float(solves.mean()), t.LAYER_SIZES, float(reseeds.mean()))
    for k, v in cost_model.project_ops().items():
        mean_ops[k] = mean_ops.get(k, 0.0) + v * float(projected.mean())
    ops = {OP_NAMES[k]: round(v, 2) for k, v in sorted(mean_ops.items())}
    ops["divides"] = round(mean_ops.get("div32", 0.0) + mean_ops.get("div64", 0.0), 2)
    const = cost_model.cycle_constants(t.LAYER_SIZES)
    flash = cost_model.flash_bytes(t)
    ram = cost_model.ram_bytes(t)
    mean_cycles = float(cycles.mean())
    budget = cost_model.CYCLE_BUDGET
    ref_hz = cost_model.REFERENCE_CPU_HZ
    return {
        "ops_per_solve": ops,
        "cycles_per_op": dict(cost_model.CYCLES_PER_OP),
        "cycles_mean": mean_cycles,
        "cycles_p99": float(np.quantile(cycles, 0.99)),
        "cycles_max": int(cycles.max()),
        "cycles_3_steps": const.solve_cycles(3, 3),
        "cycles_network": const.network,
        "cycles_budget": budget,
        "within_budget": float(np.mean(cycles <= budget)),
        "steps_mean": float(steps.mean()),
        "reseeds_mean": float(reseeds.mean()),
        "cycles_worst_case": cost_model.worst_case_cycles(t)["cycles"],
        "worst_case_share_of_board_tick": cost_model.worst_case_cycles(t)["cycles"] / BOARD.cycles_per_tick,
        "us_at_100mhz_mean": mean_cycles / ref_hz * 1e6,
        "share_of_1khz_tick_mean": mean_cycles * cost_model.REFERENCE_TICK_HZ / ref_hz,
        "board_cpu_hz": BOARD.cpu_hz,
        "us_at_board_clock_mean": mean_cycles / BOARD.cpu_hz * 1e6,
        "share_of_board_tick_mean": mean_cycles / BOARD.cycles_per_tick,
        "flash_bytes": flash["total"],
        "flash_breakdown_bytes": flash,
        "stack_bytes": ram["stack_total"],
        "static_ram_bytes": ram["static"],
        "heap_bytes": ram["heap"],
        "unreachable_flagged": float(np.mean(status & 1)),
    }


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
