"""IK part of the performance suite: every engine, per target and batched, on the SAME targets.

Targets: ``ik_net.data.held_out_targets(arm, N, seed)`` (reachable, from random joints inside
the limits). Every engine sees a prefix of that one list. Position only. Iterative solvers
start from the middle of every joint range ("mid-range seed"). Success = tip within 1 mm.

Two timings per engine, each the median over R repeats with its min..max spread:

- ``per_target_us``: one target per call, as an application solving one target at a time
  calls it (for the C twin: one ctypes call with int32 micrometres in, millidegrees out).
  Measured on the first n targets, n picked from a short pilot so each repeat costs about
  ``budget_s`` (fast engines get all N).
- ``batch_targets_per_s``: all N targets in one call, for the engines that take a batch.

Accuracy (``mean_mm``, ``max_mm``, ``success_pct``, ``within_limits_pct``) always comes from
the float64 forward kinematics of the joints the engine returned, on the targets it was timed
on (``n_targets``): all N for batch engines, the per-target prefix otherwise.

Third-party libraries (ikpy, roboticstoolbox-python) and engines that are not there yet are
skipped with the reason. ``fast_ann_numpy_*`` rows are measurements of *ideas* for making
``IKModel.predict`` faster (float32, fused head); they are not an engine anyone runs.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armctl.bench.common import Results, Stat, fmt_num, fmt_stat, time_repeats

SUCCESS_MM = 1.0
TARGET_SEED = 9  # held_out_targets stream for the bench (never a training stream)


class Skip(Exception):
    """An engine that cannot run here (not installed, not landed); the message says why."""


@dataclass
class Engine:
    key: str  # JSON key segment: ik.<key>.<figure>
    label: str  # table label
    # One target per call: prepare (untimed) -> inputs, call (timed) one input, decode -> (n, 4) rad.
    prepare: Callable[[np.ndarray], list] | None = None
    call: Callable[[Any], Any] | None = None
    decode: Callable[[list], np.ndarray] | None = None
    # All targets in one call: batch_prepare (untimed), batch (timed), batch_decode -> (N, 4) rad.
    batch_prepare: Callable[[np.ndarray], Any] | None = None
    batch: Callable[[Any], Any] | None = None
    batch_decode: Callable[[Any], np.ndarray] | None = None
    max_per_target: int | None = None  # cap on the per-target prefix (None: up to N)
    note: str = ""
    bits: Callable[[Any], np.ndarray] | None = None  # raw integer outputs -> (n, 4) int64 for bit checks


@dataclass
class IkConfig:
    arm_name: str = "paper4dof"
    n: int = 10_000
    repeats: int = 5
    budget_s: float = 1.0  # per engine per repeat for the per-target loop
    min_per_target: int = 20
    max_per_target_batchable: int = 2_000
    quick: bool = False
    model_path: str | None = None  # the network engines' model (None: the shipped default)
    image: str | None = None  # the firmware image of the firmware_py engine (None: found by arm hash)


# -- engines ----------------------------------------------------------------------------------


def _registry_engine(arm, name: str, key: str, label: str, note: str = "", max_pt: int | None = None,
                     model_path: str | None = None) -> Engine:
    """An engine of ik_net.engines, called as a user calls it (IKResult out)."""
    from ik_net.engines import EngineError, get_engine

    try:
        engine = get_engine(name)
    except EngineError as exc:
        raise Skip(str(exc)) from exc

    def solve(arm, t):
        return engine(arm, t, None, model_path=model_path) if model_path else engine(arm, t)

    try:  # a probe, so a missing model or table file is a skip with its message, not a crash
        solve(arm, np.array([arm.fk(0.5 * (arm.lower_rad + arm.upper_rad))]))
    except (ImportError, FileNotFoundError, ValueError) as exc:
        raise Skip(f"engine {name!r} cannot run: {type(exc).__name__}: {exc}") from exc
    return Engine(
        key,
        label,
        prepare=lambda t: [row[None, :] for row in t],
        call=lambda t1: solve(arm, t1).joints_rad[0],
        decode=np.array,
        batch_prepare=lambda t: t,
        batch=lambda t: solve(arm, t).joints_rad,
        batch_decode=lambda q: q,
        max_per_target=max_pt,
        note=note,
    )


def _compiled_engine(arm, name: str, label: str, note: str) -> Engine:
    """A registry engine whose kernels numba compiles on first use (then cached on disk): the
    probe call pays that outside the timings, and the note says how long it took."""
    t0 = time.perf_counter()
    eng = _registry_engine(arm, name, name, label, note)
    eng.note += f"; numba, first call {time.perf_counter() - t0:.1f} s (compile or cache load, untimed)"
    return eng


def engine_analytic(arm, cfg: IkConfig) -> Engine:
    return _compiled_engine(arm, "analytic", "analytic (ik_net, float64)", "closed form, pitch searched")


def engine_dls(arm, cfg: IkConfig) -> Engine:
    return _compiled_engine(arm, "dls", "dls (ik_net, float64)", "limit freezing + restarts")


def _lean_fk_jacobian(dh: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One target: the DH chain with 4x4 numpy matrices, as a user writes it in a few lines."""
    t = np.eye(4)
    origins, axes = [], []
    for (th0, d, a, al), qi in zip(dh, q, strict=True):
        origins.append(t[:3, 3])
        axes.append(t[:3, 2])
        ct, st, ca, sa = math.cos(qi + th0), math.sin(qi + th0), math.cos(al), math.sin(al)
        t = t @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]])
    tip = t[:3, 3]
    return tip, np.cross(np.array(axes), tip - np.array(origins)).T


