"""Error budget: a sequential vector decomposition of each final tip error.

The chain, each stage a tip position in metres::

    target ─IK─► FK(IK joints) ─quantisation─► FK(angles of the integer pulses)
           ─trim─► FK(pulses after the dead-band trim, if any)
           ─deadband─► FK(where unloaded servo horns rest) ─dynamics─► measured tip

Each part is the vector from one stage to the next, so the parts add up (as vectors) to the
measured error exactly when the last stage IS the measurement. Magnitudes do not add (parts
can point different ways), so the report shows both the magnitudes and ``accounted`` =
|sum of the modelled parts| / |measured error|, where the modelled parts stop at the last
stage the budget can explain; whatever is left is ``unexplained``.

- IK: the firmware's solved joints (its final commanded joints, 1 mdeg) vs the exact target.
- quantisation: those joints expressed as 1 us servo pulses (the pulses the firmware really
  output, so pulse snapping along the redundancy shows up here as a smaller part).
- trim: the host's dead-band correction from ADC feedback (zero unless ``trim`` is on):
  it points against the dead band part and cancels most of it.
- deadband: where the servo horns came to rest (plant joint angles) vs the pulses' angles;
  with a kinematic plant this is dead band plus any unfinished settling.
- dynamics: the plant's measured tip vs FK of the servos' static rest angles (physics plant:
  gravity sag, overshoot, settling; zero for a kinematic plant whose tip is FK of its joints).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

PARTS = ("ik", "quantisation", "trim", "deadband", "dynamics")


@dataclass(frozen=True)
class Budget:
    """One waypoint's budget. Vectors in metres; ``*_mm`` magnitudes in millimetres."""

    stages_m: dict[str, np.ndarray]  # "target", "ik", "pulses", "trimmed", "servo", "measured"
    parts_m: dict[str, np.ndarray]  # PARTS -> vector (m)

    @property
    def total_m(self) -> np.ndarray:
        return self.stages_m["measured"] - self.stages_m["target"]

    @property
    def total_mm(self) -> float:
        return float(np.linalg.norm(self.total_m) * 1000)

    def part_mm(self, name: str) -> float:
        return float(np.linalg.norm(self.parts_m[name]) * 1000)

    @property
    def residual_mm(self) -> float:
        """|sum of parts - measured error|: zero up to rounding, by construction."""
        s = sum(self.parts_m.values())
        return float(np.linalg.norm(s - self.total_m) * 1000)

    def as_dict(self) -> dict:
        return {
            "parts_mm": {name: round(self.part_mm(name), 6) for name in PARTS},
            "parts_vec_mm": {name: [round(float(v) * 1000, 6) for v in self.parts_m[name]] for name in PARTS},
            "total_mm": round(self.total_mm, 6),
            "sum_of_magnitudes_mm": round(sum(self.part_mm(n) for n in PARTS), 6),
            "residual_mm": self.residual_mm,
        }


def decompose(
    target_m: Sequence[float],
    ik_m: Sequence[float],
    pulses_m: Sequence[float],
    trimmed_m: Sequence[float],
    servo_m: Sequence[float],
    measured_m: Sequence[float],
) -> Budget:
    """Split ``measured - target`` into the sequential parts (``trimmed_m`` = ``pulses_m``
    when no dead-band trim ran)."""
    stages = {
        "target": np.asarray(target_m, dtype=float),
        "ik": np.asarray(ik_m, dtype=float),
        "pulses": np.asarray(pulses_m, dtype=float),
        "trimmed": np.asarray(trimmed_m, dtype=float),
        "servo": np.asarray(servo_m, dtype=float),
        "measured": np.asarray(measured_m, dtype=float),
    }
    names = list(stages)
    parts = {part: stages[names[i + 1]] - stages[names[i]] for i, part in enumerate(PARTS)}
    return Budget(stages_m=stages, parts_m=parts)


def pulses_to_rad(arm, pulses_us: Sequence[float]) -> np.ndarray:
    """Joint angles the arm's servo calibration maps these pulses to (linear, per joint)."""
    p = np.asarray(pulses_us, dtype=float)
    lo, hi = arm.lower_rad, arm.upper_rad
    p_lo = np.array([j.servo.pulse_at_lower_us for j in arm.joints], dtype=float)
    p_hi = np.array([j.servo.pulse_at_upper_us for j in arm.joints], dtype=float)
    return lo + (p - p_lo) / (p_hi - p_lo) * (hi - lo)


def rad_to_pulses(arm, q_rad: Sequence[float]) -> np.ndarray:
    """Exact (unrounded) pulse widths for joint angles, clamped to the calibrated range."""
    q = np.asarray(q_rad, dtype=float)
    lo, hi = arm.lower_rad, arm.upper_rad
    p_lo = np.array([j.servo.pulse_at_lower_us for j in arm.joints], dtype=float)
    p_hi = np.array([j.servo.pulse_at_upper_us for j in arm.joints], dtype=float)
    p = p_lo + (q - lo) / (hi - lo) * (p_hi - p_lo)
    return np.clip(p, np.minimum(p_lo, p_hi), np.maximum(p_lo, p_hi))


