"""Arm loading (shipped and malformed files), batched FK, the Jacobian, and the torch FK."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_ANN_DEG, PAPER_OBTAINED_MM

from ik_net.arm import ArmConfigError, load_arm, shipped_arms


def test_shipped_arms_load_with_spec_geometry():
    assert {"paper4dof", "paper4dof-strict"} <= set(shipped_arms())
    for name, wrist_upper in (("paper4dof", 90.0), ("paper4dof-strict", 60.0)):
        arm = load_arm(name)
        np.testing.assert_allclose(arm.dh[:, 2], [0.0, 0.09, 0.11, 0.11])
        np.testing.assert_allclose(np.rad2deg(arm.dh[:, 3]), [90, 0, 0, 0])
        np.testing.assert_allclose(np.rad2deg(arm.upper_rad), [90, 60, 60, wrist_upper])
        np.testing.assert_allclose(arm.lower_rad, 0.0)


def test_table1_angles_reach_table2_points(arm):
    got_mm = arm.fk(np.deg2rad(PAPER_ANN_DEG)) * 1000
    assert np.max(np.abs(got_mm - PAPER_OBTAINED_MM)) < 0.1  # Table 2 is rounded to 0.1 mm


def test_fk_batched_shapes_and_spec_formula(arm):
    rng = np.random.default_rng(1)
    q = rng.uniform(arm.lower_rad, arm.upper_rad, size=(5, 7, 4))
    assert arm.fk(q).shape == (5, 7, 3)
    assert arm.fk_poses(q).shape == (5, 7, 5, 4, 4)
    t1, t2, t3, t4 = np.moveaxis(q, -1, 0)
    r = 0.09 * np.cos(t2) + 0.11 * np.cos(t2 + t3) + 0.11 * np.cos(t2 + t3 + t4)
    z = 0.09 * np.sin(t2) + 0.11 * np.sin(t2 + t3) + 0.11 * np.sin(t2 + t3 + t4)
    expected = np.stack([r * np.cos(t1), r * np.sin(t1), z], axis=-1)
    assert np.max(np.abs(arm.fk(q) - expected)) < 1e-15


@pytest.mark.parametrize("arm_name", ["paper4dof", "offset"])
def test_jacobian_matches_central_differences(arm_name, arm, offset_arm):
    a = arm if arm_name == "paper4dof" else offset_arm
    rng = np.random.default_rng(2)
    q = rng.uniform(a.lower_rad, a.upper_rad, size=(200, 4))
    jac = a.jacobian(q)
    h = 1e-6
    num = np.empty_like(jac)
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        num[..., i] = (a.fk(q + dq) - a.fk(q - dq)) / (2 * h)
    assert jac.shape == (200, 3, 4)
    assert np.max(np.abs(jac - num)) < 1e-9  # central differences: O(h^2) ~ 1e-12 plus rounding


def test_torch_fk_matches_numpy_float64(arm, offset_arm):
    torch = pytest.importorskip("torch")
    from ik_net.fk_torch import fk_torch

    rng = np.random.default_rng(3)
    for a in (arm, offset_arm):
        q = rng.uniform(a.lower_rad, a.upper_rad, size=(1000, 4))
        got = fk_torch(a, torch.as_tensor(q, dtype=torch.float64)).numpy()
        assert np.max(np.abs(got - a.fk(q))) < 1e-9


GOOD_JOINT = """
[[joint]]
name = "j"
theta_offset_deg = 0.0
d_m = 0.0
a_m = 0.1
alpha_deg = 0.0
lower_deg = 0.0
upper_deg = 60.0
max_speed_deg_s = 90.0
max_accel_deg_s2 = 450.0
home_deg = 30.0
servo = { pulse_at_lower_us = 1000, pulse_at_upper_us = 2000, direction = 1 }
"""


@pytest.mark.parametrize(
    ("edit", "key", "expected"),
    [
        (lambda t: t.replace('name = "j"\n', ""), "joint[0].name", "expected a string"),
        (lambda t: t.replace("a_m = 0.1", 'a_m = "ten"'), "joint[0].a_m", "expected an integer or a number"),
        (lambda t: t.replace("d_m = 0.0", "d_m = true"), "joint[0].d_m", "expected"),
        (lambda t: t.replace("upper_deg = 60.0", "upper_deg = -5.0"), "joint[0].upper_deg", "greater than lower_deg"),
        (lambda t: t.replace("home_deg = 30.0", "home_deg = 75.0"), "joint[0].home_deg", "within lower_deg..upper_deg"),
        (lambda t: t.replace("direction = 1", "direction = -1"), "joint[0].servo.direction", "expected 1 when"),
        (lambda t: t.replace("pulse_at_upper_us = 2000", "pulse_at_upper_us = 3000"), "joint[0].servo.pulse_at_upper_us", "400..2600"),
        (lambda t: t.replace("pulse_at_lower_us = 1000", "pulse_at_lower_us = 1000.5"), "joint[0].servo.pulse_at_lower_us", "expected an integer"),
        (lambda t: t.replace('name = "bad"\n', ""), "name", "expected a string"),
        (lambda t: t.split("[[joint]]")[0], "joint", "expected an array"),
    ],
)
def test_malformed_arm_file_names_file_key_and_expectation(tmp_path, edit, key, expected):
    path = tmp_path / "bad_arm.toml"
    path.write_text(edit('name = "bad"\n' + GOOD_JOINT))
    with pytest.raises(ArmConfigError) as info:
        load_arm(path)
    message = str(info.value)
    assert str(path) in message
    assert key in message
    assert expected in message


def test_arm_file_syntax_error_and_unknown_name(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("name = \n")
    with pytest.raises(ArmConfigError, match="broken.toml: not valid TOML"):
        load_arm(path)
    with pytest.raises(ArmConfigError, match="unknown arm 'nope'.*paper4dof"):
        load_arm("nope")
    with pytest.raises(ArmConfigError, match="missing.toml: cannot read"):
        load_arm(tmp_path / "missing.toml")
