"""Second seeds for a position solve the network's seed did not finish (issue 12).

The refinement is local: it converges to the solution whose basin the seed lies in, and on an
arm that can reach over its base (or with joints on their limits) that basin can end at a
joint limit short of the target. Two shapes of failure, measured on the family's test arms
(tests/fixtures/family_*.toml):

- the wrong yaw branch: a target near or behind the base axis is reached with the base
  turned towards it (radial distance r > 0) or turned away (r < 0, the shoulder past the
  vertical); the network averages the two and may seed the one the limits forbid. The other
  branch is the seed's mirror image: yaw + 180 deg with every cumulative pitch angle
  c_k -> 180 deg - c_k, which maps r to -r and keeps the height (exact when a1 = 0);
- a pinned local minimum: one or two pitch joints on a limit, the rest unable to close the
  gap (the wrist or the elbow bent the wrong way). Pulling the shoulder and the elbow off
  their limits and mirroring the wrist about the forearm (or the forearm about the upper
  arm) starts the refinement on the other side of it.

``RESEEDS`` lists the seeds in the order they are tried, each after the previous pass failed;
a seed is a function of the first pass's joints. A seed that does
not exist for the arm (the base cannot turn 180 deg within its limits) is skipped at no cost.
The list was chosen greedily by how many of the first pass's failures each seed fixes on the
test arms (docs/ANN.md). Integers only, the same operations in fixed_vec.py and the C twin.
"""

from __future__ import annotations

from firmware_sim.firmware.ik.kin import ArmGeom
from firmware_sim.firmware.intmath import sat

HALF_TURN_MDEG = 180000
TURN_SLACK_MDEG = 10000  # turned_yaw_mdeg


def turned_yaw_mdeg(g: ArmGeom, yaw_mdeg: int) -> int | None:
    """The base yaw half a turn away (the only such angle in -180..180 deg), clamped to the
    limits, or None when the clamp would move it more than TURN_SLACK_MDEG: the refinement's
    yaw step closes a small gap (a target on the yaw limit), a large one is another seed."""
    turned = yaw_mdeg - HALF_TURN_MDEG if yaw_mdeg > 0 else yaw_mdeg + HALF_TURN_MDEG
    inside = sat(turned, g.lower_mdeg[0], g.upper_mdeg[0])
    if inside - turned > TURN_SLACK_MDEG or turned - inside > TURN_SLACK_MDEG:
        return None
    return inside


def mirrored_pitches(g: ArmGeom, q: list[int]) -> list[int]:
    """Every cumulative pitch angle c_k -> 180 deg - c_k (r -> -r, the height kept)."""
    off = g.off_mdeg
    return [q[0], HALF_TURN_MDEG - q[1] - 2 * off[1], -q[2] - 2 * off[2], -q[3] - 2 * off[3]]


def mirrored_wrist(g: ArmGeom, q: list[int]) -> list[int]:
    """The last link mirrored about the forearm: q4 + off4 -> -(q4 + off4)."""
    return [q[0], q[1], q[2], -q[3] - 2 * g.off_mdeg[3]]


def released_pitches(g: ArmGeom, q: list[int]) -> list[int]:
    """The shoulder and the elbow pulled at least an eighth of their range off their limits."""
    out = list(q)
    for k in (1, 2):
        eighth = (g.upper_mdeg[k] - g.lower_mdeg[k]) >> 3
        out[k] = sat(q[k], g.lower_mdeg[k] + eighth, g.upper_mdeg[k] - eighth)
    return out


def other_branch(g: ArmGeom, q: list[int]) -> list[int] | None:
    """The mirror image in the other yaw branch (module docstring), or None."""
    yaw = turned_yaw_mdeg(g, q[0])
    if yaw is None:
        return None
    m = mirrored_pitches(g, q)
    m[0] = yaw
    return m


def seed_other_branch_wrist(g: ArmGeom, first: list[int]) -> list[int] | None:
    """The first pass's joints in the other yaw branch, the wrist's own bend kept."""
    m = other_branch(g, first)
    return None if m is None else mirrored_wrist(g, m)


def seed_released(g: ArmGeom, first: list[int]) -> list[int] | None:
    """The first pass's joints off the limits, the wrist mirrored."""
    return mirrored_wrist(g, released_pitches(g, first))


def seed_other_branch(g: ArmGeom, first: list[int]) -> list[int] | None:
    """The first pass's joints in the other yaw branch, mirrored whole."""
    return other_branch(g, first)


def seed_elbow_mirrored(g: ArmGeom, first: list[int]) -> list[int] | None:
    """The forearm and the hand mirrored about the upper arm (elbow up <-> elbow down)."""
    off = g.off_mdeg
    return [first[0], first[1], -first[2] - 2 * off[2], -first[3] - 2 * off[3]]


def seed_turned(g: ArmGeom, first: list[int]) -> list[int] | None:
    """The first pass's joints with the base turned half a turn, the pitches kept (near the
    base axis the other branch needs little pitch change)."""
    yaw = turned_yaw_mdeg(g, first[0])
    return None if yaw is None else [yaw, first[1], first[2], first[3]]


# In the order tried; each is a function of the first pass's joints.
RESEEDS = (seed_other_branch_wrist, seed_released, seed_other_branch, seed_elbow_mirrored, seed_turned)
# The steps all second seeds' passes share (each has at most MAX_STEPS_SLOW, as the network's
# pass): a pass stuck at a limit stops as soon as a step leaves the joints unchanged, which
# leaves the budget to the next seed. It bounds the worst solve within a 1 kHz tick
# (ik_net.cost_model.worst_case_cycles).
RESEED_STEP_BUDGET = 36


def clamped(g: ArmGeom, q: list[int]) -> list[int]:
    return [sat(q[j], g.lower_mdeg[j], g.upper_mdeg[j]) for j in range(4)]
