"""Shared fixtures: the shipped arms, the paper's test points (SPEC.md) and random reachable
targets. Keep this file small; add fixtures others need here, and say so in your report."""

from __future__ import annotations

import numpy as np
import pytest

from ik_net.arm import Arm, load_arm
from ik_net.paper import PAPER_DESIRED_CM, PAPER_JOINTS_DEG, PAPER_OBTAINED_CM

# SPEC.md's paper tables (ik_net/paper.py), in mm.
PAPER_DESIRED_MM = 10 * PAPER_DESIRED_CM
PAPER_ANN_DEG = PAPER_JOINTS_DEG
PAPER_OBTAINED_MM = 10 * PAPER_OBTAINED_CM
# SPEC.md: on paper4dof-strict, points 3 and 7 (1-based) are this far from the nearest reachable point.
STRICT_UNREACHABLE_MM = {3: 23.7, 7: 7.9}


@pytest.fixture(scope="session")
def arm() -> Arm:
    return load_arm("paper4dof")


@pytest.fixture(scope="session")
def strict_arm() -> Arm:
    return load_arm("paper4dof-strict")


def random_reachable(arm: Arm, n: int = 10_000, seed: int = 20240601) -> tuple[np.ndarray, np.ndarray]:
    """(joints, targets_m): joints uniform inside the limits (fixed seed) and their FK."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.lower_rad, arm.upper_rad, size=(n, arm.dof))
    return q, arm.fk(q)


OFFSET_ARM_TOML = """
# Same structure as the paper's arm but exercising every DH term the solvers must honour:
# base height, shoulder offset, alpha1 = -90 deg, theta offsets, negative lower limits.
name = "offset-test"
description = "test arm with offsets"
[[joint]]
name = "yaw"
theta_offset_deg = 30.0
d_m = 0.05
a_m = 0.02
alpha_deg = -90.0
lower_deg = -100.0
upper_deg = 100.0
max_speed_deg_s = 90.0
max_accel_deg_s2 = 450.0
home_deg = 0.0
servo = { pulse_at_lower_us = 600, pulse_at_upper_us = 2400, direction = 1 }
[[joint]]
name = "shoulder"
theta_offset_deg = 90.0
d_m = 0.0
a_m = 0.10
alpha_deg = 0.0
lower_deg = -80.0
upper_deg = 10.0
max_speed_deg_s = 90.0
max_accel_deg_s2 = 450.0
home_deg = -40.0
servo = { pulse_at_lower_us = 1000, pulse_at_upper_us = 2000, direction = 1 }
[[joint]]
name = "elbow"
theta_offset_deg = -20.0
d_m = 0.0
a_m = 0.08
alpha_deg = 0.0
lower_deg = -30.0
upper_deg = 100.0
max_speed_deg_s = 90.0
max_accel_deg_s2 = 450.0
home_deg = 30.0
servo = { pulse_at_lower_us = 1000, pulse_at_upper_us = 2000, direction = 1 }
[[joint]]
name = "wrist"
theta_offset_deg = 0.0
d_m = 0.0
a_m = 0.06
alpha_deg = 0.0
lower_deg = -90.0
upper_deg = 90.0
max_speed_deg_s = 90.0
max_accel_deg_s2 = 450.0
home_deg = 0.0
servo = { pulse_at_lower_us = 1000, pulse_at_upper_us = 2000, direction = 1 }
"""


@pytest.fixture(scope="session")
def offset_arm(tmp_path_factory) -> Arm:
    path = tmp_path_factory.mktemp("arms") / "offset-test.toml"
    path.write_text(OFFSET_ARM_TOML)
    return load_arm(path)
