"""Damped least squares IK: random reachable targets, limit freezing, pitch, unreachable, and the
compiled descent against the numpy loop it replaced."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import PAPER_DESIRED_MM, STRICT_UNREACHABLE_MM, random_reachable

from ik_net import ik_dls, ik_dls_jit
from ik_net.arm import load_arm
from ik_net.ik_result import REACH_TOL_M, make_result, tool_pitch_rad, wrap_angle


@pytest.mark.parametrize("arm_name", ["paper4dof", "paper4dof-strict"])
def test_solves_random_reachable_targets(arm_name):
    arm = load_arm(arm_name)
    _, targets = random_reachable(arm)
    res = ik_dls.solve(arm, targets)
    solved = (res.error_m < REACH_TOL_M) & arm.within_limits(res.joints_rad)
    assert solved.mean() >= 0.999, f"solved {solved.mean():.4%}"
    assert np.array_equal(solved, res.reachable)


def test_offset_arm(offset_arm):
    _, targets = random_reachable(offset_arm, n=2000)
    res = ik_dls.solve(offset_arm, targets)
    assert res.reachable.mean() >= 0.999


def test_freezing_at_limits_is_what_makes_it_converge(arm):
    # One descent from the yaw-towards-target seed, no restarts: plain clamping sticks on a
    # few percent of targets, freezing the joints pushed outward does not.
    _, targets = random_reachable(arm, n=4000, seed=11)
    seeds = ik_dls.azimuth_seeds(arm, targets)[: len(targets)]
    _, res_frozen = ik_dls.run(arm, targets, None, seeds, freeze_at_limits=True)
    _, res_clamped = ik_dls.run(arm, targets, None, seeds, freeze_at_limits=False)
    assert np.mean(res_frozen < REACH_TOL_M) >= 0.999
    assert np.mean(res_clamped >= REACH_TOL_M) > 0.01  # measured: about 6 % stick
    assert np.max(res_clamped) > 0.01  # some of them centimetres off


def test_given_pitch_is_met(arm):
    q, targets = random_reachable(arm, n=2000, seed=5)
    res = ik_dls.solve(arm, targets, tool_pitch_rad(arm, q))
    assert res.reachable.mean() >= 0.999
    assert np.max(res.pitch_error_rad[res.reachable]) < 1e-7


def test_strict_arm_points_3_and_7_unreachable_at_spec_distance(strict_arm):
    res = ik_dls.solve(strict_arm, PAPER_DESIRED_MM / 1000)
    assert {i + 1 for i in np.flatnonzero(~res.reachable)} == set(STRICT_UNREACHABLE_MM)
    for point, distance_mm in STRICT_UNREACHABLE_MM.items():
        assert abs(res.error_m[point - 1] * 1000 - distance_mm) < 0.3


def test_outside_workspace_no_nan_no_warning(arm):
    targets = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [-0.2, -0.05, 0.1], [1e6, 0.0, 0.0]])
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        res = ik_dls.solve(arm, targets)
    assert np.all(np.isfinite(res.joints_rad))
    assert not res.reachable.any() and res.within_limits.all()


def test_deterministic(arm):
    _, targets = random_reachable(arm, n=300, seed=9)
    a, b = ik_dls.solve(arm, targets), ik_dls.solve(arm, targets)
    assert np.array_equal(a.joints_rad, b.joints_rad)


def test_bad_input_is_a_value_error(arm):
    with pytest.raises(ValueError, match="finite"):
        ik_dls.solve(arm, [[0.1, np.nan, 0.1]])
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        ik_dls.solve(arm, [[0.1, 0.1]])


def test_kernel_residual_is_the_arms_fk_jacobian_and_matches_finite_differences(arm):
    rng = np.random.default_rng(3)
    q = rng.uniform(arm.lower_rad, arm.upper_rad, size=(50, arm.dof))
    tip, jac = arm.fk_jacobian(q)
    np.testing.assert_array_equal(jac, arm.jacobian(q))
    h = 1e-7
    for j in range(arm.dof):
        dq = np.zeros(arm.dof)
        dq[j] = h
        np.testing.assert_allclose(jac[:, :, j], (arm.fk(q + dq) - arm.fk(q - dq)) / (2 * h), atol=1e-8)
    k = ik_dls.kernel_constants(arm)
    pitch = tool_pitch_rad(arm, q) + 0.2
    for row in range(len(q)):
        err, jac_k = np.empty(4), np.empty((4, arm.dof))
        ik_dls_jit._residual(k, tip[row] + 0.01, pitch[row], True, ik_dls.PITCH_WEIGHT_M, q[row], err, jac_k)
        np.testing.assert_allclose(err[:3], 0.01, atol=1e-15)
        np.testing.assert_allclose(jac_k[:3], jac[row], atol=1e-15)
        assert err[3] == pytest.approx(0.2 * ik_dls.PITCH_WEIGHT_M, abs=1e-12)
        np.testing.assert_allclose(jac_k[3], [0.0, *[ik_dls.PITCH_WEIGHT_M] * 3], atol=0)


def test_solve_is_run_from_the_azimuth_seeds_keeping_the_better(arm):
    _, targets = random_reachable(arm, n=500, seed=13)
    res = ik_dls.solve(arm, targets, rounds=())
    n = len(targets)
    q, r = ik_dls.run(arm, np.concatenate([targets, targets]), None, ik_dls.azimuth_seeds(arm, targets))
    second = r[n:] < r[:n]  # a tie keeps the first seed
    expect = np.where(second[:, None], q[n:], q[:n])
    np.testing.assert_array_equal(res.joints_rad, expect)
    judged = make_result(arm, "dls", targets, res.joints_rad)
    np.testing.assert_array_equal(res.reachable, judged.reachable)
    np.testing.assert_array_equal(res.within_limits, judged.within_limits)
    np.testing.assert_allclose(res.position_m, judged.position_m, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.error_m, judged.error_m, rtol=0, atol=1e-15)


@pytest.mark.parametrize("pitch", [False, True])
@pytest.mark.parametrize("freeze", [True, False])
def test_compiled_descent_takes_the_numpy_loops_steps(arm, pitch, freeze):
    """The kernel against the numpy loop it replaced (kept below): the same steps, damping,
    freezing and stopping rules give the same joints, to rounding."""
    q_true, targets = random_reachable(arm, n=1500, seed=17)
    seeds = np.random.default_rng(4).uniform(arm.lower_rad, arm.upper_rad, size=(len(targets), arm.dof))
    p = tool_pitch_rad(arm, q_true) if pitch else None
    q_new, r_new = ik_dls.run(arm, targets, p, seeds, freeze_at_limits=freeze)
    q_old, r_old = _reference_run(arm, targets, p, seeds, freeze_at_limits=freeze)
    same = np.max(np.abs(q_new - q_old), axis=1) < 1e-6
    assert same.mean() > 0.995, f"{(~same).sum()} of {len(same)} descents differ"
    assert np.mean(r_new < ik_dls.STOP_ERR_M * 10) == pytest.approx(np.mean(r_old < ik_dls.STOP_ERR_M * 10), abs=0.003)


def test_constants_are_the_modules(arm):
    k = ik_dls.kernel_constants(arm)
    assert k[ik_dls_jit.MAX_STEP] == ik_dls.MAX_STEP_RAD
    assert ik_dls.kernel_constants(arm) is k  # built once per arm
    with pytest.raises(ValueError):
        k[0] = 1.0


# -- the numpy loop the kernel replaced (ik_dls.run before the kernel), as the reference ---------


def _reference_run(arm, targets, pitch, q0, max_iter=60, freeze_at_limits=True):
    lo, hi = arm.lower_rad, arm.upper_rad
    q = np.clip(np.asarray(q0, dtype=float), lo, hi)
    err, jac = _ref_residual(arm, targets, pitch, q)
    res = np.sqrt(np.einsum("ij,ij->i", err, err))
    rows = np.flatnonzero(res > ik_dls.STOP_ERR_M)
    a_q, a_err, a_jac, a_res = q[rows], err[rows], jac[rows], res[rows]
    a_tgt, a_pitch = targets[rows], None if pitch is None else pitch[rows]
    lam2 = np.full(rows.size, 1e-4)
    for _ in range(max_iter):
        if rows.size == 0:
            break
        dq = _ref_limited_step(a_jac, a_err, lam2, a_q, lo, hi, freeze_at_limits)
        trial = np.minimum(np.maximum(a_q + dq, lo), hi)
        t_err, t_jac = _ref_residual(arm, a_tgt, a_pitch, trial)
        t_res = np.sqrt(np.einsum("ij,ij->i", t_err, t_err))
        ok = t_res < a_res
        a_q = np.where(ok[:, None], trial, a_q)
        a_err = np.where(ok[:, None], t_err, a_err)
        a_jac = np.where(ok[:, None, None], t_jac, a_jac)
        a_res = np.where(ok, t_res, a_res)
        lam2 = np.where(ok, np.maximum(lam2 * 0.25, 1e-12), lam2 * 16.0)
        going = (a_res > ik_dls.STOP_ERR_M) & (lam2 < 1e4)
        if not going.all():
            q[rows], res[rows] = a_q, a_res
            keep = np.flatnonzero(going)
            rows, a_q, a_err, a_jac, a_res, lam2 = rows[keep], a_q[keep], a_err[keep], a_jac[keep], a_res[keep], lam2[keep]
            a_tgt, a_pitch = a_tgt[keep], None if a_pitch is None else a_pitch[keep]
    q[rows], res[rows] = a_q, a_res
    return q, res


def _ref_limited_step(jac, err, lam2, q, lo, hi, freeze, eps=1e-12):
    free = np.ones(q.shape, dtype=bool)
    at_lo, at_hi = q <= lo + eps, q >= hi - eps
    m = jac.shape[1]
    for _ in range(q.shape[1] + 1):
        jf = jac * free[:, None, :]
        jft = np.swapaxes(jf, 1, 2)
        a = jf @ jft + lam2[:, None, None] * np.eye(m)
        dq = (jft @ np.linalg.solve(a, err[..., None]))[..., 0]
        push_out = free & ((at_lo & (dq < 0)) | (at_hi & (dq > 0)))
        if not freeze or not push_out.any():
            break
        free &= ~push_out
    big = np.max(np.abs(dq), axis=1, keepdims=True)
    return dq * np.minimum(1.0, ik_dls.MAX_STEP_RAD / np.maximum(big, 1e-300))


def _ref_residual(arm, targets, pitch, q):
    tip, jac = arm.fk_jacobian(q)
    err = targets - tip
    if pitch is not None:
        e_pitch = ik_dls.PITCH_WEIGHT_M * wrap_angle(pitch - tool_pitch_rad(arm, q))
        err = np.concatenate([err, e_pitch[:, None]], axis=1)
        row = np.zeros((len(q), 1, arm.dof))
        row[:, 0, 1:] = ik_dls.PITCH_WEIGHT_M * (np.sign(np.sin(arm.dh[0, 3])) or 1.0)
        jac = np.concatenate([jac, row], axis=1)
    return err, jac
