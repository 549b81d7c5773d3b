"""The crosscheck itself: build, run on the emulated core, compare with Python, summarise.

    src = prepare_source(arm, model_path=None, image_dir=None, work_dir=tmp)
    report = crosscheck(src, "O2", n=10_000, work_dir=tmp, progress=True)

The reference is the Python firmware IK (firmware_sim/firmware/ik/solver.py ``IkSolver``) on
the same tables: every output of every solve must agree bit for bit (status, joints, reached
point and the cost model's cycle figure). The report (``report_keys``) holds the image's
sizes, the measured instructions and cycles per solve, the cost model's estimate on the same
targets, and a least-squares fit of the measured cycles to the path each solve took (steps,
2 x 2 solves, projection), which gives the cost model's per-kernel constants as measured.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ik_net.crosscheck.cycles import DIV, LOAD, REFILL_P, STORE
from ik_net.crosscheck.elfsize import read_sizes
from ik_net.crosscheck.runner import MAX_JOBS, CortexM4, SolveRun
from ik_net.crosscheck.targets import Job, make_jobs
from ik_net.crosscheck.toolchain import C_FLAGS, CPU_FLAGS, LINK_FLAGS, build_image, find_toolchain

TIMING_SOURCE = (
    "ARM Cortex-M4 Processor Technical Reference Manual r0p1 (ARM DDI 0439B), 3.3.1 "
    "'Cortex-M4 instruction set summary', Table 3-1; zero wait states"
)
ASSUMPTIONS = (
    f"taken branch 1+P with P={REFILL_P[0]} (best {REFILL_P[1]}, worst {REFILL_P[2]}); "
    f"SDIV/UDIV {DIV[0]} (2..12, worst case); LDR {LOAD[0]}, 1 when pipelined after a load/store; "
    f"STR {STORE[0]}; LDRD/STRD 3; LDM/STM/PUSH/POP 1+N; IT 1; every multiply 1; "
    "IT-skipped instructions issue; no wait states, no interrupts"
)
MAX_MISMATCHES_SHOWN = 10
FLASH_GOAL_BYTES = 8192
STACK_GOAL_BYTES = 1024


class SourceError(ValueError):
    """The C twin to check is missing, or was exported from other tables than the arm's."""


@dataclass(frozen=True)
class Source:
    """What is checked: a directory with armik.c/armik.h and the tables they were made from."""

    c_dir: Path
    arm: object  # ik_net.arm.Arm
    tables: object  # the generated tables module (or an equal namespace)
    arm_consts: object  # the arm's firmware constants
    exported: bool  # True: written by this run; False: the user's --image directory


def prepare_source(arm, model_path: Path | None, image_dir: Path | None, work_dir: Path) -> Source:
    """Export the arm's model as C into ``work_dir``/c, or check the user's ``image_dir``."""
    from ik_net.export import (
        arm_namespace,
        make_tables,
        model_display_path,
        render_c,
        tables_namespace,
    )
    from ik_net.model import load_model

    ft = make_tables(load_model(model_path), arm, model_display_path(model_path))
    tables = tables_namespace(ft)
    consts = arm_namespace(arm)
    if image_dir is None:
        c_dir = work_dir / "c"
        c_dir.mkdir(parents=True, exist_ok=True)
        h, src = render_c(ft, arm)
        (c_dir / "armik.h").write_text(h)
        (c_dir / "armik.c").write_text(src)
        return Source(c_dir, arm, tables, consts, True)
    c_dir = Path(image_dir)
    if (c_dir / "c" / "armik.c").is_file():  # a firmware image directory (docs/IMAGE.md)
        c_dir = c_dir / "c"
    for name in ("armik.c", "armik.h"):
        if not (c_dir / name).is_file():
            raise SourceError(f"{c_dir}: no {name} (write one with `armctl export --c {c_dir}`)")
    m = re.search(r'#define ARMIK_TABLE_HASH "([0-9a-f]+)"', (c_dir / "armik.h").read_text())
    if m is None:
        raise SourceError(f"{c_dir / 'armik.h'}: no ARMIK_TABLE_HASH; not written by `armctl export --c`")
    if m.group(1) != tables.TABLE_HASH:
        raise SourceError(
            f"{c_dir}: tables {m.group(1)} differ from arm {arm.name!r}'s model tables {tables.TABLE_HASH}; "
            f"re-export with `armctl export --arm {arm.name} --c {c_dir}` or pass the matching --arm"
        )
    return Source(c_dir, arm, tables, consts, False)


