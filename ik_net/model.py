"""The IK network as data: an MLP with its normalisation and a joint-limit-bounded head.

Forward pass (float64 numpy, no torch needed)::

    u   = 2 (p - in_min) / (in_max - in_min) - 1          # MATLAB mapminmax to [-1, 1]
    h_k = act(W_k h_(k-1) + b_k)                          # hidden layers
    z   = W_out h + b_out                                 # linear output layer
    q   = lower + (upper - lower) (tanh(z) + 1) / 2       # bounded head
    q   = clip(q, limit_lower, limit_upper)               # the joint limits

The head's range [lower, upper] is the joint range widened by a margin on each side (a
share of the range, ``ik_net.nets.build_net``), then clipped to the joint limits: a plain
tanh head reaches a limit only as z -> infinity, so targets that need a joint on its stop
(the workspace boundary) were missed by up to millimetres; with the margin a finite z lands
exactly on the limit, and the clip still keeps every answer inside the limits. The shipped
models have no margin (limits = head range; the clip does nothing): measured, it did not help
(docs/ANN.md). For a model with one: the firmware solver saturates the network's joints to
the arm's limits already (``firmware_sim.firmware.ik.solver``, the vectorised engine and the
C twin alike) and the quantised head takes OUT_LOWER / OUT_RANGE from ``lower`` / ``upper``
(``ik_net.quantize``), but the network-only paths (the ``fixed`` engine, ``network_mdeg``,
``armik_network_mdeg``) would need the same saturation (docs/ANN.md lists the lines).

File format (safe to load, no pickle): ``NAME.json`` (metadata, architecture, normalisation,
arm name and hash, training report) beside ``NAME.npz`` (weights ``W0, b0, W1, b1, ...``;
``W_k`` has shape (out, in)).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
}
PREDICT_BLOCK_ROWS = 4096
MODELS_PACKAGE = "ik_net.models"
DEFAULT_MODEL = "default"
FORMAT_VERSION = 1


class ModelFileError(ValueError):
    """A model file that is missing, malformed or made for another arm."""


@dataclass
class IKModel:
    arm_name: str
    arm_hash: str
    activation: str
    weights: list[np.ndarray]  # W_k, shape (out, in), float64
    biases: list[np.ndarray]  # b_k, shape (out,)
    in_min_m: np.ndarray  # (3,)
    in_max_m: np.ndarray  # (3,)
    lower_rad: np.ndarray  # (dof,) head bounds = the arm's joint limits
    upper_rad: np.ndarray
    metadata: dict = field(default_factory=dict)  # training method, loss, seed, report ...
    limit_lower_rad: np.ndarray | None = None  # (dof,) joint limits the head is clipped to;
    limit_upper_rad: np.ndarray | None = None  # None: the head bounds (no margin)

    def __post_init__(self) -> None:
        if self.limit_lower_rad is None:
            self.limit_lower_rad = np.array(self.lower_rad, dtype=float)
        if self.limit_upper_rad is None:
            self.limit_upper_rad = np.array(self.upper_rad, dtype=float)

    @property
    def has_head_margin(self) -> bool:
        """True when the head's range is wider than the joint limits it is clipped to."""
        return not (
            np.array_equal(self.lower_rad, self.limit_lower_rad) and np.array_equal(self.upper_rad, self.limit_upper_rad)
        )

    @property
    def hidden_sizes(self) -> list[int]:
        return [w.shape[0] for w in self.weights[:-1]]

    @property
    def n_params(self) -> int:
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases, strict=True)))

    @property
    def hash(self) -> str:
        h = hashlib.sha256()
        h.update(f"{self.arm_hash}:{self.activation}".encode())
        for arr in (*self.weights, *self.biases, self.in_min_m, self.in_max_m):
            h.update(np.ascontiguousarray(arr, dtype="<f8").tobytes())
        if self.has_head_margin:  # the head bounds then differ from the arm's limits (no margin: old hashes kept)
            for arr in (self.lower_rad, self.upper_rad):
                h.update(np.ascontiguousarray(arr, dtype="<f8").tobytes())
        return h.hexdigest()[:16]

    def normalise(self, p_m: np.ndarray) -> np.ndarray:
        return 2.0 * (p_m - self.in_min_m) / (self.in_max_m - self.in_min_m) - 1.0

    @cached_property
    def _fused_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(W^T contiguous, b) per layer with the input normalisation folded into layer 0.

        u = s p + c with s = 2 / (in_max - in_min), c = -s in_min - 1, so
        W0 u + b0 = (W0 s) p + (W0 c + b0). A contiguous W^T takes BLAS's fast path (a
        transposed view is ~20x slower at N = 10,000). The model is immutable once built.
        """
        scale = 2.0 / (self.in_max_m - self.in_min_m)
        offset = -scale * self.in_min_m - 1.0
        layers = [(np.ascontiguousarray((self.weights[0] * scale).T), self.weights[0] @ offset + self.biases[0])]
        layers += [(np.ascontiguousarray(w.T), b.copy()) for w, b in zip(self.weights[1:], self.biases[1:], strict=True)]
        return layers

    def head_pre(self, p_m: np.ndarray) -> np.ndarray:
        """The output layer's pre-activation z, (N, 3) -> (N, dof)."""
        act = ACTIVATIONS[self.activation]
        *hidden, (w_out_t, b_out) = self._fused_layers
        h = np.asarray(p_m, dtype=float)
        for w_t, b in hidden:
            h = h @ w_t
            h += b
            h = act(h, out=h) if self.activation == "tanh" else act(h)
        z = h @ w_out_t
        z += b_out
        return z

    def predict(self, p_m: np.ndarray) -> np.ndarray:
        """Joint angles in radians for tip targets in metres, (N, 3) -> (N, dof)."""
        p_m = np.asarray(p_m, dtype=float)
        if p_m.ndim == 2 and len(p_m) > PREDICT_BLOCK_ROWS:
            # blocks that stay in cache: ~4x faster than one pass at N = 100,000
            blocks = range(0, len(p_m), PREDICT_BLOCK_ROWS)
            return np.concatenate([self.predict(p_m[i : i + PREDICT_BLOCK_ROWS]) for i in blocks])
        z = self.head_pre(p_m)
        np.tanh(z, out=z)
        z *= 0.5 * (self.upper_rad - self.lower_rad)
        z += 0.5 * (self.upper_rad + self.lower_rad)
        if self.has_head_margin:
            np.clip(z, self.limit_lower_rad, self.limit_upper_rad, out=z)
        return z

    def save(self, path: str | Path) -> Path:
        """Write PATH.json and PATH.npz; returns the .json path."""
        base = Path(path).with_suffix("")
        base.parent.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            arrays[f"W{k}"], arrays[f"b{k}"] = w, b
        np.savez(base.with_suffix(".npz"), **arrays)
        meta = {
            "format_version": FORMAT_VERSION,
            "arm_name": self.arm_name,
            "arm_hash": self.arm_hash,
            "model_hash": self.hash,
            "activation": self.activation,
            "layer_sizes": [self.weights[0].shape[1]] + [w.shape[0] for w in self.weights],
            "in_min_m": self.in_min_m.tolist(),
            "in_max_m": self.in_max_m.tolist(),
            "lower_rad": self.lower_rad.tolist(),
            "upper_rad": self.upper_rad.tolist(),
            "metadata": self.metadata,
        }
        if self.has_head_margin:
            meta["limit_lower_rad"] = self.limit_lower_rad.tolist()
            meta["limit_upper_rad"] = self.limit_upper_rad.tolist()
        json_path = base.with_suffix(".json")
        json_path.write_text(json.dumps(meta, indent=2) + "\n")
        return json_path


