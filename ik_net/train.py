"""Training the IK network: Levenberg-Marquardt as MATLAB's trainlm does it, and Adam.

Losses (residuals per sample, all trained as a mean of squares):

- ``joint`` (the paper): ``(q_net - q_data) / half_range``, the joint angles mapped to
  [-1, 1] as MATLAB's mapminmax does. A 3D target of this 4-joint arm has a whole curve of
  solutions; the data holds whichever one made the point, so the least-squares answer is
  their average, which is not a solution. `ik_net.evaluate.averaging_floor` measures how much.
- ``fk``: ``(fk(q_net) - p) / 1 mm`` through the differentiable forward kinematics, plus
  ``sqrt(w) (q_net - q_mid) / half_range``: a small pull toward the middle of every joint
  range. Position decides where the tip goes; the posture term only picks, among the
  solutions, the one nearest mid-range, so the map stays on one smooth branch and away from
  the limits where the bounded head saturates.

Levenberg-Marquardt (MATLAB trainlm): per epoch, the normal equations J^T J and J^T e of the
residual Jacobian on a batch of points (``Objective.normal_equations``: the chain rule written
out, J itself never formed; ``jacobian_jacrev`` by ``torch.func`` is the reference), then
``(J^T J + mu I) dw = J^T e`` by Cholesky in float64; mu starts at 1e-3, x0.1 after a step that lowers the batch loss, x10 after one
that does not (retrying), and training stops when mu exceeds 1e10, the gradient norm falls
below min_grad, or the validation loss failed to improve max_fail epochs in a row. The best
validation model is kept.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch.func import jacrev, vmap

from ik_net.arm import Arm
from ik_net.data import make_dataset
from ik_net.fk_torch import fk_jacobian_torch, fk_torch
from ik_net.model import IKModel
from ik_net.nets import DTYPE, IKNet, build_net

METHODS = ("lm", "adam")
LOSSES = ("joint", "fk")
DAMPINGS = ("identity", "scaled")
GRAM_DTYPES = {"float64": torch.float64, "float32": torch.float32}
REFINE_STEPS = 1  # iterative refinement of a float32-Gram LM step (float64 residual): 1e-3 -> 1e-6 relative
POS_UNIT_M = 1e-3  # fk residuals in millimetres
REPORT_EVERY = 10  # history entries in the report, every N epochs
WARMUP_TIME_SHARE = 0.2  # with a time limit, the Adam warm-up before LM gets at most this share of it


@dataclass
class TrainConfig:
    method: str = "lm"
    loss: str = "fk"
    hidden: list[int] = field(default_factory=lambda: [10, 10, 10, 10])
    activation: str = "tanh"
    epochs: int = 1200  # LM epochs of the default recipe: ~90 s on this machine when quiet (docs/ANN.md)
    n_train: int = 20_000
    n_val: int = 4_000
    seed: int = 0
    sampling: str = "mixed"  # joint | workspace | mixed | limits (see ik_net.data)
    limit_share: float = 0.25  # share of train/val points with joints at or near a limit (ik_net.data)
    head_margin: float = 0.0  # head range = joint range widened by this share each side, clipped (ik_net.nets)
    posture_weight: float = 1e-3
    time_limit_s: float | None = None
    threads: int = 1  # torch CPU threads; fixed, so a seed gives the same weights (1: 2 spin on a busy 2-core box)
    # Levenberg-Marquardt (MATLAB trainlm defaults)
    lm_batch: int = 2_000  # points per LM epoch (a fresh random subset when n_train is larger); 4000: same
    # error per epoch (measured), twice the cost
    mu: float = 1e-3
    mu_dec: float = 0.1
    mu_inc: float = 10.0
    mu_max: float = 1e10
    max_fail: int = 50  # trainlm: 6; a fresh batch per epoch makes the validation loss noisy
    min_grad: float = 1e-7
    damping: str = "identity"  # identity: trainlm's mu I; scaled: mu diag(J^T J) (Marquardt, see lm_solve)
    gram_dtype: str = "float64"  # float32: the Gram product in float32 (damping "scaled" only), refined
    warmup_epochs: int = 3  # Adam epochs before LM: LM from a random init can saturate the head
    # in its first steps and stall (a 270-degree base: 273 mm after 12 LM epochs; 3 warm-up epochs
    # + 30 LM: 7.9 mm, 10 + 30: 8.4 mm); 10 cost a 3 s `armctl build` its accuracy
    # Adam
    lr: float = 3e-3
    adam_batch: int = 256
    lbfgs_steps: int = 0  # full-batch L-BFGS iterations after Adam
    init_model: str | None = None  # start from this model's weights (same arm and layers), not a random init

    @classmethod
    def from_recorded(cls, config: dict) -> TrainConfig:
        """The configuration a model file records (``metadata.training.config``), as it ran: a
        field the file predates takes the value that reproduces the code of its day
        (RECORDED_BEFORE_FIELD), not today's default; keys this code does not know are ignored."""
        known = set(cls.__dataclass_fields__)
        values = {**RECORDED_BEFORE_FIELD, **{k: v for k, v in config.items() if k in known}}
        return cls(**values)