def python_outputs(src: Source, jobs: list[Job]) -> list[tuple]:
    """The Python firmware IK's (status, joints, reached, cycles) for every job."""
    from firmware_sim.firmware.ik.solver import IkSolver

    solver = IkSolver(src.tables, src.arm_consts)
    out = []
    for j in jobs:
        sol = solver.solve(j.x_um, j.y_um, j.z_um, pitch_mdeg=j.pitch_mdeg)
        out.append((sol.status, sol.joints_mdeg, sol.reached_um, sol.cycles))
    return out


def mismatches(jobs: list[Job], runs: list[SolveRun], want: list[tuple]) -> list[dict]:
    """Every job whose emulated outputs differ from the Python ones (in any bit)."""
    bad = []
    for job, run, ref in zip(jobs, runs, want, strict=True):
        if run.outputs() != ref:
            bad.append({"target_um": [job.x_um, job.y_um, job.z_um], "pitch_mdeg": job.pitch_mdeg, "kind": job.kind,
                        "cortex_m4": _as_lists(run.outputs()), "python": _as_lists(ref)})  # fmt: skip
    return bad


def _as_lists(out: tuple) -> list:
    return [v if isinstance(v, int) else list(v) for v in out]


def stats(values) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    return {"mean": round(float(a.mean()), 1), "p99": round(float(np.quantile(a, 0.99)), 1), "max": int(a.max())}


def solve_paths(src: Source, jobs: list[Job]) -> np.ndarray:
    """(steps, 2x2 solves, projected, reseeds) of every job, from the vectorised integer engine."""
    from ik_net.fixed_vec import VecSolver

    vs = VecSolver(src.tables, src.arm_consts)
    out = np.zeros((len(jobs), 4), dtype=np.int64)
    for pitched in (False, True):
        idx = [k for k, j in enumerate(jobs) if (j.pitch_mdeg is not None) == pitched]
        if not idx:
            continue
        tg = np.array([[jobs[k].x_um, jobs[k].y_um, jobs[k].z_um] for k in idx], dtype=np.int64)
        pitch = np.array([jobs[k].pitch_mdeg for k in idx], dtype=np.int64) if pitched else None
        detail = vs.solve_detail(tg, pitch)
        out[idx, 0], out[idx, 1], out[idx, 2], out[idx, 3] = detail[4], detail[5], detail[6], detail[7]
    return out


def fit_kernels(paths: np.ndarray, cycles: np.ndarray) -> dict[str, float]:
    """Least squares: cycles ~ fixed + per_step * steps + per_solve * solves + projected * p
    + per_reseed * reseeds. ``fixed`` is base + network + one FK; ``per_step`` is one FK + one
    step; ``per_reseed`` one FK + the seed (cost_model.py)."""
    a = np.column_stack([np.ones(len(paths)), paths[:, 0], paths[:, 1], paths[:, 2], paths[:, 3]]).astype(np.float64)
    coef, *_ = np.linalg.lstsq(a, cycles.astype(np.float64), rcond=None)
    rel = np.abs(a @ coef - cycles) / cycles
    return {"fixed": round(float(coef[0]), 1), "per_step": round(float(coef[1]), 1), "per_solve": round(float(coef[2]), 1),
            "projected": round(float(coef[3]), 1), "per_reseed": round(float(coef[4]), 1),
            "rel_residual_p99": round(float(np.quantile(rel, 0.99)), 4)}  # fmt: skip


def estimate_constants(tables) -> dict[str, float]:
    """The cost model's constants in the same shape as ``fit_kernels``."""
    t = tables
    return {"fixed": t.CYCLES_BASE + t.CYCLES_NETWORK + t.CYCLES_FK, "per_step": t.CYCLES_FK + t.CYCLES_STEP,
            "per_solve": t.CYCLES_SOLVE, "projected": t.CYCLES_PROJECT,
            "per_reseed": t.CYCLES_FK + t.CYCLES_RESEED}  # fmt: skip


