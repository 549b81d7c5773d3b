"""Training: the torch net mirrors IKModel, the LM math, and tiny real trainings that learn."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ik_net.arm import load_arm
from ik_net.model import load_model
from ik_net.nets import IKNet, build_net
from ik_net.train import TrainConfig, Trainer, lm_solve, lm_update, train


@pytest.fixture(scope="module")
def arm():
    return load_arm("paper4dof")


def _tiny(**kw) -> TrainConfig:
    base = dict(hidden=[6, 6], n_train=1500, n_val=300, epochs=25, lm_batch=1500, max_fail=25, seed=1, sampling="joint", threads=1,
                warmup_epochs=0)
    return TrainConfig(**(base | kw))


def test_torch_net_and_ikmodel_agree_both_ways(arm):
    net = build_net([5, 7], "tanh", np.array([-0.1, -0.1, 0.0]), np.array([0.3, 0.3, 0.3]),
                    arm.lower_rad, arm.upper_rad, torch.Generator().manual_seed(0))
    model = net.to_ikmodel(arm.name, arm.hash, {"note": "test"})
    p = np.random.default_rng(0).uniform(-0.1, 0.3, size=(200, 3))
    with torch.no_grad():
        q_torch = net(torch.as_tensor(p)).numpy()
        q_flat = net.forward_flat(net.flat_params(), torch.as_tensor(p)).numpy()
    np.testing.assert_allclose(model.predict(p), q_torch, rtol=0, atol=1e-13)
    np.testing.assert_allclose(q_flat, q_torch, rtol=0, atol=1e-13)
    back = IKNet.from_ikmodel(model)
    np.testing.assert_array_equal(back.flat_params().numpy(), net.flat_params().numpy())
    assert model.n_params == net.flat_params().numel() == 3 * 5 + 5 + 5 * 7 + 7 + 7 * 4 + 4


def test_shipped_model_survives_conversion(arm):
    model = load_model(None)
    net = IKNet.from_ikmodel(model)
    again = net.to_ikmodel(model.arm_name, model.arm_hash, model.metadata)
    assert again.hash == model.hash


@pytest.mark.parametrize("loss", ["fk", "joint"])
def test_fast_jacobian_matches_jacrev(arm, loss):
    tr = Trainer(arm, _tiny(loss=loss, n_train=64, n_val=8), progress=False)
    theta = tr.net.flat_params() + 0.3 * torch.randn(tr.net.flat_params().numel(), dtype=torch.float64)
    j_ref, e_ref = tr.obj.jacobian_jacrev(theta, tr.p_train, tr.q_train)
    j_fast, e_fast = tr.obj.jacobian(theta, tr.p_train, tr.q_train)
    assert j_fast.shape == (64 * (7 if loss == "fk" else 4), theta.numel())
    torch.testing.assert_close(j_fast, j_ref, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(e_fast, e_ref, rtol=0, atol=1e-12)


def test_lm_step_solves_a_linear_least_squares_problem_in_one_step():
    g = torch.Generator().manual_seed(0)
    a = torch.randn(50, 4, generator=g, dtype=torch.float64)
    b = torch.randn(50, generator=g, dtype=torch.float64)
    theta = torch.zeros(4, dtype=torch.float64)
    e = a @ theta - b  # residual; J = a
    step = lm_solve(a.T @ a, a.T @ e, mu=1e-12)
    exact = torch.linalg.lstsq(a, b.unsqueeze(1)).solution.squeeze(1)
    torch.testing.assert_close(theta - step, exact, rtol=1e-9, atol=1e-9)
    # a large mu turns it into a short gradient step: dw -> J^T e / mu
    big = lm_solve(a.T @ a, a.T @ e, mu=1e8)
    torch.testing.assert_close(big * 1e8, a.T @ e, rtol=1e-5, atol=1e-9)


def test_lm_update_mu_schedule_on_rosenbrock():
    cfg = TrainConfig()

    def res(t):
        return torch.stack([10 * (t[1] - t[0] ** 2), 1 - t[0]])

    def perf(t):
        return float(res(t).square().mean())

    theta, mu = torch.tensor([-1.2, 1.0], dtype=torch.float64), cfg.mu
    start = perf(theta)
    for _ in range(100):
        jac = torch.autograd.functional.jacobian(res, theta)
        e = res(theta)
        new_theta, new_perf, new_mu = lm_update(perf, theta, jac.T @ jac, jac.T @ e, perf(theta), mu, cfg)
        if new_perf < perf(theta):
            assert new_mu == pytest.approx(mu * cfg.mu_dec ** 1 * cfg.mu_inc ** round(np.log10(new_mu / (mu * cfg.mu_dec))))
        theta, mu = new_theta, new_mu
    assert start > 1.0
    torch.testing.assert_close(theta, torch.tensor([1.0, 1.0], dtype=torch.float64), rtol=0, atol=1e-6)


def test_lm_reports_failure_when_no_step_helps():
    cfg = TrainConfig(mu_max=1e3)
    theta = torch.zeros(2, dtype=torch.float64)
    out, perf, mu = lm_update(lambda t: 1.0, theta, torch.eye(2, dtype=torch.float64),
                              torch.ones(2, dtype=torch.float64), 1.0, 1e-3, cfg)
    assert mu > cfg.mu_max and perf == 1.0 and torch.equal(out, theta)


def test_tiny_lm_fk_training_cuts_the_error(arm):
    model, report = train(arm, _tiny(), progress=False)
    assert report["history"][0]["epoch"] == 0  # the untrained net
    first, last = report["history"][0]["val_mean_mm"], report["val_mean_mm"]
    assert last < 0.3 * first, (first, last)
    assert last < 15.0
    assert report["epochs_run"] > 0 and report["n_params"] == model.n_params
    assert model.metadata["training"]["stop_reason"] in ("epochs", "max_fail")
    assert arm.within_limits(model.predict(arm.fk(arm.home_rad)[None])).all()


def test_tiny_adam_joint_training_cuts_the_error(arm):
    cfg = _tiny(method="adam", loss="joint", epochs=6, adam_batch=64, lr=1e-2)
    _, report = train(arm, cfg, progress=False)
    assert report["history"][0]["epoch"] == 0  # the untrained net
    assert report["best_val_loss"] < 0.5 * report["history"][0]["val_loss"]


def test_same_seed_same_weights(arm):
    cfg = _tiny(epochs=4)
    a, _ = train(arm, cfg, progress=False)
    b, _ = train(arm, cfg, progress=False)
    assert a.hash == b.hash
    c, _ = train(arm, _tiny(epochs=4, seed=2), progress=False)
    assert c.hash != a.hash


def test_interrupt_keeps_the_best_model_so_far(arm, monkeypatch):
    tr = Trainer(arm, _tiny(epochs=50), progress=False)
    real = tr.check_val

    def check_val(epoch, *a, **kw):
        if epoch == 6:
            raise KeyboardInterrupt
        return real(epoch, *a, **kw)

    monkeypatch.setattr(tr, "check_val", check_val)
    model, report = tr.run()
    assert report["stop_reason"] == "interrupted"
    assert 0 <= report["best_epoch"] <= 5
    p = tr.p_val.numpy()
    err = np.linalg.norm(arm.fk(model.predict(p)) - p, axis=1).mean() * 1e3
    assert err == pytest.approx(report["val_mean_mm"], rel=1e-9)


def test_bad_config_is_a_value_error(arm):
    with pytest.raises(ValueError, match="method"):
        train(arm, _tiny(method="sgd"), progress=False)
    with pytest.raises(ValueError, match="loss"):
        train(arm, _tiny(loss="l1"), progress=False)


@pytest.mark.parametrize("loss", ["fk", "joint"])
def test_normal_equations_equal_the_ones_from_the_full_jacobian(arm, loss):
    tr = Trainer(arm, _tiny(loss=loss, n_train=256, n_val=8), progress=False)
    theta = tr.net.flat_params() + 0.3 * torch.randn(tr.net.flat_params().numel(), dtype=torch.float64)
    jac, e = tr.obj.jacobian(theta, tr.p_train, tr.q_train)
    jtj, grad, e_ne = tr.obj.normal_equations(theta, tr.p_train, tr.q_train)
    scale = float((jac.T @ jac).abs().max())
    torch.testing.assert_close(jtj, jac.T @ jac, rtol=0, atol=1e-11 * scale)
    torch.testing.assert_close(grad, jac.T @ e, rtol=1e-10, atol=1e-10 * float((jac.T @ e).abs().max()))
    torch.testing.assert_close(e_ne, e, rtol=0, atol=0)
    jtj32, _, _ = tr.obj.normal_equations(theta, tr.p_train, tr.q_train, torch.float32)
    assert jtj32.dtype == torch.float64
    assert float((jtj32 - jac.T @ jac).abs().max()) < 1e-5 * scale  # float32 rounding, no more


def test_lm_solve_reports_an_indefinite_system_and_lm_update_raises_mu():
    jtj = -torch.eye(2, dtype=torch.float64)  # indefinite until mu > 1
    grad = torch.tensor([1.0, 2.0], dtype=torch.float64)
    assert lm_solve(jtj, grad, 0.5) is None
    torch.testing.assert_close(lm_solve(jtj, grad, 3.0), grad / 2.0)
    cfg = TrainConfig(mu_inc=10.0, mu_dec=0.1, mu_max=1e10)
    theta = torch.zeros(2, dtype=torch.float64)
    # perf falls along -grad: the first Cholesky that succeeds (mu = 10) gives an accepted step
    _, _, mu = lm_update(lambda t: float(t @ grad), theta, jtj, grad, 0.0, 0.1, cfg)
    assert mu == pytest.approx(1.0)  # 0.1 -> 1 (fails: singular) -> 10 (accepted) -> x 0.1


def test_same_seed_and_threads_give_the_same_weights_with_near_limit_data(arm):
    """Reproducibility (issue 12): the tolerance is zero, the weights are bit-identical."""
    cfg = _tiny(epochs=8, limit_share=0.25)
    a, rep_a = train(arm, cfg, progress=False)
    b, _ = train(arm, cfg, progress=False)
    assert a.hash == b.hash
    for wa, wb in zip(a.weights, b.weights, strict=True):
        np.testing.assert_array_equal(wa, wb)
    assert rep_a["config"]["limit_share"] == 0.25
    c, _ = train(arm, _tiny(epochs=8, limit_share=0.0), progress=False)
    assert c.hash != a.hash  # the near-limit share is part of the recipe


def test_warm_start_from_a_model(arm, tmp_path):
    first, _ = train(arm, _tiny(epochs=5), progress=False)
    path = first.save(tmp_path / "first")
    again, report = train(arm, _tiny(epochs=0, init_model=str(path)), progress=False)
    for wa, wb in zip(first.weights, again.weights, strict=True):
        np.testing.assert_array_equal(wa, wb)  # no epochs: the warm start itself
    more, report = train(arm, _tiny(epochs=5, init_model=str(path)), progress=False)
    assert report["val_mean_mm"] <= first.metadata["training"]["val_mean_mm"] + 1e-12
    with pytest.raises(ValueError, match="layers"):
        train(arm, _tiny(hidden=[5, 5], init_model=str(path)), progress=False)
    with pytest.raises(ValueError, match="limit_share"):
        train(arm, _tiny(limit_share=2.0), progress=False)


def test_head_margin_lands_exactly_on_the_limits_and_round_trips(arm, tmp_path):
    """Issue 12: the widened head clipped to the limits gives a limit value for a finite z."""
    net = build_net([5], "tanh", np.array([-0.1, -0.1, 0.0]), np.array([0.3, 0.3, 0.3]),
                    arm.lower_rad, arm.upper_rad, torch.Generator().manual_seed(0), head_margin=0.05)
    pad = 0.05 * (arm.upper_rad - arm.lower_rad)
    np.testing.assert_allclose(net.lower_rad.numpy(), arm.lower_rad - pad, rtol=0, atol=1e-15)
    with torch.no_grad():
        net.layers[-1].bias.copy_(torch.tensor([-4.0, 4.0, -4.0, 0.0], dtype=torch.float64))  # tanh(4) = 0.9993
        net.layers[-1].weight.zero_()
    model = net.to_ikmodel(arm.name, arm.hash)
    p = np.random.default_rng(0).uniform(-0.1, 0.3, size=(50, 3))
    q = model.predict(p)
    assert (q[:, 0] == arm.lower_rad[0]).all() and (q[:, 1] == arm.upper_rad[1]).all()
    assert (q[:, 2] == arm.lower_rad[2]).all()
    assert np.allclose(q[:, 3], 0.5 * (arm.lower_rad[3] + arm.upper_rad[3]))
    with torch.no_grad():
        np.testing.assert_array_equal(net(torch.as_tensor(p)).numpy(), q)
    again = load_model(model.save(tmp_path / "m"))
    np.testing.assert_array_equal(again.limit_lower_rad, arm.lower_rad)
    np.testing.assert_array_equal(again.lower_rad, model.lower_rad)
    assert again.hash == model.hash
    # the head range is part of the hash once it differs from the limits
    no_margin = IKNet.from_ikmodel(model).to_ikmodel(arm.name, arm.hash)
    no_margin.lower_rad, no_margin.upper_rad = arm.lower_rad.copy(), arm.upper_rad.copy()
    assert not no_margin.has_head_margin and no_margin.hash != model.hash


@pytest.mark.parametrize("loss", ["fk", "joint"])
def test_fast_jacobian_matches_jacrev_through_the_clipped_head(arm, loss):
    tr = Trainer(arm, _tiny(loss=loss, n_train=64, n_val=8, head_margin=0.1), progress=False)
    theta = tr.net.flat_params() + 0.3 * torch.randn(tr.net.flat_params().numel(), dtype=torch.float64)
    theta[-4:] += torch.tensor([6.0, -6.0, 0.0, 0.0], dtype=torch.float64)  # push joints 0, 1 onto their stops
    j_ref, _ = tr.obj.jacobian_jacrev(theta, tr.p_train, tr.q_train)
    j_fast, _ = tr.obj.jacobian(theta, tr.p_train, tr.q_train)
    torch.testing.assert_close(j_fast, j_ref, rtol=1e-10, atol=1e-10)
    q = tr.net.forward_flat(theta, tr.p_train)
    assert (q[:, 0] == arm.upper_rad[0]).float().mean() > 0.5  # the clip is exercised
    assert (q[:, 1] == arm.lower_rad[1]).float().mean() > 0.5


def test_scaled_lm_step_float32_gram_matches_the_float64_solve(arm):
    """damping 'scaled': (J^T J + mu diag) dw = J^T e; a float32 Gram plus one refinement
    step gives the float64 answer to 1e-6 relative at mu = 1e-2, 1e-3 at mu = 1e-4 (the
    acceptance test is exact: a step off by that little is still judged right)."""
    from ik_net.train import LMStepSolver

    tr = Trainer(arm, _tiny(n_train=400, n_val=8, hidden=[10, 10, 10, 10]), progress=False)
    theta = tr.net.flat_params()
    jtj, grad, _ = tr.obj.normal_equations(theta, tr.p_train, tr.q_train, torch.float64)
    rows = tr.obj.rows.clone()
    jtj32, _, _ = tr.obj.normal_equations(theta, tr.p_train, tr.q_train, torch.float32)
    for mu, tol in ((1e-2, 1e-6), (1e-4, 1e-3)):
        exact = torch.linalg.solve(jtj + mu * torch.diag(jtj.diagonal()), grad)
        f64 = LMStepSolver(jtj, grad, rows, refine=0)(mu)
        f32 = LMStepSolver(jtj32, grad, rows, refine=1)(mu)
        rel64, rel32 = (float(torch.linalg.norm(s - exact) / torch.linalg.norm(exact)) for s in (f64, f32))
        assert rel64 < 1e-8 and rel32 < tol, (mu, rel64, rel32)


def test_float32_gram_needs_scaled_damping(arm):
    with pytest.raises(ValueError, match="scaled"):
        train(arm, _tiny(gram_dtype="float32", damping="identity"), progress=False)
    with pytest.raises(ValueError, match="head_margin"):
        train(arm, _tiny(head_margin=-0.1), progress=False)


def test_a_recorded_config_runs_as_it_ran_not_with_todays_defaults() -> None:
    """The shipped default model predates limit_share, warm-up and the damping options: its
    recorded recipe must rebuild with their old behaviour (armctl bench --only train times it)."""
    from ik_net.model import load_model
    from ik_net.train import RECORDED_BEFORE_FIELD, TrainConfig

    recorded = dict(load_model(None).metadata["training"]["config"])
    assert "limit_share" not in recorded and "warmup_epochs" in recorded
    cfg = TrainConfig.from_recorded({**recorded, "a_key_from_the_future": 1})
    assert (cfg.limit_share, cfg.head_margin, cfg.damping) == (0.0, 0.0, "identity")
    assert (cfg.epochs, cfg.lm_batch, cfg.warmup_epochs) == (recorded["epochs"], recorded["lm_batch"], 0)
    assert TrainConfig().limit_share == 0.25 != RECORDED_BEFORE_FIELD["limit_share"]
    recorded["limit_share"] = 0.5  # a field the file does record wins
    assert TrainConfig.from_recorded(recorded).limit_share == 0.5
