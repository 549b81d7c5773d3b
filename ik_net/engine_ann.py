"""The `ann` IK engine: the trained network in float64 numpy (no torch needed).

``solve(arm, targets_m, pitch_rad=None, model_path=None)`` runs ``IKModel.predict`` on the
targets and judges the joints with the float64 forward kinematics (``ik_net.ik_result``).

Position only: the network maps (x, y, z) to 4 joints and chooses the tool pitch itself
(the posture it was trained to prefer), so a requested pitch cannot be honoured. Asking
for one is an error (`AnnPitchError`), never a silently ignored argument.

``reachable`` uses a looser tolerance than the exact engines (`ANN_REACH_TOL_M`, 2 mm): the
network is an approximation (shipped model: about 0.1 mm mean, see docs/ANN.md), and
"reachable" should still say whether the target is in the workspace, not whether a raw
network hit it to 0.01 mm. ``error_m`` always carries the real distance.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ik_net.arm import Arm
from ik_net.ik_result import IKResult, as_targets, make_result
from ik_net.model import IKModel, check_model_arm, load_model, resolve_model_path

ENGINE = "ann"
ANN_REACH_TOL_M = 2e-3


class AnnPitchError(ValueError):
    """A tool pitch was asked of the position-only network."""


@lru_cache(maxsize=8)
def _cached_model(json_path: str, mtime_ns: int) -> IKModel:
    return load_model(json_path)


def get_model(model_path: str | Path | None = None) -> IKModel:
    """Load a model (the shipped default when None), cached by path and modification time."""
    path = resolve_model_path(model_path)
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        mtime = -1  # let load_model raise its one-line ModelFileError
    return _cached_model(str(path), mtime)


def solve(
    arm: Arm,
    targets_m: np.ndarray,
    pitch_rad: np.ndarray | None = None,
    model_path: str | Path | None = None,
    model: IKModel | None = None,
) -> IKResult:
    """Joints from the network for (N, 3) targets in metres; position only (see module doc)."""
    if pitch_rad is not None:
        raise AnnPitchError(
            "the ann engine solves position only (the network picks the tool pitch); "
            "drop --pitch, or use --engine analytic or dls for a given pitch"
        )
    targets, _ = as_targets(targets_m, None)
    model = model if model is not None else get_model(model_path)
    check_model_arm(model, arm.name, arm.hash)
    q = model.predict(targets)
    return make_result(arm, ENGINE, targets, q, None, tol_m=ANN_REACH_TOL_M)