def run_jobs(cm: CortexM4, jobs: list[Job], progress: bool, label: str) -> list[SolveRun]:
    from tqdm import tqdm

    runs: list[SolveRun] = []
    with tqdm(total=len(jobs), desc=label, unit="solve", disable=not progress, file=sys.stderr, leave=False) as bar:
        for start in range(0, len(jobs), MAX_JOBS):
            chunk = jobs[start : start + MAX_JOBS]
            runs += cm.solve([j.as_tuple() for j in chunk])
            bar.update(len(chunk))
    return runs


def crosscheck(src: Source, opt: str, n: int, work_dir: Path, seed: int = 20240, progress: bool = False,
               count: str = "block") -> dict:  # fmt: skip
    tc = find_toolchain()
    image = build_image(tc, src.c_dir, work_dir / f"build_{opt}", opt)
    sizes = read_sizes(image.elf)
    cm = CortexM4(image, count)
    boot_stack = cm.stack_high_water_bytes()
    from firmware_sim.firmware.ik.solver import IkSolver

    jobs = make_jobs(src.arm, IkSolver(src.tables, src.arm_consts), n, seed)
    runs = run_jobs(cm, jobs, progress, f"cortex-m4 -{opt}")
    bad = mismatches(jobs, runs, python_outputs(src, jobs))
    stack = cm.stack_high_water_bytes()
    cycles = np.array([r.cycles for r in runs], dtype=np.int64)
    estimate = np.array([r.cycles_estimate for r in runs], dtype=np.int64)
    factor = float(cycles.mean() / estimate.mean())
    paths = solve_paths(src, jobs)
    by_kind = {}
    for kind in sorted({j.kind for j in jobs}):
        sel = np.array([j.kind == kind for j in jobs])
        by_kind[kind] = {"n": int(sel.sum()), "cycles_mean": round(float(cycles[sel].mean()), 1),
                         "estimate_mean": round(float(estimate[sel].mean()), 1)}  # fmt: skip
    flash_ik = sizes.ik_code_bytes + sizes.ik_rodata_bytes + sizes.libgcc_bytes
    return {
        "arm": src.arm.name,
        "arm_hash": src.tables.ARM_HASH,
        "model_hash": src.tables.MODEL_HASH,
        "table_hash": src.tables.TABLE_HASH,
        "layer_sizes": list(src.tables.LAYER_SIZES),
        "source": str(src.c_dir) if not src.exported else "exported",
        "cpu": "cortex-m4",
        "opt": opt,
        "toolchain": tc.version(),
        "flags": [*CPU_FLAGS, *C_FLAGS, f"-{opt}", *LINK_FLAGS, "-lgcc"],
        "n_targets": len(jobs),
        "targets_by_kind": {k: v["n"] for k, v in by_kind.items()},
        "bit_exact": not bad,
        "n_mismatches": len(bad),
        "mismatches": bad[:MAX_MISMATCHES_SHOWN],
        "flash_bytes": sizes.flash_bytes,
        "flash_ik_bytes": flash_ik,
        "ram_static_bytes": sizes.ram_static_bytes,
        "stack_bytes": stack,
        "stack_solve_bytes": stack - (cm.stack_top() - cm.solve_sp),  # below the caller's SP
        "stack_boot_bytes": boot_stack,
        "sizes": sizes.as_dict(),
        "instructions": stats([r.instructions for r in runs]),
        "cycles": stats(cycles),
        "cycles_best": stats([r.cycles_best for r in runs]),
        "cycles_worst": stats([r.cycles_worst for r in runs]),
        "estimate": stats(estimate),
        "estimate_over_measured": round(float(estimate.mean() / cycles.mean()), 4),
        "correction_factor": round(factor, 4),
        "within_20pct_after_correction": round(float(np.mean(np.abs(estimate * factor - cycles) <= 0.2 * cycles)), 4),
        "by_kind": by_kind,
        "kernels_measured": fit_kernels(paths, cycles),
        "kernels_estimate": estimate_constants(src.tables),
        "goals": {"flash_ik_le_8192": flash_ik <= FLASH_GOAL_BYTES, "stack_le_1024": stack <= STACK_GOAL_BYTES},
        "timing_source": TIMING_SOURCE,
        "assumptions": ASSUMPTIONS,
    }
