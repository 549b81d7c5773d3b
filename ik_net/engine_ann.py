"""The `ann` IK engine: the trained network in float64 numpy (no torch needed).

``solve(arm, targets_m, pitch_rad=None, model_path=None)`` runs ``IKModel.predict`` on the
targets and judges the joints with the float64 forward kinematics (``ik_net.ik_result``).

Position only: the network maps (x, y, z) to 4 joints and chooses the tool pitch itself
(the posture it was trained to prefer), so a requested pitch cannot be honoured. Asking
for one is an error (`AnnPitchError`), never a silently ignored argument.

``reachable`` is the project's one definition (``ik_net.ik_result``: inside the limits and
within 0.01 mm). The raw network is an approximation (shipped model: about 0.1 to 0.3 mm, see
docs/ANN.md), so most of its answers are not "reachable" by that bar even for targets well
inside the workspace; ``error_m`` carries the real distance. The ``fixed`` and ``firmware``
engines refine the network's answer and do meet it.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ik_net.arm import Arm
from ik_net.ik_result import IKResult, as_targets, make_result
from ik_net.model import IKModel, check_model_arm, load_model, resolve_model_path

ENGINE = "ann"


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
    return make_result(arm, ENGINE, targets, q, None)