NUMPY_DLS_LAMBDA_M = 0.003
NUMPY_DLS_TOL_M = 1e-7
NUMPY_DLS_ITERS = 100


def numpy_dls_one(arm, target: np.ndarray) -> np.ndarray:
    """The textbook loop: dq = J^T (J J^T + l^2 I)^-1 e, clamp to the limits, mid-range seed."""
    lo, hi, dh = arm.lower_rad, arm.upper_rad, arm.dh
    q = 0.5 * (lo + hi)
    damp = NUMPY_DLS_LAMBDA_M**2 * np.eye(3)
    for _ in range(NUMPY_DLS_ITERS):
        p, jac = _lean_fk_jacobian(dh, q)
        e = target - p
        if e @ e < NUMPY_DLS_TOL_M**2:
            break
        q = np.clip(q + jac.T @ np.linalg.solve(jac @ jac.T + damp, e), lo, hi)
    return q


def numpy_dls_batch(arm, targets: np.ndarray) -> np.ndarray:
    """The same loop vectorised over targets with Arm.fk_poses; converged targets drop out."""
    lo, hi = arm.lower_rad, arm.upper_rad
    q = np.tile(0.5 * (lo + hi), (len(targets), 1))
    damp = NUMPY_DLS_LAMBDA_M**2 * np.eye(3)
    active = np.arange(len(targets))
    for _ in range(NUMPY_DLS_ITERS):
        frames = arm.fk_poses(q[active])
        tip, z, o = frames[:, -1, :3, 3], frames[:, :-1, :3, 2], frames[:, :-1, :3, 3]
        e = targets[active] - tip
        moving = np.einsum("ij,ij->i", e, e) >= NUMPY_DLS_TOL_M**2
        active, e = active[moving], e[moving]
        if active.size == 0:
            break
        jac = np.swapaxes(np.cross(z[moving], (tip[moving])[:, None, :] - o[moving]), -1, -2)
        step = np.linalg.solve(jac @ np.swapaxes(jac, -1, -2) + damp, e[..., None])[..., 0]
        q[active] = np.clip(q[active] + np.einsum("nji,nj->ni", jac, step), lo, hi)
    return q


def engine_numpy_dls(arm, cfg: IkConfig) -> Engine:
    return Engine(
        "numpy_dls",
        "plain numpy DLS (reference)",
        prepare=list,
        call=lambda t: numpy_dls_one(arm, t),
        decode=np.array,
        batch_prepare=lambda t: t,
        batch=lambda t: numpy_dls_batch(arm, t),
        batch_decode=lambda q: q,
        note=f"clamped, lambda {NUMPY_DLS_LAMBDA_M * 1e3:g} mm, <= {NUMPY_DLS_ITERS} it",
    )


def _default_model(arm, cfg: IkConfig):
    from ik_net.model import ModelFileError, check_model_arm, load_model

    try:
        model = load_model(cfg.model_path)
        check_model_arm(model, arm.name, arm.hash)
    except ModelFileError as exc:
        raise Skip(f"no usable default model: {exc}") from exc
    return model


def engine_ann_numpy(arm, cfg: IkConfig) -> Engine:
    model = _default_model(arm, cfg)
    return Engine(
        "ann_numpy",
        "ann float64 numpy (IKModel.predict)",
        prepare=lambda t: [row[None, :] for row in t],
        call=lambda t1: model.predict(t1)[0],
        decode=np.array,
        batch_prepare=lambda t: t,
        batch=model.predict,
        batch_decode=lambda q: q,
        note="-".join(str(s) for s in [3, *model.hidden_sizes, arm.dof]) + f" {model.activation}",
    )


