"""`armctl build`: a firmware image for any arm of the family (docs/IMAGE.md).

    result = build(arm, out_dir=None, budget_s=500, seed=0, model_path=None)

train (ik_net.train, bounded by the budget) -> quantise and export (ik_net.export) ->
verify (float, fixed and firmware accuracy on held-out uniform and near-limit targets; the
C twin bit-exact when a C compiler exists) -> write the image (ik_net.image). Without an
output directory the image goes to the per-user cache keyed by the arm hash, where every
command finds it by the arm's hash. ``shipped_image_files`` is the same pipeline for a
shipped model, without training (what `armctl codegen` writes into firmware_sim/images).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ik_net.arm import Arm, load_arm

# training; torch start-up, data, verification and writing fit the rest of 10 minutes (a
# 540 s budget built in 576 s at load average 6 here: too close)
DEFAULT_BUDGET_S = 500.0
# Adam epochs before LM unless the caller says otherwise: from the random init, LM alone can
# stall in a minute with the budget unused (measured on ik_net/arms/examples/reach_over:
# max_fail after 32 epochs at 220 mm mean; with 20 Adam epochs first, 12 mm; on
# compact_mirrored 0.55 -> 0.31 mm float mean over the mix)
DEFAULT_WARMUP_EPOCHS = 20
VERIFY_SEED = 0x1A6E
VERIFY_N = 1000  # targets per kind (uniform joints, near-limit joints)
FIRMWARE_N = VERIFY_N  # the firmware engine is vectorised and bit-exact with the firmware
C_TWIN_N = 300


class BuildError(ValueError):
    """The build cannot go on (bad options, a model for another arm, a failed step)."""


@dataclass
class BuildResult:
    image_dir: Path
    manifest: dict
    model_path: Path
    timings_s: dict[str, float] = field(default_factory=dict)
    training: dict = field(default_factory=dict)  # epochs_run, stop_reason, ... ({} with --model)


def verify_targets(arm: Arm, n: int = VERIFY_N, seed: int = VERIFY_SEED) -> dict[str, np.ndarray]:
    """Held-out reachable targets (metres): FK of uniform and of near-limit joint samples
    (ik_net.data's, one or more joints within NEAR_LIMIT_RAD of a limit), from their own seed
    stream (never a training one)."""
    from ik_net.data import sample_joints, sample_joints_near_limits

    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xB17D]))
    uniform = sample_joints(arm, n, rng)
    return {"uniform": arm.fk(uniform), "near_limit": arm.fk(sample_joints_near_limits(arm, n, rng))}


def _summary(res, rows: slice, reported: np.ndarray | None) -> dict[str, float]:
    """Tip error (mm) and fractions of one engine's result over ``rows``; ``reachable`` is the
    float64 verdict (ik_net.ik_result), ``reported_reachable`` the firmware's own status."""
    e_mm = np.asarray(res.error_m[rows]) * 1e3
    out = {
        "mean_mm": round(float(e_mm.mean()), 4),
        "p99_mm": round(float(np.percentile(e_mm, 99)), 4),
        "max_mm": round(float(e_mm.max()), 4),
        "within_limits": round(float(np.mean(res.within_limits[rows])), 4),
        "reachable": round(float(np.mean(res.reachable[rows])), 4),
    }
    if reported is not None:
        out["reported_reachable"] = round(float(np.mean(reported[rows])), 4)
    out["n"] = int(e_mm.size)
    return out


def _firmware_solve(arm: Arm, targets: np.ndarray, model_path: Path):
    """The firmware solver's result and its own verdict per target (status bit 0 clear)."""
    from ik_net.engine_fixed import mdeg_to_rad, solve_firmware_ints
    from ik_net.ik_result import make_result

    status, q_mdeg, _, _ = solve_firmware_ints(arm, targets, None, model_path)
    return make_result(arm, "firmware", targets, mdeg_to_rad(q_mdeg)), (status & 1) == 0


def measure_accuracy(arm: Arm, model_path: Path, *, firmware_n: int = FIRMWARE_N,
                     n: int = VERIFY_N, float_engine: bool = True) -> dict:
    """Accuracy per engine and target kind (mm, float64 FK of the joints each returns):
    "float" the float64 network, "fixed" the quantised network alone, "firmware" the
    quantised network plus the firmware's integer refinement (what the MCU runs), which also
    reports how many targets the firmware itself said it reached. Kinds: "uniform",
    "near_limit" and "mix" (both together, half of it near a limit)."""
    from ik_net.engines import get_engine

    out: dict = {}
    engines = (("float", "ann", n), ("fixed", "fixed", n), ("firmware", "firmware", firmware_n))
    for label, engine, count in engines:
        if count <= 0 or (label == "float" and not float_engine):
            continue
        kinds = {kind: t[:count] for kind, t in verify_targets(arm, n).items()}
        targets = np.concatenate(list(kinds.values()))
        if label == "firmware":
            res, reported = _firmware_solve(arm, targets, model_path)
        else:
            res, reported = get_engine(engine)(arm, targets, None, model_path=model_path), None
        rows, start = {}, 0
        for kind, t in kinds.items():
            rows[kind], start = slice(start, start + len(t)), start + len(t)
        rows["mix"] = slice(0, start)
        out[label] = {kind: _summary(res, sl, reported) for kind, sl in rows.items()}
    return out


def c_twin_check(arm: Arm, image_dir: Path, model_path: Path, n: int = C_TWIN_N) -> dict:
    """Compile the image's C twin and compare every solve with the Python firmware solver
    (status, joints, reached point), bit for bit; {"checked": False} without a C compiler."""
    import ctypes

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return {"checked": False, "reason": "no C compiler (cc or gcc) on PATH"}
    from firmware_sim.firmware.ik.solver import IkSolver
    from firmware_sim.images import load_image_dir

    img, _ = load_image_dir(image_dir, arm_hash=arm.hash)
    solver = IkSolver(img.tables, img.arm)
    with tempfile.TemporaryDirectory() as tmp:
        so = Path(tmp) / "armik.so"
        subprocess.run([cc, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(so), str(image_dir / "c" / "armik.c")],
                       check=True, capture_output=True)
        lib = ctypes.CDLL(str(so))
        i3, i4 = ctypes.c_int32 * 3, ctypes.c_int32 * 4
        lib.armik_solve.argtypes = [i3, i4]
        lib.armik_solve.restype = ctypes.c_int
        targets = np.concatenate(list(verify_targets(arm, n).values()))
        bad = 0
        for p in np.rint(targets * 1e6).astype(int):
            q = i4()
            status = lib.armik_solve(i3(*map(int, p)), q)
            sol = solver.solve(int(p[0]), int(p[1]), int(p[2]))
            if status != sol.status or tuple(q) != tuple(sol.joints_mdeg):
                bad += 1
    return {"checked": True, "solves": int(len(targets)), "mismatches": bad, "bit_exact": bad == 0}


def _train(arm: Arm, budget_s: float, seed: int, overrides: dict, progress: bool, work: Path) -> tuple[Path, dict]:
    from ik_net.train import TrainConfig, train

    cfg = TrainConfig(seed=seed, time_limit_s=budget_s, **overrides)
    model, report = train(arm, cfg, progress=progress)
    path = work / "model.json"
    model.save(path)
    keep = ("epochs_run", "stop_reason", "train_time_s", "best_epoch")
    return path, {k: report[k] for k in keep if k in report}


def image_files_for(arm: Arm, model_path: Path, accuracy: dict, built_by: str) -> dict[str, bytes]:
    from ik_net.export import make_tables, model_display_path
    from ik_net.image import image_files
    from ik_net.model import load_model

    tables = make_tables(load_model(model_path), arm, model_display_path(model_path))
    return image_files(arm, tables, accuracy, built_by)


def shipped_image_files(arm_name: str, model_name: str) -> dict[str, bytes]:
    """A shipped arm's image from its shipped model (no training; fixed-point accuracy only,
    integers, so `armctl codegen --check` is reproducible and quick)."""
    from ik_net.model import resolve_model_path

    arm = load_arm(arm_name)
    model_path = resolve_model_path(None).parent / f"{model_name}.json"
    # integer engines only: their figures are exactly reproducible (float ones vary by platform)
    acc = measure_accuracy(arm, model_path, firmware_n=500, n=500, float_engine=False)
    return image_files_for(arm, model_path, {"measured_by": "armctl codegen", **acc},
                           f"armctl codegen (ik_net/models/{model_name}.json)")


def build(arm: Arm, *, out_dir: str | Path | None = None, budget_s: float = DEFAULT_BUDGET_S, seed: int = 0,
          model_path: str | Path | None = None, hidden: list[int] | None = None,
          n_train: int | None = None, warmup_epochs: int | None = None, epochs: int | None = None,
          progress: bool = True) -> BuildResult:
    """``hidden``, ``n_train``, ``warmup_epochs`` and ``epochs`` override the training defaults
    (ik_net.train.TrainConfig; a small net on few samples for a few epochs builds in seconds
    and, stopped by its epochs rather than the clock, gives the same weights on a busy
    machine: for tests)."""
    from firmware_sim.images import cache_dir
    from ik_net.image import write_image
    from ik_net.model import ModelFileError, check_model_arm, load_model

    if budget_s <= 0:
        raise BuildError(f"--budget-s must be > 0, not {budget_s}")
    out = Path(out_dir) if out_dir is not None else cache_dir(arm.hash)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    training: dict = {}
    t0 = time.monotonic()
    if model_path is None:
        overrides: dict = {}
        if hidden:
            overrides["hidden"] = hidden
        if epochs is not None:
            overrides["epochs"] = epochs
        overrides["warmup_epochs"] = DEFAULT_WARMUP_EPOCHS if warmup_epochs is None else warmup_epochs
        if n_train:
            overrides.update(n_train=n_train, n_val=max(1, n_train // 5), lm_batch=min(n_train, 4000))
        model_path, training = _train(arm, budget_s, seed, overrides, progress, out)
        timings["train_s"] = time.monotonic() - t0
    else:
        try:
            check_model_arm(load_model(model_path), arm.name, arm.hash)
        except ModelFileError as exc:
            raise BuildError(str(exc)) from exc
        model_path = Path(model_path)
    t1 = time.monotonic()
    accuracy = measure_accuracy(arm, model_path)
    timings["verify_s"] = time.monotonic() - t1
    write_image(out, image_files_for(arm, model_path, accuracy, "armctl build"))
    t2 = time.monotonic()
    twin = c_twin_check(arm, out, model_path)
    timings["c_twin_s"] = time.monotonic() - t2
    accuracy["c_twin"] = twin
    # the C twin's verdict belongs in the manifest too: write it once more with it
    files = image_files_for(arm, model_path, accuracy, "armctl build")
    write_image(out, files)
    timings["total_s"] = time.monotonic() - t0
    import json

    return BuildResult(out, json.loads(files["manifest.json"]), model_path, timings, training)