def rounding_error_mm(arm, q_rad: Sequence[float], target_m: Sequence[float]) -> float:
    """Tip error of plainly rounding each joint's pulse to 1 us (no snapping), for comparison."""
    q = pulses_to_rad(arm, np.round(rad_to_pulses(arm, q_rad)))
    return float(np.linalg.norm(arm.fk(q) - np.asarray(target_m, dtype=float)) * 1000)


def summarise(budgets: Sequence[Budget]) -> dict:
    """Mean magnitude per part over waypoints, and how much of the measured error they explain."""
    if not budgets:
        return {"waypoints": 0}
    total = np.array([b.total_mm for b in budgets])
    out = {"waypoints": len(budgets), "mean_total_mm": float(total.mean())}
    out["mean_parts_mm"] = {n: float(np.mean([b.part_mm(n) for b in budgets])) for n in PARTS}
    out["mean_sum_of_magnitudes_mm"] = float(np.mean([sum(b.part_mm(n) for n in PARTS) for b in budgets]))
    out["max_residual_mm"] = float(max(b.residual_mm for b in budgets))
    return out


def predict_rest_pulses(pulses_us: Sequence[float], before_us: Sequence[float], deadband_us: float) -> np.ndarray:
    """Where a hobby servo's horn comes to rest (in pulse units), from its datasheet dead band.

    A servo stops as soon as it is within half a dead band of the command, so it rests half a
    band short on the side it came from; a command within half a band of where the horn
    already is does not move it at all. ``before_us``: the horn before the move (plant, or
    ADC feedback on hardware)."""
    p = np.asarray(pulses_us, dtype=float)
    b = np.asarray(before_us, dtype=float)
    half = deadband_us / 2.0
    d = p - b
    return np.where(np.abs(d) <= half, b, p - np.sign(d) * half)


def model_check(arm, target_m, pulses_us, before_us, deadband_us: float, measured_m) -> dict:
    """The budget's prediction from the datasheet model alone (IK + pulses + dead band, no plant)
    against the measurement: how much of the measured error the model accounts for."""
    target = np.asarray(target_m, dtype=float)
    predicted = arm.fk(pulses_to_rad(arm, predict_rest_pulses(pulses_us, before_us, deadband_us)))
    measured = np.asarray(measured_m, dtype=float)
    total = float(np.linalg.norm(measured - target) * 1000)
    pred = float(np.linalg.norm(predicted - target) * 1000)
    return {
        "predicted_error_mm": round(pred, 6),
        "measured_error_mm": round(total, 6),
        "unexplained_mm": round(float(np.linalg.norm(measured - predicted) * 1000), 6),
        "accounted_pct": round(100.0 * pred / total, 3) if total > 0 else 100.0,
    }


def best_snap_pulses(arm, target_m, q_rad, base_range: int = 1, pitch_range: int = 5) -> tuple[np.ndarray, float]:
    """The integer pulses near a solution whose tip lands closest to the target: moving along
    the arm's redundancy (the three pitch joints trade off) beats plain rounding. Returns
    (pulses, error mm). A host-side measurement of what pulse snapping in the firmware gains.

    The candidates are every joint's pulse within its range of the rounded one (and inside
    its calibrated limits), all combinations; the first one closest wins. FK runs once per
    combination of the joints before the last two; the last two joints' transforms are
    applied to those frames for all their values at once."""
    from ik_net.arm import dh_transform

    p0 = np.round(rad_to_pulses(arm, q_rad))
    ranges = [base_range] + [pitch_range] * (arm.dof - 1)
    pulses = []  # per joint: its candidate pulses
    for j, joint in enumerate(arm.joints):
        values = p0[j] + np.arange(-ranges[j], ranges[j] + 1, dtype=float)
        pulses.append(values[(values >= joint.servo.pulse_min_us) & (values <= joint.servo.pulse_max_us)])
    widest = max(len(v) for v in pulses)
    padded = np.stack([np.pad(v, (0, widest - len(v)), mode="edge") for v in pulses], axis=1)
    angles = [pulses_to_rad(arm, padded)[: len(v), j] for j, v in enumerate(pulses)]
    # frames before the second last joint, once per combination of the joints before it
    head = np.stack(np.meshgrid(*angles[:-2], indexing="ij"), axis=-1)
    rest = np.broadcast_to([angles[-2][0], angles[-1][0]], head.shape[:-1] + (2,))
    frames = arm.fk_poses(np.concatenate([head, rest], axis=-1))[..., -3, :, :]
    theta0, d, a, alpha = arm.dh[-2]
    frames = frames[..., None, :, :] @ dh_transform(angles[-2] + theta0, d, a, alpha)
    theta0, d, a, _alpha = arm.dh[-1]
    theta = angles[-1] + theta0
    origin = np.stack([a * np.cos(theta), a * np.sin(theta), np.full_like(theta, d), np.ones_like(theta)],
                      axis=-1)  # the last joint's frame origin, in the frame before it
    tips = origin @ np.swapaxes(frames[..., :3, :], -1, -2)  # itertools.product's order
    err = np.linalg.norm(tips - np.asarray(target_m, dtype=float), axis=-1)
    best = np.unravel_index(int(np.argmin(err)), err.shape)
    return np.array([pulses[j][i] for j, i in enumerate(best)]), float(err[best] * 1000)