def _torch_engine(arm, cfg: IkConfig, dtype_name: str) -> Engine:
    try:
        import torch
    except ImportError as exc:
        raise Skip(f"torch not installed ({exc})") from exc
    from ik_net.nets import IKNet

    model = _default_model(arm, cfg)
    dtype = getattr(torch, dtype_name)
    net = IKNet.from_ikmodel(model).to(dtype).eval()
    # One intra-op thread: on this 2-core machine torch's 2-thread pool turns a 3,000-element
    # tanh from 5 us into ~12 ms whenever the other core is busy; one target per call never
    # gains from threads anyway.
    torch.set_num_threads(1)

    def run(t: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return net(torch.from_numpy(t)).numpy()

    return Engine(
        "ann_torch" if dtype_name == "float64" else f"ann_torch_{dtype_name}",
        f"ann torch {dtype_name} (IKNet)",
        prepare=lambda t: [np.ascontiguousarray(row[None, :], dtype=dtype_name) for row in t],
        call=lambda t1: run(t1)[0],
        decode=lambda out: np.array(out, dtype=float),
        batch_prepare=lambda t: np.ascontiguousarray(t, dtype=dtype_name),
        batch=run,
        batch_decode=lambda q: np.asarray(q, dtype=float),
        note=f"torch {torch.__version__}, 1 thread, inference_mode",
    )


def engine_ann_torch(arm, cfg: IkConfig) -> Engine:
    return _torch_engine(arm, cfg, "float64")


def engine_ann_torch_f32(arm, cfg: IkConfig) -> Engine:
    return _torch_engine(arm, cfg, "float32")


def fast_ann_predict(model, dtype: str = "float32") -> Callable[[np.ndarray], np.ndarray]:
    """An idea for IKModel.predict, measured here only: weights pre-cast to `dtype`, the input
    normalisation folded into the first layer, the bounded head's (tanh + 1) / 2 as a
    0.5 * tanh(z) with the offsets folded, in-place tanh (no temporaries per layer), and
    C-contiguous transposed weights (see `predict_contiguous`)."""
    scale = 2.0 / (model.in_max_m - model.in_min_m)
    shift = -2.0 * model.in_min_m / (model.in_max_m - model.in_min_m) - 1.0
    w0 = model.weights[0] * scale[None, :]
    b0 = model.biases[0] + model.weights[0] @ shift
    ws = [w0, *model.weights[1:]]
    bs = [b0, *model.biases[1:]]
    wt = [np.ascontiguousarray(w.T, dtype=dtype) for w in ws]
    bt = [np.asarray(b, dtype=dtype) for b in bs]
    half = (0.5 * (model.upper_rad - model.lower_rad)).astype(dtype)
    mid = (0.5 * (model.upper_rad + model.lower_rad)).astype(dtype)
    act_inplace = {"tanh": lambda h: np.tanh(h, out=h), "relu": lambda h: np.maximum(h, 0, out=h)}[model.activation]

    def predict(p_m: np.ndarray) -> np.ndarray:
        h = np.asarray(p_m, dtype=dtype)
        for w, b in zip(wt[:-1], bt[:-1], strict=True):
            h = h @ w
            h += b
            act_inplace(h)
        z = h @ wt[-1]
        z += bt[-1]
        np.tanh(z, out=z)
        z *= half
        z += mid
        return z

    return predict


def _engine_fast_ann(arm, cfg: IkConfig, dtype: str) -> Engine:
    model = _default_model(arm, cfg)
    predict = fast_ann_predict(model, dtype)
    return Engine(
        f"fast_ann_numpy_{dtype}",
        f"idea: fused ann numpy {dtype}",
        batch_prepare=lambda t: np.ascontiguousarray(t, dtype=dtype),
        batch=predict,
        batch_decode=lambda q: np.asarray(q, dtype=float),
        note="not an engine: a proposal for IKModel.predict",
    )


def engine_fast_ann_f64(arm, cfg: IkConfig) -> Engine:
    return _engine_fast_ann(arm, cfg, "float64")


def engine_fast_ann_f32(arm, cfg: IkConfig) -> Engine:
    return _engine_fast_ann(arm, cfg, "float32")


def predict_contiguous(model) -> Callable[[np.ndarray], np.ndarray]:
    """IKModel.predict with one change: `h @ Wt` on a C-contiguous copy of W.T made once,
    instead of `h @ w.T` on a transposed view. Measured here at N = 10,000: the matmuls
    alone go from 0.17 to 10 M targets/s (the view takes a far slower path in OpenBLAS)."""
    act = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}[model.activation]
    wt = [np.ascontiguousarray(w.T) for w in model.weights]

    def predict(p_m: np.ndarray) -> np.ndarray:
        h = model.normalise(np.asarray(p_m, dtype=float))
        for w, b in zip(wt[:-1], model.biases[:-1], strict=True):
            h = act(h @ w + b)
        z = h @ wt[-1] + model.biases[-1]
        return model.lower_rad + (model.upper_rad - model.lower_rad) * 0.5 * (np.tanh(z) + 1.0)

    return predict