# What a model file trained before a field existed ran with: the behaviour of the code before
# the field was added (no near-limit share, no head margin, no warm-up, trainlm damping).
RECORDED_BEFORE_FIELD: dict[str, object] = {
    "limit_share": 0.0, "head_margin": 0.0, "warmup_epochs": 0, "damping": "identity",
    "gram_dtype": "float64", "threads": 1,
}


@dataclass
class TrainState:
    best_val: float = math.inf
    best_theta: torch.Tensor | None = None
    best_epoch: int = 0
    fails: int = 0
    epochs_run: int = 0
    stop_reason: str = "epochs"
    history: list[dict] = field(default_factory=list)


def validate_config(cfg: TrainConfig) -> None:
    if cfg.method not in METHODS:
        raise ValueError(f"method {cfg.method!r}: expected one of {', '.join(METHODS)}")
    if cfg.loss not in LOSSES:
        raise ValueError(f"loss {cfg.loss!r}: expected one of {', '.join(LOSSES)}")
    if not cfg.hidden or min(cfg.hidden) < 1:
        raise ValueError("hidden: expected one or more positive layer sizes")
    if cfg.epochs < 0 or cfg.n_train < 2 or cfg.n_val < 1:
        raise ValueError("epochs >= 0, n_train >= 2 and n_val >= 1 expected")
    if not 0.0 <= cfg.limit_share <= 1.0:
        raise ValueError(f"limit_share {cfg.limit_share}: expected a share in [0, 1]")
    if not 0.0 <= cfg.head_margin <= 0.5:
        raise ValueError(f"head_margin {cfg.head_margin}: expected a share of the joint range in [0, 0.5]")
    if cfg.damping not in DAMPINGS:
        raise ValueError(f"damping {cfg.damping!r}: expected one of {', '.join(DAMPINGS)}")
    if cfg.gram_dtype not in GRAM_DTYPES:
        raise ValueError(f"gram_dtype {cfg.gram_dtype!r}: expected one of {', '.join(GRAM_DTYPES)}")
    if cfg.gram_dtype == "float32" and cfg.damping != "scaled":
        # float32 rounding of J^T J (~1e-7 of entries up to ~1e8) swamps an unscaled mu I
        raise ValueError("gram_dtype float32 needs damping 'scaled' (an unscaled mu I drowns in its rounding)")


def set_determinism(seed: int, threads: int = 2) -> torch.Generator:
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    return torch.Generator().manual_seed(seed)


