"""The `fixed`, `firmware` and `cost` blocks of `armctl eval --json`.

``fixed`` and ``firmware`` have the keys of the ``float`` block (ik_net.evaluate.error_summary:
mean_mm, p95_mm, p99_mm, max_mm, within_limits), measured by float64 FK of the joints the
integer engines return. ``cost`` turns the path every firmware solve took (refinement steps,
2 x 2 solves, far-target projection) into operation counts and estimated Cortex-M4 cycles
(ik_net.cost_model), with the tables' flash and the solve's stack.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ik_net import cost_model
from ik_net.arm import Arm
from ik_net.engine_fixed import get_solver, solve, solve_firmware, targets_to_um
from ik_net.evaluate import DEFAULT_EVAL_N, DEFAULT_EVAL_SEED, error_summary
from ik_net.paper import paper_targets_m

CYCLE_BUDGET = 5000  # issue 4: one firmware solve, 50 us at 100 MHz
CPU_HZ = 100_000_000
TICK_HZ = 1000

OP_NAMES = {  # cost_model op -> the public key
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


def fixed_block(arm: Arm, targets_m: np.ndarray, model_path: str | Path | None = None) -> dict:
    res = solve(arm, targets_m, None, model_path=model_path)
    return error_summary(res.error_m, res.within_limits)


def firmware_block(arm: Arm, targets_m: np.ndarray, model_path: str | Path | None = None) -> dict:
    res = solve_firmware(arm, targets_m, None, model_path=model_path)
    return error_summary(res.error_m, res.within_limits)


def cost_block(arm: Arm, targets_m: np.ndarray, model_path: str | Path | None = None) -> dict:
    """Per-solve operation counts, cycles, flash and RAM of the firmware IK on these targets."""
    vs = get_solver(arm, model_path)
    status, _, _, cycles, steps, solves, projected = vs.solve_detail(targets_to_um(targets_m))
    t = vs.t
    mean_ops = cost_model.solve_ops(float(steps.mean()), float(solves.mean()), t.LAYER_SIZES)
    for k, v in cost_model.project_ops().items():
        mean_ops[k] = mean_ops.get(k, 0.0) + v * float(projected.mean())
    ops = {OP_NAMES[k]: round(v, 2) for k, v in sorted(mean_ops.items())}
    ops["divides"] = round(mean_ops.get("div32", 0.0) + mean_ops.get("div64", 0.0), 2)
    const = cost_model.cycle_constants(t.LAYER_SIZES)
    flash = cost_model.flash_bytes(t)
    ram = cost_model.ram_bytes(t)
    mean_cycles = float(cycles.mean())
    return {
        "ops_per_solve": ops,
        "cycles_per_op": dict(cost_model.CYCLES_PER_OP),
        "cycles_mean": mean_cycles,
        "cycles_p99": float(np.quantile(cycles, 0.99)),
        "cycles_max": int(cycles.max()),
        "cycles_3_steps": const.solve_cycles(3, 3),
        "cycles_network": const.network,
        "cycles_budget": CYCLE_BUDGET,
        "within_budget": float(np.mean(cycles <= CYCLE_BUDGET)),
        "steps_mean": float(steps.mean()),
        "us_at_100mhz_mean": mean_cycles / CPU_HZ * 1e6,
        "share_of_1khz_tick_mean": mean_cycles * TICK_HZ / CPU_HZ,
        "flash_bytes": flash["total"],
        "flash_breakdown_bytes": flash,
        "stack_bytes": ram["stack_total"],
        "static_ram_bytes": ram["static"],
        "heap_bytes": ram["heap"],
        "unreachable_flagged": float(np.mean(status & 1)),
    }


def paper_points_firmware(arm: Arm, model_path: str | Path | None = None) -> list[dict]:
    """The paper's 7 points through the firmware engine (same keys as evaluate.paper_points)."""
    res = solve_firmware(arm, paper_targets_m(), None, model_path=model_path)
    return [
        {
            "desired_mm": (t * 1e3).tolist(),
            "reached_mm": (res.position_m[k] * 1e3).tolist(),
            "error_mm": float(res.error_m[k] * 1e3),
            "joints_deg": np.rad2deg(res.joints_rad[k]).tolist(),
        }
        for k, t in enumerate(paper_targets_m())
    ]


def fixed_eval(
    arm: Arm, model_path: str | Path | None = None, n: int = DEFAULT_EVAL_N, seed: int = DEFAULT_EVAL_SEED
) -> dict:
    """All the fixed-point blocks on the held-out set `armctl eval` uses."""
    from ik_net.data import held_out_targets

    targets = held_out_targets(arm, n, seed).p_m
    return {
        "fixed": fixed_block(arm, targets, model_path),
        "firmware": firmware_block(arm, targets, model_path),
        "cost": cost_block(arm, targets, model_path),
        "firmware_paper_points": paper_points_firmware(arm, model_path),
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m ik_net.eval_fixed [ARM] [N]``: the fixed-point blocks as JSON."""
    import json
    import sys

    from ik_net.arm import load_arm

    args = sys.argv[1:] if argv is None else argv
    arm = load_arm(args[0] if args else "paper4dof")
    model_path = None
    if arm.name != "paper4dof":
        from ik_net.model import resolve_model_path

        model_path = resolve_model_path(None).parent / f"{arm.name}.json"
    n = int(args[1]) if len(args) > 1 else DEFAULT_EVAL_N
    print(json.dumps(fixed_eval(arm, model_path, n=n), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
