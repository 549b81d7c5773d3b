"""Analytic IK: random reachable targets, the paper's points, pitch, unreachable targets."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import PAPER_DESIRED_MM, STRICT_UNREACHABLE_MM, random_reachable

from ik_net import ik_analytic
from ik_net.arm import load_arm
from ik_net.ik_result import REACH_TOL_M, make_result, tool_pitch_rad


@pytest.mark.parametrize("arm_name", ["paper4dof", "paper4dof-strict"])
def test_solves_random_reachable_targets(arm_name):
    arm = load_arm(arm_name)
    _, targets = random_reachable(arm)
    res = ik_analytic.solve(arm, targets)
    solved = (res.error_m < REACH_TOL_M) & arm.within_limits(res.joints_rad)
    assert solved.mean() >= 0.999, f"solved {solved.mean():.4%}"
    assert np.array_equal(solved, res.reachable)
    np.testing.assert_allclose(res.position_m, arm.fk(res.joints_rad), atol=0)


def test_offset_arm_with_every_dh_term(offset_arm):
    _, targets = random_reachable(offset_arm, n=2000)
    res = ik_analytic.solve(offset_arm, targets)
    assert res.reachable.mean() >= 0.999
    assert np.max(res.error_m[res.reachable]) < 1e-9


def test_given_pitch_is_met(arm):
    q, targets = random_reachable(arm, n=2000, seed=5)
    pitch = tool_pitch_rad(arm, q)
    res = ik_analytic.solve(arm, targets, pitch)
    assert res.reachable.all()
    assert np.max(res.pitch_error_rad) < 1e-9
    assert np.max(res.error_m) < 1e-9


def test_position_only_picks_the_solution_farthest_from_the_limits(arm):
    q, targets = random_reachable(arm, n=500, seed=6)
    res = ik_analytic.solve(arm, targets)
    margin = lambda qq: np.min(np.minimum(qq - arm.lower_rad, arm.upper_rad - qq)[:, 1:], axis=1)  # noqa: E731
    # The sampled joints are one in-limit solution; ours should never have a smaller margin
    # (to the refinement's resolution).
    assert np.all(margin(res.joints_rad) >= margin(q) - 1e-6)


def test_paper_points_default_arm_all_reachable(arm):
    res = ik_analytic.solve(arm, PAPER_DESIRED_MM / 1000)
    assert res.reachable.all()


def test_strict_arm_points_3_and_7_unreachable_at_spec_distance(strict_arm):
    res = ik_analytic.solve(strict_arm, PAPER_DESIRED_MM / 1000)
    unreachable = {i + 1 for i in np.flatnonzero(~res.reachable)}
    assert unreachable == set(STRICT_UNREACHABLE_MM)
    for point, distance_mm in STRICT_UNREACHABLE_MM.items():
        assert abs(res.error_m[point - 1] * 1000 - distance_mm) < 0.3
    assert res.within_limits.all()


OUTSIDE_M = np.array(
    [
        [1.0, 1.0, 1.0],  # far away
        [0.0, 0.0, 0.0],  # the base itself
        [0.0, 0.0, 0.5],  # straight up, out of reach
        [-0.2, -0.05, 0.1],  # behind, outside the yaw range
        [0.1, -0.2, -0.1],  # below and to the side
        [0.05, 0.05, 0.05],  # inside the inner hole
        [1e6, -1e6, 1e6],  # absurd
    ]
)


@pytest.mark.parametrize("pitch", [None, 0.5])
def test_outside_workspace_nearest_no_nan_no_warning(arm, pitch):
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        res = ik_analytic.solve(arm, OUTSIDE_M, None if pitch is None else np.full(len(OUTSIDE_M), pitch))
    assert np.all(np.isfinite(res.joints_rad)) and np.all(np.isfinite(res.error_m))
    assert not res.reachable.any()
    assert res.within_limits.all()


def test_nearest_point_is_at_least_as_near_as_a_dense_joint_grid(strict_arm):
    # Brute force: a 1-degree-ish grid over the pitch joints, yaw pointing at the target.
    rng = np.random.default_rng(7)
    targets = rng.uniform([0.0, 0.0, -0.1], [0.35, 0.35, 0.35], size=(30, 3))
    res = ik_analytic.solve(strict_arm, targets)
    axes = [np.linspace(lo, hi, 31) for lo, hi in zip(strict_arm.lower_rad[1:], strict_arm.upper_rad[1:], strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    for target, err in zip(targets, res.error_m, strict=True):
        yaw = np.clip(np.arctan2(target[1], target[0]), 0, np.pi / 2)
        q = np.column_stack([np.full(len(grid), yaw), grid])
        brute = np.min(np.linalg.norm(strict_arm.fk(q) - target, axis=1))
        assert err <= brute + 1e-9


def test_unsupported_structure_is_a_clear_error(tmp_path, offset_arm):
    from dataclasses import replace

    # load_arm refuses such a file (outside the family); the solver still guards itself
    joints = list(offset_arm.joints)
    joints[2] = replace(joints[2], d_m=0.01)
    twisted = replace(offset_arm, joints=tuple(joints), source="twisted.toml")
    with pytest.raises(ik_analytic.AnalyticIKError, match="twisted.toml: analytic IK needs d_m = 0"):
        ik_analytic.solve(twisted, [[0.1, 0.0, 0.1]])


@pytest.mark.parametrize("n", [1, 300])  # the one-target (serial) and the batch (parallel) kernels
@pytest.mark.parametrize("some_out_of_reach", [False, True])  # True: the make_result path
def test_kernel_verdict_is_make_results(arm, n, some_out_of_reach):
    q, targets = random_reachable(arm, n=n, seed=21)
    if some_out_of_reach:
        targets[1::7] *= 3.0
    res = ik_analytic.solve(arm, targets)
    assert res.reachable.all() != (some_out_of_reach and n > 1)
    judged = make_result(arm, "analytic", targets, res.joints_rad)
    np.testing.assert_array_equal(res.reachable, judged.reachable)
    np.testing.assert_array_equal(res.within_limits, judged.within_limits)
    np.testing.assert_allclose(res.position_m, judged.position_m, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.error_m, judged.error_m, rtol=0, atol=1e-15)
    one = ik_analytic.solve(arm, targets[:1].copy())
    np.testing.assert_array_equal(one.joints_rad, res.joints_rad[:1])


def test_any_array_like_input_gives_the_same_joints(arm):
    _, targets = random_reachable(arm, n=40, seed=22)
    ref = ik_analytic.solve(arm, targets).joints_rad
    np.testing.assert_array_equal(ik_analytic.solve(arm, targets.tolist()).joints_rad, ref)
    np.testing.assert_array_equal(ik_analytic.solve(arm, np.asfortranarray(targets)).joints_rad, ref)
    np.testing.assert_array_equal(ik_analytic.solve(arm, targets[0]).joints_rad, ref[:1])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_target_is_a_value_error(arm, bad):
    for n in (1, 300):
        targets = np.full((n, 3), 0.1)
        targets[-1, 1] = bad
        with pytest.raises(ValueError, match="finite"):
            ik_analytic.solve(arm, targets)
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        ik_analytic.solve(arm, np.zeros((2, 2)))