class Objective:
    """Residuals of one loss for a net, per sample (vmap friendly) and batched."""

    def __init__(self, arm: Arm, net: IKNet, loss: str, posture_weight: float) -> None:
        self.arm, self.net, self.loss = arm, net, loss
        # the joint limits, not the head's (wider) range: the posture pull is toward mid-limits
        self.mid = 0.5 * (net.limit_lower_rad + net.limit_upper_rad)
        self.half = 0.5 * (net.limit_upper_rad - net.limit_lower_rad)
        self.sqrt_w = math.sqrt(posture_weight)

    def residual_q(self, q: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor) -> torch.Tensor:
        if self.loss == "joint":
            return (q - q_data) / self.half
        pos = (fk_torch(self.arm, q) - p) / POS_UNIT_M
        posture = self.sqrt_w * (q - self.mid) / self.half
        return torch.cat([pos, posture], dim=-1)

    def residual_flat(self, theta: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor) -> torch.Tensor:
        return self.residual_q(self.net.forward_flat(theta, p), p, q_data)

    def loss_flat(self, theta: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor) -> float:
        with torch.no_grad():
            return float(self.residual_flat(theta, p, q_data).square().mean())

    def loss_and_tip_mm(self, p: torch.Tensor, q_data: torch.Tensor) -> tuple[float, torch.Tensor]:
        """The loss and the tip errors (mm) of the net's own weights from one forward pass."""
        with torch.no_grad():
            q = self.net(p)
            tip = fk_torch(self.arm, q)
            err_mm = torch.linalg.norm(tip - p, dim=-1) / 1e-3
            if self.loss == "joint":
                return float(self.residual_q(q, p, q_data).square().mean()), err_mm
            posture = self.sqrt_w * (q - self.mid) / self.half
            total = (tip - p).square().sum() / POS_UNIT_M**2 + posture.square().sum()
            return float(total / (len(p) * (3 + q.shape[-1]))), err_mm

    def loss_module(self, p: torch.Tensor, q_data: torch.Tensor) -> torch.Tensor:
        return self.residual_q(self.net(p), p, q_data).square().mean()

    def jacobian_jacrev(self, theta: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(J, e) by ``vmap(jacrev)`` over samples: J (N * R, P), e (N * R,). The reference."""
        jac = vmap(jacrev(self.residual_flat), in_dims=(None, 0, 0))(theta, p, q_data)
        with torch.no_grad():
            e = self.residual_flat(theta, p, q_data)
        return jac.reshape(-1, theta.numel()), e.reshape(-1)

    def jacobian(self, theta: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(J, e) as `jacobian_jacrev`, about 10x faster: the chain rule written out.

        dr/dtheta = dr/dz . dz/dtheta. dz/dtheta is batched backprop through the MLP
        (D_l = dz/da_l, the sensitivity of the outputs to layer l's pre-activation);
        dr/dz is the head's derivative times the residual's derivative in q (the forward
        kinematics' Jacobian, by ``vmap(jacrev(fk_torch))``, for the fk loss).
        """
        dr_dz, sens, hs, e = self._chain(theta, p, q_data)
        with torch.no_grad():
            n, dof = len(p), dr_dz.shape[-1]
            dz = torch.empty(n, dof, theta.numel(), dtype=theta.dtype)
            self._fill_blocks(dz, sens, hs)
            jac = dr_dz @ dz
        return jac.reshape(-1, theta.numel()), e.reshape(-1)

    def normal_equations(
        self, theta: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor, gram_dtype: torch.dtype = torch.float64
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(J^T J, J^T e, e) without forming J: the LM epoch's cost.

        Per sample J_n = A_n dz_n with A_n = dr/dz (R x dof, R = 7 for the fk loss) and
        dz_n = dz/dtheta (dof x P). With A_n = Q_n R_n (R_n dof x dof), J^T J = sum_n
        (R_n dz_n)^T (R_n dz_n): a Gram matrix of dof rows per sample instead of R, the
        same matrix, built layer by layer from R_n D_l and the layer inputs (no dz). The
        Gram product (most of the flops) runs in ``gram_dtype``, into a buffer reused from
        epoch to epoch; J^T e is plain backprop in float64, as are the damping and the solve.
        The rows themselves are built in float64 (``self.rows``, (n dof, P), what
        `LMStepSolver` refines a float32 solve with) and rounded once for a float32 product.
        """
        dr_dz, sens, hs, e = self._chain(theta, p, q_data)
        with torch.no_grad():
            n, dof = dr_dz.shape[0], dr_dz.shape[-1]
            v = (dr_dz.transpose(1, 2) @ e.unsqueeze(-1)).squeeze(-1)  # (n, dof): A_n^T e_n
            grad = torch.cat(
                [part for d, h in zip(sens, hs, strict=True) for part in _layer_grad((v.unsqueeze(1) @ d).squeeze(1), h)]
            )
            r = torch.linalg.qr(dr_dz, mode="r").R  # (n, dof, dof)
            g = self._gram_buffer("_buf", (n, dof, theta.numel()), torch.float64)
            self._fill_blocks(g, [(r @ d) for d in sens], hs)
            self.rows = g.reshape(-1, theta.numel())
            if gram_dtype == torch.float64:
                jtj = _gram(self.rows)
            else:
                low = self._gram_buffer("_buf_low", tuple(self.rows.shape), gram_dtype)
                jtj = _gram(low.copy_(self.rows)).to(torch.float64)
        return jtj, grad, e.reshape(-1)

    def _gram_buffer(self, name: str, shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        """The (n, dof, P) rows of the Gram product, allocated once: a fresh 50 MB tensor per
        epoch costs its page faults every epoch."""
        buf = getattr(self, name, None)
        if buf is None or buf.shape != shape or buf.dtype != dtype:
            buf = torch.empty(shape, dtype=dtype)
            setattr(self, name, buf)
        return buf

    @staticmethod
    def _fill_blocks(out: torch.Tensor, sens: list[torch.Tensor], hs: list[torch.Tensor]) -> None:
        """Write per-layer blocks [S_l (x) h_l, S_l] (weights row-major, then biases) into out
        (n, rows, P): dz/dtheta for S_l = D_l, or R_n dz/dtheta for S_l = R_n D_l."""
        n, rows, offset = out.shape[0], out.shape[1], 0
        for d, h in zip(sens, hs, strict=True):
            o, i = d.shape[-1], h.shape[-1]
            block = out[:, :, offset : offset + o * i].view(n, rows, o, i)
            torch.mul(d.to(out.dtype).unsqueeze(-1), h.unsqueeze(1).unsqueeze(1), out=block)
            out[:, :, offset + o * i : offset + o * i + o] = d
            offset += o * i + o

    def _chain(self, theta: torch.Tensor, p: torch.Tensor, q_data: torch.Tensor):
        """dr/dz (n, R, dof), per layer l the sensitivity D_l = dz/da_l (n, dof, out_l) and
        input h_l (n, in_l), and the residuals e (n, R)."""
        net = self.net
        with torch.no_grad():
            act_grad = {"tanh": lambda a, h: 1.0 - h * h, "relu": lambda a, h: (a > 0).to(a.dtype)}[net.activation]
            act = {"tanh": torch.tanh, "relu": torch.relu}[net.activation]
            ws, bs, offset = [], [], 0
            for layer in net.layers:
                o, i = layer.weight.shape
                ws.append(theta[offset : offset + o * i].reshape(o, i))
                bs.append(theta[offset + o * i : offset + o * i + o])
                offset += o * i + o
            hs, grads = [net.normalise(p)], []
            for w, b in zip(ws[:-1], bs[:-1], strict=True):
                a = hs[-1] @ w.T + b
                h = act(a)
                hs.append(h)
                grads.append(act_grad(a, h))
            z = hs[-1] @ ws[-1].T + bs[-1]
            n, dof = z.shape
            sens = [torch.eye(dof, dtype=z.dtype).expand(n, dof, dof)]  # dz/da_L
            for k in range(len(ws) - 1, 0, -1):
                sens.insert(0, (sens[0] @ ws[k]) * grads[k - 1].unsqueeze(1))
            t = torch.tanh(z)
            q_head = net.lower_rad + (net.upper_rad - net.lower_rad) * 0.5 * (t + 1.0)
            q = torch.clamp(q_head, net.limit_lower_rad, net.limit_upper_rad)
            dq_dz = (net.upper_rad - net.lower_rad) * 0.5 * (1.0 - t * t)  # (N, dof)
            dq_dz = dq_dz * (q == q_head)  # clipped to a limit: no gradient, as torch.clamp
            e = self.residual_q(q, p, q_data)
            if self.loss == "joint":
                dr_dq = torch.diag(1.0 / self.half).expand(n, dof, dof)
            else:
                jfk = fk_jacobian_torch(self.arm, q)[1] / POS_UNIT_M
                post = torch.diag(self.sqrt_w / self.half).expand(n, dof, dof)
                dr_dq = torch.cat([jfk, post], dim=1)
        return dr_dq * dq_dz.unsqueeze(1), sens, hs, e


def _gram(g: torch.Tensor) -> torch.Tensor:
    """g^T g from three of its four column-block products (it is symmetric): 3/4 the flops."""
    k = g.shape[1] // 2
    a, b = g[:, :k], g[:, k:]
    top = torch.cat([a.T @ a, a.T @ b], dim=1)
    bottom = torch.cat([top[:, k:].T, b.T @ b], dim=1)
    return torch.cat([top, bottom], dim=0)


def _layer_grad(delta: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A layer's share of J^T e by backprop: delta (n, out) = e^T dr/da, input h (n, in)."""
    return (delta.T @ h).reshape(-1), delta.sum(0)


def lm_solve(jtj: torch.Tensor, grad: torch.Tensor, mu: float) -> torch.Tensor | None:
    """The LM step dw from (J^T J + mu I) dw = J^T e (the update is w - dw), by Cholesky
    (the matrix is symmetric positive definite for mu > 0: half an LU's work). None when
    rounding makes it indefinite: the caller raises mu, as after a rejected step."""
    eye = torch.eye(jtj.shape[0], dtype=jtj.dtype)
    factor, info = torch.linalg.cholesky_ex(jtj + mu * eye)
    if int(info):
        return None
    return torch.cholesky_solve(grad.unsqueeze(-1), factor).squeeze(-1)


class LMStepSolver:
    """LM steps for one epoch's normal equations, with damping ``scaled`` (Marquardt's):
    (J^T J + mu diag(J^T J)) dw = J^T e, solved in the Jacobi-scaled variables
    S = D^-1/2 J^T J D^-1/2 (unit diagonal) as (S + mu I) y = D^-1/2 J^T e, dw = D^-1/2 y.

    Why: the columns of J differ by 1e6 in norm (diag(J^T J) from ~5e2 to ~7e8 on the shipped
    arm), so trainlm's mu I damps the small columns hard and the large ones not at all, and it
    needs J^T J to 1e-11 of its largest entries (float64). Scaled, every column is damped alike
    and the system needs only ~1e-7 of a unit diagonal: a float32 Gram (4x cheaper here)
    solves it to ~1e-3 relative at mu = 1e-4, and one step of iterative refinement with the
    float64 rows (two matrix-vector products) brings that to ~1e-5 (measured, trained model).
    A rounding-indefinite system returns None (the caller raises mu), as `lm_solve`.
    """

    def __init__(self, jtj: torch.Tensor, grad: torch.Tensor, rows: torch.Tensor | None, refine: int) -> None:
        self.grad, self.rows, self.refine = grad, rows, refine
        # the exact diagonal from the float64 rows (the float32 Gram's is rounded)
        diag = rows.square().sum(0) if rows is not None else jtj.diagonal().clone()
        self.diag = torch.clamp(diag, min=1e-30)
        self.inv_sqrt = torch.rsqrt(self.diag)
        self.scaled = jtj * torch.outer(self.inv_sqrt, self.inv_sqrt)

    def _solve_scaled(self, factor: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
        y = torch.cholesky_solve((self.inv_sqrt * rhs).unsqueeze(-1), factor).squeeze(-1)
        return self.inv_sqrt * y

    def __call__(self, mu: float) -> torch.Tensor | None:
        eye = torch.eye(self.scaled.shape[0], dtype=self.scaled.dtype)
        factor, info = torch.linalg.cholesky_ex(self.scaled + mu * eye)
        if int(info):
            return None
        step = self._solve_scaled(factor, self.grad)
        for _ in range(self.refine if self.rows is not None else 0):
            applied = self.rows.T @ (self.rows @ step) + mu * self.diag * step
            step = step + self._solve_scaled(factor, self.grad - applied)
        return step


def lm_update(
    perf_fn, theta: torch.Tensor, jtj: torch.Tensor, grad: torch.Tensor, perf: float, mu: float, cfg: TrainConfig,
    solver=None,
) -> tuple[torch.Tensor, float, float]:
    """One trainlm iteration: raise mu x mu_inc until a step lowers perf, then lower mu x mu_dec.

    ``solver(mu)`` gives the step (default: `lm_solve` of jtj, grad). Returns (theta, perf,
    mu); mu > cfg.mu_max means no step helped (theta unchanged).
    """
    while mu <= cfg.mu_max:
        step = solver(mu) if solver is not None else lm_solve(jtj, grad, mu)
        if step is None:
            mu *= cfg.mu_inc
            continue
        trial = theta - step
        new_perf = perf_fn(trial)
        if math.isfinite(new_perf) and new_perf < perf:
            return trial, new_perf, max(mu * cfg.mu_dec, 1e-20)
        mu *= cfg.mu_inc
    return theta, perf, mu


def tip_error_mm(arm: Arm, net: IKNet, p: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return torch.linalg.norm(fk_torch(arm, net(p)) - p, dim=-1) / 1e-3


def initial_net(arm: Arm, cfg: TrainConfig) -> IKNet:
    """The net of cfg.init_model (a warm start: its weights and input normalisation), checked
    against the arm and the configured layers; ValueError when it does not fit."""
    from ik_net.model import check_model_arm, load_model

    model = load_model(cfg.init_model)
    check_model_arm(model, arm.name, arm.hash)
    if (model.hidden_sizes, model.activation) != (list(cfg.hidden), cfg.activation):
        raise ValueError(
            f"init model {cfg.init_model}: layers {model.hidden_sizes} {model.activation}, "
            f"the configuration asks for {list(cfg.hidden)} {cfg.activation}"
        )
    return IKNet.from_ikmodel(model)


class Trainer:
    def __init__(self, arm: Arm, cfg: TrainConfig, progress: bool = True) -> None:
        validate_config(cfg)
        self.arm, self.cfg, self.progress = arm, cfg, progress
        self.gen = set_determinism(cfg.seed, cfg.threads)
        ds = make_dataset(arm, cfg.n_train, cfg.n_val, 0, seed=cfg.seed, sampling=cfg.sampling, limit_share=cfg.limit_share)
        t = lambda a: torch.as_tensor(a, dtype=DTYPE)  # noqa: E731
        self.p_train, self.q_train = t(ds["train"].p_m), t(ds["train"].q_rad)
        self.p_val, self.q_val = t(ds["val"].p_m), t(ds["val"].q_rad)
        if cfg.init_model is not None:
            self.net = initial_net(arm, cfg)
        else:
            in_min, in_max = ds["train"].p_m.min(axis=0), ds["train"].p_m.max(axis=0)
            self.net = build_net(
                cfg.hidden, cfg.activation, in_min, in_max, arm.lower_rad, arm.upper_rad, self.gen, cfg.head_margin
            )
        self.obj = Objective(arm, self.net, cfg.loss, cfg.posture_weight)
        self.state = TrainState()
        self.t0 = time.monotonic()
        self.cpu0 = time.process_time()

    # -- shared bookkeeping ------------------------------------------------------------------
    def out_of_time(self, share: float = 1.0) -> bool:
        """Past ``share`` of the time limit (never, without one)."""
        return self.cfg.time_limit_s is not None and time.monotonic() - self.t0 > share * self.cfg.time_limit_s

    def check_val(self, epoch: int, train_loss: float, extra: dict | None = None) -> tuple[float, float]:
        """Validation loss and mean tip error; keeps the best; counts failures (trainlm)."""
        theta = self.net.flat_params()
        val, err_mm = self.obj.loss_and_tip_mm(self.p_val, self.q_val)
        val_mm = float(err_mm.mean())
        st = self.state
        if val < st.best_val:
            st.best_val, st.best_theta, st.best_epoch, st.fails = val, theta.clone(), epoch, 0
        else:
            st.fails += 1
        if epoch % REPORT_EVERY == 0 or epoch <= 1:  # 0: before training
            row = {"epoch": epoch, "loss": train_loss if math.isfinite(train_loss) else None, "val_loss": val, "val_mean_mm": val_mm}
            st.history.append(row | (extra or {}))
        return val, val_mm

    def bar(self, total: int, desc: str):
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, disable=not self.progress, unit="ep", dynamic_ncols=True)

    # -- Adam --------------------------------------------------------------------------------
    def run_adam(self, epochs: int, epoch0: int = 0, time_share: float = 1.0) -> None:
        """Adam for ``epochs`` epochs, or until ``time_share`` of the time limit has passed."""
        cfg, st = self.cfg, self.state
        opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1), eta_min=cfg.lr * 0.02)
        n = len(self.p_train)
        with self.bar(epochs, "adam") as bar:
            for ep in range(1, epochs + 1):
                perm = torch.randperm(n, generator=self.gen)
                total = 0.0
                for i in range(0, n, cfg.adam_batch):
                    idx = perm[i : i + cfg.adam_batch]
                    opt.zero_grad()
                    loss = self.obj.loss_module(self.p_train[idx], self.q_train[idx])
                    loss.backward()
                    opt.step()
                    total += float(loss.detach()) * len(idx)
                sched.step()
                st.epochs_run = epoch0 + ep
                _, val_mm = self.check_val(epoch0 + ep, total / n, {"phase": "adam"})
                bar.set_postfix(loss=f"{total / n:.3g}", val_mm=f"{val_mm:.3f}")
                bar.update()
                if self.out_of_time(time_share):
                    st.stop_reason = "time_limit"
                    return
        if cfg.lbfgs_steps:
            self.run_lbfgs(epoch0 + epochs)

    def run_lbfgs(self, epoch0: int) -> None:
        opt = torch.optim.LBFGS(self.net.parameters(), lr=1.0, max_iter=20, history_size=50, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            loss = self.obj.loss_module(self.p_train, self.q_train)
            loss.backward()
            return loss

        steps = max(1, self.cfg.lbfgs_steps // 20)
        with self.bar(steps, "lbfgs") as bar:
            for k in range(1, steps + 1):
                loss = float(opt.step(closure).detach())
                self.state.epochs_run = epoch0 + k
                _, val_mm = self.check_val(epoch0 + k, loss, {"phase": "lbfgs"})
                bar.set_postfix(loss=f"{loss:.3g}", val_mm=f"{val_mm:.3f}")
                bar.update()
                if self.out_of_time():
                    self.state.stop_reason = "time_limit"
                    return

    # -- Levenberg-Marquardt -----------------------------------------------------------------
    def lm_batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        n = len(self.p_train)
        if n <= self.cfg.lm_batch:
            return self.p_train, self.q_train
        idx = torch.randperm(n, generator=self.gen)[: self.cfg.lm_batch]
        return self.p_train[idx], self.q_train[idx]

    def run_lm(self, epochs: int, epoch0: int = 0) -> None:
        cfg, st, obj = self.cfg, self.state, self.obj
        theta = self.net.flat_params()
        mu = cfg.mu
        gram_dtype = GRAM_DTYPES[cfg.gram_dtype]
        with self.bar(epochs, "lm") as bar:
            for ep in range(1, epochs + 1):
                p, q = self.lm_batch()
                jtj, grad, e = obj.normal_equations(theta, p, q, gram_dtype)
                solver = None
                if cfg.damping == "scaled":
                    refine = REFINE_STEPS if cfg.gram_dtype == "float32" else 0
                    solver = LMStepSolver(jtj, grad, obj.rows, refine)
                perf = float(e.square().mean())
                # d(mean e^2)/dw = 2 J^T e / n: the gradient trainlm tests against min_grad
                if float(torch.linalg.norm(grad)) * 2.0 / e.numel() < cfg.min_grad:
                    st.stop_reason = "min_grad"
                    break
                theta, perf, mu = lm_update(
                    lambda th, p=p, q=q: obj.loss_flat(th, p, q), theta, jtj, grad, perf, mu, cfg, solver
                )
                if mu > cfg.mu_max:
                    st.stop_reason = "mu_max"
                    break
                self.net.set_flat_params(theta)
                st.epochs_run = epoch0 + ep
                _, val_mm = self.check_val(epoch0 + ep, perf, {"phase": "lm", "mu": mu})
                bar.set_postfix(loss=f"{perf:.3g}", val_mm=f"{val_mm:.3f}", mu=f"{mu:.0e}")
                bar.update()
                if st.fails >= cfg.max_fail:
                    st.stop_reason = "max_fail"
                    break
                if self.out_of_time():
                    st.stop_reason = "time_limit"
                    break

    # -- top level ---------------------------------------------------------------------------
    def run(self) -> tuple[IKModel, dict]:
        cfg = self.cfg
        self.check_val(0, math.nan, {"phase": "init"})  # the untrained net, for the record
        try:
            if cfg.method == "adam":
                self.run_adam(cfg.epochs)
            else:
                if cfg.warmup_epochs:
                    # a short --time-limit (a tiny `armctl build`) must leave LM most of it
                    self.run_adam(cfg.warmup_epochs, time_share=WARMUP_TIME_SHARE)
                    self.state.stop_reason = "epochs"
                    # LM starts from the warm start's best, not its last step.
                    if self.state.best_theta is not None:
                        self.net.set_flat_params(self.state.best_theta)
                    self.state.fails = 0
                if not self.out_of_time():
                    self.run_lm(cfg.epochs, self.state.epochs_run)
        except KeyboardInterrupt:
            self.state.stop_reason = "interrupted"
        return self.finish()

    def finish(self) -> tuple[IKModel, dict]:
        st = self.state
        if st.best_theta is not None:
            self.net.set_flat_params(st.best_theta)
        err = tip_error_mm(self.arm, self.net, self.p_val).numpy()
        report = {
            "config": asdict(self.cfg),
            "n_params": int(self.net.flat_params().numel()),
            "epochs_run": st.epochs_run,
            "best_epoch": st.best_epoch,
            "stop_reason": st.stop_reason,
            "train_time_s": round(time.monotonic() - self.t0, 2),
            # CPU seconds of this process (all threads): the wall time above depends on
            # whatever else the machine runs; this does much less.
            "cpu_time_s": round(time.process_time() - self.cpu0, 2),
            "load_average_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
            "best_val_loss": st.best_val,
            "val_mean_mm": float(err.mean()),
            "val_p99_mm": float(np.quantile(err, 0.99)),
            "val_max_mm": float(err.max()),
            "torch_version": torch.__version__,
            "history": st.history,
        }
        meta = {
            "method": self.cfg.method,
            "loss": self.cfg.loss,
            "seed": self.cfg.seed,
            "hidden": list(self.cfg.hidden),
            "training": report,
        }
        model = self.net.to_ikmodel(self.arm.name, self.arm.hash, meta)
        return model, report


def train(arm: Arm, cfg: TrainConfig, progress: bool = True) -> tuple[IKModel, dict]:
    """Train a model for `arm`; returns the best-validation model and the training report."""
    return Trainer(arm, cfg, progress).run()
