"""The fixed-point IK specification: the one source of every format, shift and constant.

Four engines run the same integer IK: the firmware (firmware_sim/firmware/ik), the vectorised
ik_net/fixed_vec.py, the generated C twin (ik_net/c_twin, filled by ik_net/export.py) and the
quantiser that writes the tables (ik_net/quantize.py). They all read their formats from here,
and the exporter emits these values into the C header, so no engine restates a literal.

A leaf module (stdlib only, integers only): the firmware may import it, and so may the host.

Rounding: one tie rule everywhere, ``ROUNDING`` = round half up (toward +infinity):
``round_shift(x, s) = (x + 2^(s-1)) >> s`` and ``div_round(n, d) = floor(n / d + 1/2)``
(firmware_sim/firmware/intmath.py). Quotients that must match C99 ``/`` truncate toward zero
(``div_trunc``).
"""

from __future__ import annotations

from dataclasses import dataclass

ROUNDING = "half_up"  # ties round toward +infinity (intmath.round_shift, intmath.div_round)

# Bump with any change of the tables' meaning: the firmware refuses tables of another format.
TABLES_FORMAT = 2  # 2: CYCLES_RESEED (the second seeds of issue 12)

# A solve's status flags (IkSolution.status, armik_solve's return, fixed_vec's status).
STATUS_REACHED = 0
STATUS_UNREACHABLE = 1  # bit0: not reached; the joints give the nearest point found
STATUS_CLAMPED = 2  # bit1: a joint sits on a limit, or the target was saturated


@dataclass(frozen=True)
class QFormat:
    """A signed fixed-point format in the CMSIS style: ``bits`` wide, ``frac`` fractional
    bits (value = int / 2^frac). ``Q15`` is q15_t (Q0.15, int16)."""

    frac: int
    bits: int = 16

    @property
    def name(self) -> str:
        return f"Q{self.bits - 1 - self.frac}.{self.frac}"

    @property
    def one(self) -> int:
        """The integer that stands for 1.0 (may not fit: Q15 cannot hold +1.0)."""
        return 1 << self.frac

    @property
    def int_min(self) -> int:
        return -(1 << (self.bits - 1))

    @property
    def int_max(self) -> int:
        return (1 << (self.bits - 1)) - 1


Q15 = QFormat(15)  # tanh output, hidden activations (int16)
Q14 = QFormat(14)  # network input: mapminmax's [-1, 1] with room to [-2, 2) (int16)
Q12 = QFormat(12, 32)  # pre-activation / tanh input (int32)
Q30 = QFormat(30, 32)  # sin/cos (int32: sin(90 deg) = 2^30 is exact)


@dataclass(frozen=True)
class NetworkSpec:
    """Data path of the network (firmware_sim/firmware/ik/nn.py)."""

    input_q: QFormat = Q14
    pre_q: QFormat = Q12
    act_q: QFormat = Q15
    out_shift: int = 16  # head: lower + ((t_q15 + OUT_OFFSET) * range_mdeg >> 16)

    @property
    def out_offset(self) -> int:
        """t_q15 + 2^15 in [0, 2^16): tanh's [-1, 1) moved onto [0, 1)."""
        return self.act_q.one