def engine_ann_numpy_contig(arm, cfg: IkConfig) -> Engine:
    model = _default_model(arm, cfg)
    return Engine(
        "ann_numpy_contig",
        "idea: IKModel.predict, contiguous W.T",
        batch_prepare=lambda t: t,
        batch=predict_contiguous(model),
        batch_decode=lambda q: q,
        note="not an engine: the smallest change to IKModel.predict",
    )


# -- integer engines: pure-Python firmware, vectorised, C twin ---------------------------------

MDEG_PER_RAD = 180_000.0 / math.pi


def targets_um(targets_m: np.ndarray) -> np.ndarray:
    """Metres -> int32 micrometres, rounded to nearest: what the host puts on the wire."""
    return np.rint(np.asarray(targets_m) * 1e6).astype(np.int64)


def mdeg_to_rad(joints_mdeg: np.ndarray) -> np.ndarray:
    return np.asarray(joints_mdeg, dtype=float) / MDEG_PER_RAD


def engine_fixed(arm, cfg: IkConfig) -> Engine:
    return _registry_engine(arm, "fixed", "fixed", "fixed (registry, pure Python)", "network only", max_pt=None,
                            model_path=cfg.model_path)


def engine_firmware(arm, cfg: IkConfig) -> Engine:
    return _registry_engine(arm, "firmware", "firmware", "firmware (registry, pure Python)", "network + refinement",
                            model_path=cfg.model_path)


def _firmware_solver(arm, cfg: IkConfig):
    """The firmware's own IkSolver (firmware_sim/firmware/ik/solver.py) over the arm's
    firmware image (``cfg.image``, else the shipped or cached one for the arm's hash)."""
    from firmware_sim.firmware.ik.solver import IkSolver
    from firmware_sim.firmware.image import ImageFault
    from firmware_sim.images import find_image, load_image_dir

    path = cfg.image or find_image(arm.hash)
    if path is None:
        raise Skip(f"no firmware image for arm {arm.name!r} (`armctl build --arm {arm.source}`)")
    try:
        img, _ = load_image_dir(path, arm_hash=arm.hash)
    except ImageFault as exc:
        raise Skip(str(exc)) from exc
    return IkSolver(img.tables, img.arm)


def engine_firmware_py(arm, cfg: IkConfig) -> Engine:
    solver = _firmware_solver(arm, cfg)

    def call(t: tuple[int, int, int]) -> tuple[int, int, int, int]:
        return solver.solve(*t).joints_mdeg

    return Engine(
        "firmware_py",
        "firmware IkSolver (pure Python ints)",
        prepare=lambda t: [tuple(int(v) for v in row) for row in targets_um(t)],
        call=call,
        decode=lambda out: mdeg_to_rad(np.array(out)),
        bits=lambda out: np.array(out, dtype=np.int64),
        note="the firmware's own code",
    )


def engine_fixed_vec(arm, cfg: IkConfig) -> Engine:
    try:
        from ik_net.fixed_vec import VecSolver
    except ImportError as exc:
        raise Skip(f"ik_net.fixed_vec not landed: {exc}") from exc
    fw = _firmware_solver(arm, cfg)  # the same image tables and arm constants
    vec = VecSolver(fw.tables, fw.arm)

    def run(t_um: np.ndarray) -> np.ndarray:
        return vec.solve(t_um)[1]

    return Engine(
        "fixed_vec",
        "firmware vectorised ints (numpy)",
        prepare=lambda t: [row[None, :] for row in targets_um(t)],
        call=lambda t1: run(t1)[0],
        decode=lambda out: mdeg_to_rad(np.array(out)),
        batch_prepare=targets_um,
        batch=run,
        batch_decode=mdeg_to_rad,
        bits=lambda out: np.asarray(out, dtype=np.int64),
        max_per_target=5_000,
        note="ik_net.fixed_vec.VecSolver",
    )


