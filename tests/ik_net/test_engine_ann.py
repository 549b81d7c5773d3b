"""The `ann` engine: numpy only, judged by float64 FK, position only."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ik_net.arm import load_arm
from ik_net.data import held_out_targets
from ik_net.engine_ann import AnnPitchError, solve
from ik_net.engines import get_engine
from ik_net.ik_result import REACH_TOL_M
from ik_net.model import ModelFileError, load_model


@pytest.fixture(scope="module")
def arm():
    return load_arm("paper4dof")


def test_solves_reachable_targets(arm):
    targets = held_out_targets(arm, 2000, seed=5).p_m
    res = solve(arm, targets)
    assert res.engine == "ann" and len(res) == 2000
    assert res.within_limits.all()
    np.testing.assert_allclose(res.position_m, arm.fk(res.joints_rad), atol=1e-15)
    np.testing.assert_allclose(res.error_m, np.linalg.norm(res.position_m - targets, axis=1))
    assert np.mean(res.error_m) < 0.5e-3
    # the project's one definition of reachable, applied to the raw network's answer
    np.testing.assert_array_equal(res.reachable, res.error_m < REACH_TOL_M)


def test_registry_resolves_ann_and_model_path(arm, tmp_path):
    model = load_model(None)
    path = model.save(tmp_path / "copy")
    targets = held_out_targets(arm, 10, seed=6).p_m
    a = get_engine("ann")(arm, targets, None, model_path=path)
    b = solve(arm, targets)
    np.testing.assert_array_equal(a.joints_rad, b.joints_rad)


def test_unreachable_target_is_flagged_not_an_error(arm):
    res = solve(arm, np.array([[1.0, 1.0, 1.0]]))  # metres away from a 31 cm arm
    assert not res.reachable[0] and res.within_limits[0] and res.error_m[0] > 1.0


def test_pitch_is_refused(arm):
    with pytest.raises(AnnPitchError, match="position only"):
        solve(arm, np.array([[0.2, 0.05, 0.15]]), pitch_rad=np.array([0.5]))
    assert issubclass(AnnPitchError, ValueError)


def test_model_for_another_arm_is_refused():
    with pytest.raises(ModelFileError, match="trained for arm"):
        solve(load_arm("paper4dof-strict"), np.array([[0.2, 0.05, 0.15]]))


def test_bad_targets(arm):
    with pytest.raises(ValueError, match="shape"):
        solve(arm, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        solve(arm, np.array([[np.nan, 0.0, 0.1]]))


def test_runs_without_torch():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import numpy as np\n"
        "from ik_net.arm import load_arm\n"
        "from ik_net.engine_ann import solve\n"
        "r = solve(load_arm(), np.array([[0.2, 0.05, 0.15]]))\n"
        "assert r.error_m[0] < 2e-3, r.error_m\n"
        "assert 'torch' not in [m for m in sys.modules if sys.modules[m] is not None]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