@dataclass(frozen=True)
class TanhSpec:
    """The tanh table: ``segments`` over [0, in_max) of Q12 input, odd symmetry, linear
    interpolation; |x| >= 8.0 saturates (1 - tanh(8) = 2.3e-7, below one Q15 LSB)."""

    in_q: QFormat = Q12
    out_q: QFormat = Q15
    segments: int = 256
    in_range: int = 8  # the table covers [0, 8.0)

    @property
    def in_max(self) -> int:
        """The input clamp in Q12 (8 << 12)."""
        return self.in_range << self.in_q.frac

    @property
    def entries(self) -> int:
        return self.segments + 1

    @property
    def seg_shift(self) -> int:
        """log2 of a segment's width in Q12 units."""
        return (self.in_max // self.segments).bit_length() - 1


@dataclass(frozen=True)
class TrigSpec:
    """Sine/cosine: a quarter-wave Q30 table over a 32-bit binary angle (BAM, 2^32 a turn).

    ``mdeg_to_bam_mult`` = round(2^56 / 360000): BAM per mdeg in Q24; its error is 0.003 BAM
    per quarter turn, so every multiple of 90 deg up to +-16000 deg maps exactly onto a
    quadrant edge and the error stays below 1e-9 deg."""

    q: QFormat = Q30
    seg_bits: int = 8  # 2^8 segments per quarter turn (2^8 + 1 entries)
    quarter_bits: int = 30  # a quarter turn is 2^30 BAM: the quadrant is bam >> 30
    mdeg_to_bam_mult: int = 200159983439
    mdeg_to_bam_shift: int = 24
    mdeg_max: int = 1 << 24  # domain of mdeg_to_bam (products stay below 2^63)

    @property
    def quarter_bam(self) -> int:
        return 1 << self.quarter_bits

    @property
    def entries(self) -> int:
        return (1 << self.seg_bits) + 1

    @property
    def frac_bits(self) -> int:
        """Bits of the in-segment fraction of a quarter-turn position."""
        return self.q.frac - self.seg_bits


@dataclass(frozen=True)
class KinSpec:
    """Integer FK (kin.py): link products um x Q30 in int64; the radial distance is kept in
    Q8 um before the yaw rotation."""

    max_reach_um: int = 1 << 21  # 2.1 m: keeps every FK and Jacobian product inside int64
    jac_bits: int = 14  # Jacobian entries scaled to |J| < 2^14 (kin.jac_shift)
    r_frac: int = 8  # r in Q8 um before the yaw rotation


@dataclass(frozen=True)
class RefineSpec:
    """Damped-least-squares refinement (refine.py) and its reciprocal (intmath.recip_q30)."""

    rad_to_mdeg: int = 57296  # 180000 / pi = 57295.78: a 4e-6 relative step error, harmless
    y_frac: int = 24  # 2^Y_FRAC A^-1 e
    yaw_frac: int = 20  # yaw step in rad Q20 before the conversion to mdeg
    s_max: int = 1 << 40  # saturation of sum J y
    recip_bits: int = 15  # divisor bits kept by recip_q30 (the step needs ~1e-4 relative)
    recip_frac: int = 30  # the reciprocal is 2^30 / d
    lambda2_j_min: int = 1 << 8  # det(A) >= 2^16 for the reciprocal's shifts
    lambda2_yaw_min_um2: int = 1 << 10
    pitch_limit_mdeg: int = 1 << 30  # a pitch target saturates here before it is wrapped


NETWORK = NetworkSpec()
TANH = TanhSpec()
TRIG = TrigSpec()
KIN = KinSpec()
REFINE = RefineSpec()

# The tables' cycle coefficients (computed by ik_net/cost_model.py, written by the exporter):
# cycles = BASE + NETWORK + (steps + 1 + reseeds) * FK + steps * STEP + solves * SOLVE
#          + projected * PROJECT + reseeds * RESEED
CYCLE_KEYS = (
    "CYCLES_BASE", "CYCLES_NETWORK", "CYCLES_FK", "CYCLES_STEP", "CYCLES_SOLVE", "CYCLES_PROJECT", "CYCLES_RESEED",
)


def solve_cycles(t, steps, solves, projected, reseeds=0):
    """Estimated Cortex-M4 cycles of one solve from the tables' coefficients and its path:
    ``steps`` and ``solves`` summed over every pass, ``reseeds`` the passes after the first
    (each starts with its own FK; ik/seeds.py).

    Plain ``+`` and ``*``: works on ints (the firmware) and on int64 arrays (fixed_vec);
    ``projected`` is a bool (or bool array)."""
    return (
        t.CYCLES_BASE + t.CYCLES_NETWORK + (steps + 1 + reseeds) * t.CYCLES_FK
        + steps * t.CYCLES_STEP + solves * t.CYCLES_SOLVE + projected * t.CYCLES_PROJECT
        + reseeds * t.CYCLES_RESEED
    )