def resolve_model_path(path: str | Path | None) -> Path:
    """A model path, or the shipped default when None."""
    if path is None:
        return Path(str(resources.files(MODELS_PACKAGE) / f"{DEFAULT_MODEL}.json"))
    return Path(path).with_suffix(".json")


def load_model(path: str | Path | None = None) -> IKModel:
    json_path = resolve_model_path(path)
    npz_path = json_path.with_suffix(".npz")
    try:
        meta = json.loads(json_path.read_text())
        with np.load(npz_path, allow_pickle=False) as npz:
            arrays = {k: np.asarray(npz[k], dtype=float) for k in npz.files}
    except FileNotFoundError as exc:
        raise ModelFileError(f"{exc.filename}: model file not found") from exc
    except (OSError, ValueError) as exc:
        raise ModelFileError(f"{json_path}: not a readable model file: {exc}") from exc
    try:
        n_layers = len(meta["layer_sizes"]) - 1
        model = IKModel(
            arm_name=meta["arm_name"],
            arm_hash=meta["arm_hash"],
            activation=meta["activation"],
            weights=[arrays[f"W{k}"] for k in range(n_layers)],
            biases=[arrays[f"b{k}"] for k in range(n_layers)],
            in_min_m=np.array(meta["in_min_m"], dtype=float),
            in_max_m=np.array(meta["in_max_m"], dtype=float),
            lower_rad=np.array(meta["lower_rad"], dtype=float),
            upper_rad=np.array(meta["upper_rad"], dtype=float),
            metadata=meta.get("metadata", {}),
            limit_lower_rad=_optional_array(meta, "limit_lower_rad"),
            limit_upper_rad=_optional_array(meta, "limit_upper_rad"),
        )
    except KeyError as exc:
        raise ModelFileError(f"{json_path}: missing key {exc.args[0]!r}") from exc
    if model.activation not in ACTIVATIONS:
        raise ModelFileError(f"{json_path}: activation {model.activation!r} not one of {sorted(ACTIVATIONS)}")
    return model


def _optional_array(meta: dict, key: str) -> np.ndarray | None:
    return None if meta.get(key) is None else np.array(meta[key], dtype=float)


def check_model_arm(model: IKModel, arm_name: str, arm_hash: str) -> None:
    """Refuse a model trained for another arm (name and geometry hash must both match)."""
    if (model.arm_name, model.arm_hash) != (arm_name, arm_hash):
        raise ModelFileError(
            f"model was trained for arm {model.arm_name!r} (hash {model.arm_hash}), "
            f"not {arm_name!r} (hash {arm_hash}); train or pick a model for this arm"
        )
