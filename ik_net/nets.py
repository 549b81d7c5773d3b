"""The IK network in torch, mirroring `ik_net.model.IKModel` operation for operation.

``IKNet`` holds the same tensors as an ``IKModel`` (hidden ``nn.Linear`` layers with weights
of shape (out, in), the mapminmax input range and the joint-limit head bounds), so the two
convert both ways without loss and agree to float64 rounding. The head is the model's: tanh
onto the head range (the joint range widened by a margin), clipped to the joint limits
(``torch.clamp``: zero gradient where it clips, so a joint on its stop stays there). For Levenberg-Marquardt the
weights are also handled as one flat vector (``flat_params`` / ``forward_flat``), in the
order W0, b0, W1, b1, ... (row-major), the order LM's Jacobian columns use.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ik_net.model import IKModel

TORCH_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu}
DTYPE = torch.float64


class IKNet(nn.Module):
    def __init__(
        self,
        layer_sizes: list[int],
        activation: str,
        in_min_m: np.ndarray,
        in_max_m: np.ndarray,
        lower_rad: np.ndarray,
        upper_rad: np.ndarray,
        limit_lower_rad: np.ndarray | None = None,
        limit_upper_rad: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        if activation not in TORCH_ACTIVATIONS:
            raise ValueError(f"activation {activation!r}: expected one of {sorted(TORCH_ACTIVATIONS)}")
        if len(layer_sizes) < 2:
            raise ValueError("layer_sizes needs at least an input and an output size")
        self.activation = activation
        self.layer_sizes = list(layer_sizes)
        self.layers = nn.ModuleList(
            nn.Linear(a, b, dtype=DTYPE) for a, b in zip(layer_sizes[:-1], layer_sizes[1:], strict=True)
        )
        for name, arr in (
            ("in_min_m", in_min_m),
            ("in_max_m", in_max_m),
            ("lower_rad", lower_rad),
            ("upper_rad", upper_rad),
            ("limit_lower_rad", lower_rad if limit_lower_rad is None else limit_lower_rad),
            ("limit_upper_rad", upper_rad if limit_upper_rad is None else limit_upper_rad),
        ):
            self.register_buffer(name, torch.tensor(np.array(arr, dtype=float), dtype=DTYPE))

    # -- forward -----------------------------------------------------------------------------
    def normalise(self, p_m: torch.Tensor) -> torch.Tensor:
        return 2.0 * (p_m - self.in_min_m) / (self.in_max_m - self.in_min_m) - 1.0

    def head(self, z: torch.Tensor) -> torch.Tensor:
        q = self.lower_rad + (self.upper_rad - self.lower_rad) * 0.5 * (torch.tanh(z) + 1.0)
        return torch.clamp(q, self.limit_lower_rad, self.limit_upper_rad)

    def head_pre(self, p_m: torch.Tensor) -> torch.Tensor:
        act = TORCH_ACTIVATIONS[self.activation]
        h = self.normalise(p_m)
        for layer in self.layers[:-1]:
            h = act(layer(h))
        return self.layers[-1](h)

    def forward(self, p_m: torch.Tensor) -> torch.Tensor:
        return self.head(self.head_pre(p_m))

    # -- flat parameter vector (for LM) -----------------------------------------------------
    def param_shapes(self) -> list[tuple[int, ...]]:
        shapes: list[tuple[int, ...]] = []
        for layer in self.layers:
            shapes += [tuple(layer.weight.shape), tuple(layer.bias.shape)]
        return shapes

    def flat_params(self) -> torch.Tensor:
        return torch.cat([t.detach().reshape(-1) for layer in self.layers for t in (layer.weight, layer.bias)])

    @torch.no_grad()
    def set_flat_params(self, theta: torch.Tensor) -> None:
        offset = 0
        for layer in self.layers:
            for t in (layer.weight, layer.bias):
                t.copy_(theta[offset : offset + t.numel()].reshape(t.shape))
                offset += t.numel()

    def forward_flat(self, theta: torch.Tensor, p_m: torch.Tensor) -> torch.Tensor:
        """The same forward pass with weights taken from a flat vector (vmap/jacrev friendly)."""
        act = TORCH_ACTIVATIONS[self.activation]
        h = self.normalise(p_m)
        offset = 0
        n = len(self.layers)
        for k, layer in enumerate(self.layers):
            out_f, in_f = layer.weight.shape
            w = theta[offset : offset + out_f * in_f].reshape(out_f, in_f)
            offset += out_f * in_f
            b = theta[offset : offset + out_f]
            offset += out_f
            h = h @ w.T + b
            if k < n - 1:
                h = act(h)
        return self.head(h)

    # -- conversion --------------------------------------------------------------------------
    @classmethod
    def from_ikmodel(cls, model: IKModel) -> IKNet:
        sizes = [model.weights[0].shape[1]] + [w.shape[0] for w in model.weights]
        net = cls(
            sizes, model.activation, model.in_min_m, model.in_max_m, model.lower_rad, model.upper_rad,
            model.limit_lower_rad, model.limit_upper_rad,
        )
        with torch.no_grad():
            for layer, w, b in zip(net.layers, model.weights, model.biases, strict=True):
                layer.weight.copy_(torch.as_tensor(w, dtype=DTYPE))
                layer.bias.copy_(torch.as_tensor(b, dtype=DTYPE))
        return net

    def to_ikmodel(self, arm_name: str, arm_hash: str, metadata: dict | None = None) -> IKModel:
        return IKModel(
            arm_name=arm_name,
            arm_hash=arm_hash,
            activation=self.activation,
            weights=[layer.weight.detach().cpu().numpy().astype(float).copy() for layer in self.layers],
            biases=[layer.bias.detach().cpu().numpy().astype(float).copy() for layer in self.layers],
            in_min_m=self.in_min_m.cpu().numpy().copy(),
            in_max_m=self.in_max_m.cpu().numpy().copy(),
            lower_rad=self.lower_rad.cpu().numpy().copy(),
            upper_rad=self.upper_rad.cpu().numpy().copy(),
            metadata=dict(metadata or {}),
            limit_lower_rad=self.limit_lower_rad.cpu().numpy().copy(),
            limit_upper_rad=self.limit_upper_rad.cpu().numpy().copy(),
        )


def build_net(
    hidden: list[int],
    activation: str,
    in_min_m: np.ndarray,
    in_max_m: np.ndarray,
    lower_rad: np.ndarray,
    upper_rad: np.ndarray,
    generator: torch.Generator | None = None,
    head_margin: float = 0.0,
) -> IKNet:
    """A fresh net: Xavier-uniform hidden weights, a small output layer (starts near mid-range).

    ``head_margin``: the head's range is the joint range widened by this share of it on each
    side, and clipped to the limits (`head_bounds`)."""
    dof = len(lower_rad)
    head_lower, head_upper = head_bounds(lower_rad, upper_rad, head_margin)
    net = IKNet([3, *hidden, dof], activation, in_min_m, in_max_m, head_lower, head_upper, lower_rad, upper_rad)
    with torch.no_grad():
        for k, layer in enumerate(net.layers):
            fan_out, fan_in = layer.weight.shape
            bound = float(np.sqrt(6.0 / (fan_in + fan_out)))
            if k == len(net.layers) - 1:
                bound *= 0.1
            layer.weight.uniform_(-bound, bound, generator=generator)
            layer.bias.uniform_(-0.5 * bound, 0.5 * bound, generator=generator)
    return net


def head_bounds(lower_rad: np.ndarray, upper_rad: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The head's range: [lower, upper] widened by ``margin`` of its width on each side."""
    lower, upper = np.asarray(lower_rad, dtype=float), np.asarray(upper_rad, dtype=float)
    if margin == 0.0:
        return lower.copy(), upper.copy()
    pad = margin * (upper - lower)
    return lower - pad, upper + pad
