"""Figures like the paper's 4-7, and error maps, as PNG files (matplotlib, Agg backend).

- ``workspace``: the action area, FK of joint-uniform joints, front (x-z), side (y-z) and
  top (x-y) views, with the 7 test points (paper figures 4-6).
- ``points``: the 7 test points in 3D, desired as circles and reached as asterisks
  (paper figure 7), reached by the model.
- ``errors``: a histogram of the model's tip error on held-out targets, and the error over
  the workspace (radial distance vs height, coloured by error; and the top view).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ik_net.arm import Arm
from ik_net.data import held_out_targets
from ik_net.model import IKModel
from ik_net.paper import paper_errors_mm, paper_targets_m

FIGURES = ("workspace", "points", "errors")
PLOT_SEED = 11


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    return plt


def plot_workspace(arm: Arm, out_dir: Path, n: int = 5000) -> Path:
    plt = _pyplot()
    cloud_cm = held_out_targets(arm, n, PLOT_SEED).p_m * 100
    pts_cm = paper_targets_m() * 100
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    views = (("front (x-z)", 0, 2), ("side (y-z)", 1, 2), ("top (x-y)", 0, 1))
    for ax, (title, i, j) in zip(axes, views, strict=True):
        ax.scatter(cloud_cm[:, i], cloud_cm[:, j], s=1, c="tab:blue", alpha=0.3, label="reachable (FK)")
        ax.scatter(pts_cm[:, i], pts_cm[:, j], s=40, c="tab:red", marker="o", label="test points")
        for k, p in enumerate(pts_cm):
            ax.annotate(str(k + 1), (p[i], p[j]), textcoords="offset points", xytext=(4, 4))
        ax.set_title(f"Action area, {title}")
        ax.set_xlabel("xyz"[i] + " (cm)")
        ax.set_ylabel("xyz"[j] + " (cm)")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"{arm.name}: {n} random joint configurations inside the limits")
    fig.tight_layout()
    return _save(fig, plt, out_dir / "workspace.png")


def plot_points(arm: Arm, model: IKModel, out_dir: Path) -> Path:
    plt = _pyplot()
    targets = paper_targets_m()
    reached = arm.fk(model.predict(targets))
    err_mm = np.linalg.norm(reached - targets, axis=1) * 1e3
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    t, r = targets * 100, reached * 100
    ax.scatter(t[:, 0], t[:, 1], t[:, 2], s=90, facecolors="none", edgecolors="tab:blue", label="desired")
    ax.scatter(r[:, 0], r[:, 1], r[:, 2], s=70, c="tab:red", marker="*", label="reached (ANN)")
    for k, p in enumerate(t):
        ax.text(p[0], p[1], p[2], f"  {k + 1}: {err_mm[k]:.2f} mm", fontsize=8)
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z (cm)")
    ax.legend()
    ax.set_title(
        f"Test points: mean {err_mm.mean():.2f} mm, max {err_mm.max():.2f} mm "
        f"(paper {paper_errors_mm().mean():.2f} / {paper_errors_mm().max():.2f})\nmodel {model.hash}"
    )
    return _save(fig, plt, out_dir / "points.png")


def plot_errors(arm: Arm, model: IKModel, out_dir: Path, n: int = 5000) -> list[Path]:
    plt = _pyplot()
    targets = held_out_targets(arm, n, PLOT_SEED).p_m
    err_mm = np.linalg.norm(arm.fk(model.predict(targets)) - targets, axis=1) * 1e3
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.hist(err_mm, bins=80, color="tab:blue")
    for q, style in ((0.5, "--"), (0.99, ":")):
        v = float(np.quantile(err_mm, q))
        ax.axvline(v, color="k", linestyle=style, label=f"p{int(q * 100)} = {v:.3f} mm")
    ax.axvline(err_mm.mean(), color="tab:red", label=f"mean = {err_mm.mean():.3f} mm")
    ax.set_xlabel("tip error (mm)")
    ax.set_ylabel("targets")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title(f"ANN tip error on {n} held-out targets (max {err_mm.max():.2f} mm), model {model.hash}")
    hist = _save(fig, plt, out_dir / "error_hist.png")

    r_cm = np.hypot(targets[:, 0], targets[:, 1]) * 100
    order = np.argsort(err_mm)  # worst drawn last, on top
    fig, axes = plt.subplots(1, 2, figsize=(14, 6))
    vmax = float(np.quantile(err_mm, 0.99))
    sc = axes[0].scatter(r_cm[order], targets[order, 2] * 100, c=err_mm[order], s=4, cmap="viridis", vmax=vmax)
    axes[0].set_xlabel("radial distance sqrt(x^2 + y^2) (cm)")
    axes[0].set_ylabel("z (cm)")
    axes[0].set_title("error over the arm's vertical plane")
    axes[1].scatter(targets[order, 0] * 100, targets[order, 1] * 100, c=err_mm[order], s=4, cmap="viridis", vmax=vmax)
    axes[1].set_xlabel("x (cm)")
    axes[1].set_ylabel("y (cm)")
    axes[1].set_title("error, top view")
    for ax in axes:
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    fig.colorbar(sc, ax=axes, label="tip error (mm, clipped at p99)")
    emap = _save(fig, plt, out_dir / "error_map.png")
    return [hist, emap]


def _save(fig, plt, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_plots(what: str, arm: Arm, model: IKModel | None, out_dir: Path, n: int = 5000) -> list[Path]:
    """Write the figure(s) named by `what` (a FIGURES name or "all"); returns the paths."""
    names = FIGURES if what == "all" else (what,)
    written: list[Path] = []
    for name in names:
        if name == "workspace":
            written.append(plot_workspace(arm, out_dir, n))
        elif name in ("points", "errors"):
            if model is None:
                raise ValueError(f"plot {name!r} needs a model")
            written += [plot_points(arm, model, out_dir)] if name == "points" else plot_errors(arm, model, out_dir, n)
        else:
            raise ValueError(f"unknown plot {name!r}: expected one of {', '.join(FIGURES)} or all")
    return written