def build_c_twin(arm_name: str) -> Path:
    """`armctl export --c DIR`, then cc -O2 -shared -fPIC into a cache dir keyed by the source."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        raise Skip("no C compiler (cc/gcc) on PATH")
    with tempfile.TemporaryDirectory(prefix="armik_") as tmp:
        armctl = [sys.executable, "-m", "armctl.cli.main"]
        proc = subprocess.run(
            [*armctl, "export", "--arm", arm_name, "--c", tmp], capture_output=True, text=True, timeout=120
        )
        src = Path(tmp) / "armik.c"
        if proc.returncode != 0 or not src.exists():
            msg = (proc.stderr or proc.stdout).strip().splitlines()
            raise Skip(f"`armctl export --c` failed: {msg[-1] if msg else 'no armik.c written'}")
        digest = hashlib.sha256(src.read_bytes() + (Path(tmp) / "armik.h").read_bytes()).hexdigest()[:16]
        cache = _cache_dir() / digest
        lib = cache / "armik.so"
        if not lib.exists():
            cache.mkdir(parents=True, exist_ok=True)
            for name in ("armik.c", "armik.h"):
                shutil.copy(Path(tmp) / name, cache / name)
            part = cache / f"armik.so.{os.getpid()}.tmp"  # unique: parallel benches may build at once
            cmd = [cc, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(part), str(cache / "armik.c")]
            built = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
            if built.returncode != 0:
                raise Skip(f"compiling the C twin failed: {built.stderr.strip()[:200]}")
            os.replace(part, lib)
    return lib


def _cache_dir() -> Path:
    """~/.cache/armsim/c_twin (XDG_CACHE_HOME honoured), or a temp dir where that is read-only."""
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armsim" / "c_twin"
    try:
        base.mkdir(parents=True, exist_ok=True)
        probe = base / f".probe{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        return base
    except OSError:
        return Path(tempfile.gettempdir()) / f"armsim_c_twin_{os.getuid()}"


def engine_c_twin(arm, cfg: IkConfig) -> Engine:
    lib = ctypes.CDLL(str(build_c_twin(arm.name)))
    fn = lib.armik_solve
    fn.argtypes = [ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_int32)]
    fn.restype = ctypes.c_int
    target = (ctypes.c_int32 * 3)()
    joints = (ctypes.c_int32 * 4)()

    def call(t: tuple[int, int, int]) -> tuple[int, int, int, int]:
        target[0], target[1], target[2] = t
        fn(target, joints)
        return tuple(joints)

    return Engine(
        "c_twin",
        "C twin via ctypes (cc -O2)",
        prepare=lambda t: [tuple(int(v) for v in row) for row in targets_um(t)],
        call=call,
        decode=lambda out: mdeg_to_rad(np.array(out)),
        bits=lambda out: np.array(out, dtype=np.int64),
        note="one ctypes call per target",
    )


# -- third-party libraries ----------------------------------------------------------------------


def _ikpy_engine(arm, cfg: IkConfig, variant: str) -> Engine:
    try:
        import ikpy
        from ikpy.chain import Chain
    except ImportError as exc:
        raise Skip(f"ikpy not installed (pip install -e '.[bench]'): {exc}") from exc
    from ik_net.urdf import to_urdf

    with tempfile.TemporaryDirectory(prefix="armurdf_") as tmp:
        path = Path(tmp) / f"{arm.name}.urdf"
        path.write_text(to_urdf(arm))
        mask = [False] + [True] * arm.dof + [False]  # base and tool links are fixed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            chain = Chain.from_urdf_file(str(path), base_elements=["base_link"], active_links_mask=mask)
    seed = np.zeros(len(chain.links))
    seed[1 : 1 + arm.dof] = 0.5 * (arm.lower_rad + arm.upper_rad)
    kwargs = {
        "least_squares": {},
        "dogbox": {"optimizer_kwargs": {"method": "dogbox"}},
        "scalar": {"optimizer": "scalar"},
    }[variant]

    def call(t: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return chain.inverse_kinematics(t, initial_position=seed, **kwargs)[1 : 1 + arm.dof]

    label = {"least_squares": "default (least_squares trf)", "dogbox": "least_squares dogbox", "scalar": "scalar (L-BFGS-B)"}
    return Engine(
        "ikpy" if variant == "least_squares" else f"ikpy_{variant}",
        f"ikpy {ikpy.__version__} {label[variant]}",
        prepare=list,
        call=call,
        decode=np.array,
        max_per_target=200,
        note="from our URDF",
    )


def engine_ikpy(arm, cfg: IkConfig) -> Engine:
    return _ikpy_engine(arm, cfg, "least_squares")


def engine_ikpy_dogbox(arm, cfg: IkConfig) -> Engine:
    return _ikpy_engine(arm, cfg, "dogbox")


def engine_ikpy_scalar(arm, cfg: IkConfig) -> Engine:
    return _ikpy_engine(arm, cfg, "scalar")


RTB_TOL_M2 = 1e-12


def rtb_robot(arm):
    """Our DH table as a roboticstoolbox DHRobot (standard DH, offsets and limits included)."""
    import roboticstoolbox as rtb

    links = [
        rtb.RevoluteDH(d=j.d_m, a=j.a_m, alpha=j.alpha_rad, offset=j.theta_offset_rad, qlim=[j.lower_rad, j.upper_rad])
        for j in arm.joints
    ]
    return rtb.DHRobot(links, name=arm.name)


def engine_rtb(arm, cfg: IkConfig) -> Engine:
    return _rtb_engine(arm, RTB_TOL_M2)


def engine_rtb_default_tol(arm, cfg: IkConfig) -> Engine:
    return _rtb_engine(arm, None)


def _rtb_engine(arm, tol: float | None) -> Engine:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb
    except ImportError as exc:
        raise Skip(f"roboticstoolbox-python not installed (pip install -e '.[bench]'): {exc}") from exc
    ets = rtb_robot(arm).ets()
    q0 = 0.5 * (arm.lower_rad + arm.upper_rad)
    mask = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])  # position only
    # rtb stops at E = 0.5 e^T e < tol (metres^2); its default 1e-6 is |e| ~ 1.4 mm, which
    # leaves ~10 % of targets over 1 mm. 1e-12 is |e| ~ 1.4 um, firmware-class accuracy.
    opts = {} if tol is None else {"tol": tol}

    def prepare(t: np.ndarray) -> list[np.ndarray]:
        poses = []
        for row in t:
            pose = np.eye(4)
            pose[:3, 3] = row
            poses.append(pose)
        return poses

    def call(pose: np.ndarray) -> np.ndarray:
        return ets.ik_LM(pose, q0=q0, mask=mask, joint_limits=True, **opts).q

    return Engine(
        "rtb_ik_lm" if tol is not None else "rtb_ik_lm_default_tol",
        f"roboticstoolbox {rtb.__version__} ets.ik_LM (C++)" + ("" if tol is not None else " default tol"),
        prepare=prepare,
        call=call,
        decode=np.array,
        note=f"from our DH table, tol {'1e-6 (default)' if tol is None else f'{tol:g}'} m^2",
    )


ENGINES: list[Callable[..., Engine]] = [
    engine_analytic,
    engine_dls,
    engine_numpy_dls,
    engine_ann_numpy,
    engine_ann_numpy_contig,
    engine_fast_ann_f64,
    engine_fast_ann_f32,
    engine_ann_torch,
    engine_ann_torch_f32,
    engine_fixed,
    engine_firmware,
    engine_firmware_py,
    engine_fixed_vec,
    engine_c_twin,
    engine_ikpy,
    engine_ikpy_dogbox,
    engine_ikpy_scalar,
    engine_rtb,
    engine_rtb_default_tol,
]


QUICK_SKIP = {"ikpy_scalar": "about 0.2 s per solve: full run only (or --engines ikpy_scalar)"}


def engine_names() -> list[str]:
    """Names for `armctl bench --engines` (the factories below, without `engine_`)."""
    return [f.__name__.removeprefix("engine_") for f in ENGINES]


# -- measuring -----------------------------------------------------------------------------------


def _per_target_count(eng: Engine, targets: np.ndarray, cfg: IkConfig) -> int:
    """How many targets the per-target loop runs per repeat: about budget_s worth, from a pilot."""
    pilot = eng.prepare(targets[:8])
    t0 = time.perf_counter()
    eng.call(pilot[0])  # the first call pays one-time costs (imports, caches): time it alone
    cost = time.perf_counter() - t0
    if cost < 0.1 * cfg.budget_s:  # cheap: time the rest for a steadier estimate
        t0 = time.perf_counter()
        for x in pilot[1:]:
            eng.call(x)
        cost = (time.perf_counter() - t0) / (len(pilot) - 1)
    cost = max(cost, 1e-7)
    cap = eng.max_per_target or len(targets)
    if eng.batch is not None:
        cap = min(cap, cfg.max_per_target_batchable)
    return int(min(len(targets), cap, max(cfg.min_per_target, cfg.budget_s / cost)))


def measure_engine(arm, eng: Engine, targets: np.ndarray, cfg: IkConfig, res: Results) -> dict:
    """Time one engine; write its figures; return its raw outputs for the bit checks."""
    key = f"ik.{eng.key}"
    raw: dict[str, Any] = {}
    q_acc, acc_targets = None, None
    if eng.call is not None:
        n = _per_target_count(eng, targets, cfg)
        inputs = eng.prepare(targets[:n])
        stat, out = time_repeats(lambda: [eng.call(x) for x in inputs], cfg.repeats, warmup=0)
        res.put(f"{key}.per_target_us", stat.scaled(1e6 / n))
        res.put(f"{key}.per_target_n", n)
        raw["per_target"] = out
        q_acc, acc_targets = eng.decode(out), targets[:n]
    if eng.batch is not None:
        prepared = eng.batch_prepare(targets)
        stat, out = time_repeats(lambda: eng.batch(prepared), cfg.repeats, warmup=1)
        res.put(f"{key}.batch_targets_per_s", stat.inverse(len(targets)))
        raw["batch"] = out
        q_acc, acc_targets = eng.batch_decode(out), targets
    q_acc = np.asarray(q_acc, dtype=float).reshape(len(acc_targets), arm.dof)
    err_mm = np.linalg.norm(arm.fk(q_acc) - acc_targets, axis=-1) * 1e3
    res.put(f"{key}.mean_mm", float(err_mm.mean()))
    res.put(f"{key}.max_mm", float(err_mm.max()))
    res.put(f"{key}.success_pct", float(100.0 * np.mean(err_mm < SUCCESS_MM)))
    res.put(f"{key}.within_limits_pct", float(100.0 * np.mean(arm.within_limits(q_acc, tol_rad=1e-6))))
    res.put(f"{key}.n_targets", len(acc_targets))
    if eng.note:
        res.notes[key] = eng.note
    return raw


def _bits(eng: Engine, raw: dict) -> np.ndarray | None:
    if eng.bits is None:
        return None
    out = raw.get("batch") if raw.get("batch") is not None else raw.get("per_target")
    return eng.bits(out)


def check_bits(res: Results, engines: dict[str, Engine], raws: dict[str, dict]) -> None:
    """Same bits as the pure-Python firmware on the targets both solved (prefixes of one list)."""
    ref_key = "firmware_py"
    if ref_key not in raws:
        return
    ref = _bits(engines[ref_key], raws[ref_key])
    for key in ("fixed_vec", "c_twin"):
        if key not in raws:
            continue
        other = _bits(engines[key], raws[key])
        n = min(len(ref), len(other))
        same = np.array_equal(ref[:n], other[:n])
        res.put(f"ik.{key}.same_bits_as_firmware", bool(same))
        res.put(f"ik.{key}.bits_checked_n", int(n))
        if not same:
            bad = int(np.sum(np.any(ref[:n] != other[:n], axis=1)))
            res.notes[f"ik.{key}.same_bits_as_firmware"] = f"{bad} of {n} targets differ"


def run_ik_bench(cfg: IkConfig, res: Results, only: set[str] | None = None) -> None:
    from ik_net.arm import load_arm
    from ik_net.data import held_out_targets

    arm = load_arm(cfg.arm_name)
    targets = held_out_targets(arm, cfg.n, seed=TARGET_SEED).p_m
    res.put("ik.targets_n", len(targets))
    engines: dict[str, Engine] = {}
    raws: dict[str, dict] = {}
    known = engine_names()
    if only and not only <= set(known):
        raise ValueError(f"unknown IK engine {', '.join(sorted(only - set(known)))} (known: {', '.join(known)})")
    for factory in ENGINES:
        name = factory.__name__.removeprefix("engine_")
        if only and name not in only:
            continue
        if cfg.quick and name in QUICK_SKIP and not only:
            res.skip(f"ik.{name}", QUICK_SKIP[name])
            continue
        try:
            eng = factory(arm, cfg)
        except Skip as exc:
            res.skip(f"ik.{name}", str(exc))
            continue
        except Exception as exc:  # a broken engine is an error, reported, the rest still runs
            res.error(f"ik.{name}", exc)
            continue
        try:
            raws[eng.key] = measure_engine(arm, eng, targets, cfg, res)
            engines[eng.key] = eng
        except Skip as exc:
            res.skip(f"ik.{eng.key}", str(exc))
        except Exception as exc:
            res.error(f"ik.{eng.key}", exc)
    check_bits(res, engines, raws)
    res.tables.append(ik_table(res, engines))


def ik_table(res: Results, engines: dict[str, Engine]) -> tuple[str, list[str], list[list[str]]]:
    header = ["engine", "per target us [min..max]", "batch targets/s [min..max]", "mean mm", "max mm", "ok<1mm %", "n"]
    rows = []
    for key, eng in engines.items():
        k = f"ik.{key}"
        batch = fmt_stat(res, f"{k}.batch_targets_per_s") if eng.batch else "(one per call)"
        rows.append(
            [
                eng.label,
                fmt_stat(res, f"{k}.per_target_us") if eng.call else "-",
                batch,
                fmt_num(res.get(f"{k}.mean_mm")),
                fmt_num(res.get(f"{k}.max_mm")),
                fmt_pct(res.get(f"{k}.success_pct")),
                str(res.get(f"{k}.n_targets")),
            ]
        )
    title = f"IK engines: same {res.get('ik.targets_n')} reachable targets (position only, mid-range seed)"
    return title, header, rows


def run_firmware_cost(arm_name: str, n: int, core_hz: int, tick_hz: int, res: Results, callgrind: bool = False) -> None:
    """Estimated Cortex-M4 cycles per firmware IK solve (IkSolver.cycles, from the cost model in
    ik_net/cost_model.py) on the bench targets, and per 1 kHz control tick.

    A tick that runs a Cartesian straight-line move solves IK once per tick (the worst case
    of the trajectory code); the tick's other work (trajectory, servo output, link) is added
    where the cost model gives it (``tick_overhead_cycles``)."""
    from ik_net.arm import load_arm
    from ik_net.data import held_out_targets

    arm = load_arm(arm_name)
    try:
        solver = _firmware_solver(arm, IkConfig(arm_name=arm_name))
    except Skip as exc:
        res.skip("firmware", str(exc))
        return
    targets = targets_um(held_out_targets(arm, n, seed=TARGET_SEED).p_m)
    cycles = np.array([solver.solve(*(int(v) for v in t)).cycles for t in targets], dtype=float)
    res.put("firmware.solve_mean_cycles", float(cycles.mean()))
    res.put("firmware.solve_p99_cycles", float(np.quantile(cycles, 0.99)))
    res.put("firmware.solve_max_cycles", float(cycles.max()))
    res.put("firmware.targets_n", len(targets))
    overhead = _tick_overhead_cycles()
    if overhead is None:
        res.skip("firmware.tick_overhead_cycles", "ik_net.cost_model gives no per-tick overhead: tick = one IK solve")
        overhead = 0
    else:
        res.put("firmware.tick_overhead_cycles", overhead)
    tick = float(cycles.max()) + overhead
    res.put("firmware.tick_worst_cycles", tick)
    res.put("firmware.tick_share_pct", 100.0 * tick * tick_hz / core_hz)
    res.put("firmware.solve_mean_at_core_us", float(cycles.mean()) * 1e6 / core_hz)
    res.notes["firmware"] = f"Cortex-M4 at {core_hz / 1e6:g} MHz, {tick_hz} Hz tick, worst solve + tick overhead"
    if callgrind:
        try:
            res.put("firmware.c_twin_x86_instructions_n", c_twin_instructions(arm_name, targets[:200]))
        except Skip as exc:
            res.skip("firmware.c_twin_x86_instructions_n", str(exc))
    else:
        res.skip("firmware.c_twin_x86_instructions_n", "callgrind count only in the full run")


CALLGRIND_DRIVER = r"""
#include <stdint.h>
#include <stdio.h>
#include "armik.h"
int main(void) {
    int32_t t[3], j[4];
    long n = 0, acc = 0;
    while (scanf("%d %d %d", &t[0], &t[1], &t[2]) == 3) { acc += armik_solve(t, j) + j[0]; n++; }
    printf("%ld %ld\n", n, acc);
    return 0;
}
"""


def c_twin_instructions(arm_name: str, targets: np.ndarray) -> float:
    """x86-64 instructions per armik_solve (cc -O2), counted by valgrind's callgrind inside
    armik_solve only (--toggle-collect), averaged over the targets."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise Skip("valgrind not installed")
    lib = build_c_twin(arm_name)
    src_dir = lib.parent
    exe = src_dir / "callgrind_driver"
    if not exe.exists():
        (src_dir / "driver.c").write_text(CALLGRIND_DRIVER)
        cc = shutil.which(os.environ.get("CC", "cc")) or "cc"
        part = src_dir / f"callgrind_driver.{os.getpid()}.tmp"
        cmd = [cc, "-std=c99", "-O2", "-I", str(src_dir), "-o", str(part), str(src_dir / "driver.c"), str(src_dir / "armik.c")]
        built = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if built.returncode != 0:
            raise Skip(f"compiling the callgrind driver failed: {built.stderr.strip()[:200]}")
        os.replace(part, exe)
    with tempfile.TemporaryDirectory(prefix="callgrind_") as tmp:
        out = Path(tmp) / "cg.out"
        feed = "\n".join(f"{a} {b} {c}" for a, b, c in targets) + "\n"
        cmd = [valgrind, "--tool=callgrind", f"--callgrind-out-file={out}", "--toggle-collect=armik_solve", str(exe)]
        proc = subprocess.run(cmd, input=feed, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0 or not out.exists():
            raise Skip(f"callgrind failed: {proc.stderr.strip().splitlines()[-1:]}")
        for line in out.read_text().splitlines():
            if line.startswith(("summary:", "totals:")):
                return int(line.split()[1]) / len(targets)
    raise Skip("callgrind wrote no totals")


def _tick_overhead_cycles() -> int | None:
    """Per-tick work other than IK, if the cost model states it."""
    try:
        from ik_net import cost_model
    except ImportError:
        return None
    for name in ("TICK_OVERHEAD_CYCLES", "CYCLES_TICK_OVERHEAD", "tick_overhead_cycles"):
        v = getattr(cost_model, name, None)
        if callable(v):
            v = v()
        if isinstance(v, int | float):
            return int(v)
    return None


def fmt_pct(v: float | None) -> str:
    """Percentages never round up to 100: 99.99 stays 99.99."""
    if v is None:
        return "-"
    return "100" if v == 100.0 else f"{math.floor(v * 100) / 100:.2f}"


def _main() -> int:
    import argparse
    import json

    p = argparse.ArgumentParser(description="IK part of `armctl bench` (use `armctl bench --only ik`)")
    p.add_argument("--n", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    res = Results()
    run_ik_bench(IkConfig(n=args.n, repeats=args.repeats), res)
    print(json.dumps(res.as_json(), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(_main())


__all__ = ["IkConfig", "run_ik_bench", "run_firmware_cost", "Stat"]
