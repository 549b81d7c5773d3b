"""IK engine registry: a name picks a solver, imported only when it is used.

Every engine is a function ``solve(arm, targets_m (N, 3), pitch_rad (N,) or None, **options)
-> IKResult`` (ik_net.ik_result). To add one, add a ``name: "module:function"`` entry here;
a missing module or a broken import only breaks that engine, with a one-line message.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import numpy as np

from ik_net.arm import Arm
from ik_net.ik_result import IKResult

ENGINES: dict[str, str] = {
    "analytic": "ik_net.ik_analytic:solve",  # closed form, pitch searched (exact, float64)
    "dls": "ik_net.ik_dls:solve",  # damped least squares with limit freezing and restarts
    "ann": "ik_net.engine_ann:solve",  # the trained network, float64
    "fixed": "ik_net.engine_fixed:solve",  # the firmware's fixed-point network (+ refinement)
    "firmware": "ik_net.engine_fixed:solve_firmware",  # through the simulated firmware
}
DEFAULT_ENGINE = "analytic"
MODEL_ENGINES = frozenset({"ann", "fixed", "firmware"})  # the ones that run a trained model (model_path=)

Solver = Callable[..., IKResult]


class EngineError(ValueError):
    """An unknown engine name, or an engine whose code cannot be imported."""


def engine_names() -> list[str]:
    return list(ENGINES)


def get_engine(name: str) -> Solver:
    """Resolve an engine name to its solve function (importing its module now)."""
    if name not in ENGINES:
        raise EngineError(f"unknown engine {name!r} (known: {', '.join(ENGINES)})")
    module_name, _, func_name = ENGINES[name].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:  # not written yet, or a dependency (e.g. torch) missing
        raise EngineError(f"engine {name!r} is not available: {exc}") from exc
    func = getattr(module, func_name, None)
    if not callable(func):
        raise EngineError(f"engine {name!r} is not available: {module_name} has no {func_name}()")
    return func


def solve(
    arm: Arm,
    targets_m: np.ndarray,
    pitch_rad: np.ndarray | None = None,
    engine: str = DEFAULT_ENGINE,
    **options,
) -> IKResult:
    """Solve IK with the named engine."""
    return get_engine(engine)(arm, targets_m, pitch_rad, **options)
