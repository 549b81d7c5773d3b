"""Operation counts of the firmware IK and an estimate of Cortex-M4 cycles, flash and RAM.

Each kernel of the firmware (firmware_sim/firmware/ik, and its C twin) is counted by hand
from its code: multiplies (32 x 32 -> 32 or -> 64, one instruction on the M4), MACs (16 x 16
+ 64, SMLALD-class), table look-ups (two loads + address arithmetic), divides (SDIV for 32
bits; a 64-bit divide is a libgcc ``__aeabi_ldivmod`` call), branches, and plain ALU
operations (add, shift, compare, saturate, move). The per-operation costs below are
Cortex-M4 figures (ARM DDI 0439B, "Cortex-M4 instruction timings"), rounded up:

====================  ======  ==================================================
operation             cycles  why
====================  ======  ==================================================
alu                   1       ADD/SUB/LSL/ASR/CMP/SSAT/MOV, single cycle
mul                   1       MUL, SMULL, SMLAL (32x32->64 is single cycle on M4)
mul64                 3       64 x 64 -> 64 (two MLA + UMULL) where an operand exceeds 32 bits
mac                   2       s16 x s16 + s64 (SMLALD does two per cycle; the two LDRs
                              that feed it dominate: 2 cycles per MAC is conservative)
lookup                4       two LDRs (2 + 1 pipelined) and the index arithmetic
div32                 12      SDIV worst case (2..12)
div64                 100     __aeabi_ldivmod, 64/64 bits in software (typically 40..140)
branch                3       taken branch refills the 3-stage pipeline (1 + P, P = 1..3)
call                  6       BL + push/pop of callee-saved registers
load                  2       a table constant or a stacked variable
====================  ======  ==================================================

Per-solve totals come from these counts and the path the solver took (steps, solves):
``cycles = BASE + NETWORK + (steps + 1 + reseeds) * FK + steps * STEP + solves * SOLVE`` (+ PROJECT
for a target beyond the reach sphere, + RESEED per pass from a second seed,
firmware_sim/firmware/ik/seeds.py); the firmware solver reports exactly this for every solve.
``worst_case_cycles`` bounds it over every path the solver can take.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from types import SimpleNamespace

from firmware_sim.firmware.ik import spec

# Issue 4's budget: one firmware solve in 5,000 cycles, 50 us on a 100 MHz reference core.
# Keys that name 100 MHz (`us_at_100mhz_mean`, bench `core_hz`) are computed at this clock;
# the modelled board's own clock is firmware_sim.board.BOARD.cpu_hz.
CYCLE_BUDGET = 5000
REFERENCE_CPU_HZ = 100_000_000
REFERENCE_TICK_HZ = 1000  # `share_of_1khz_tick_mean`

CYCLES_PER_OP: dict[str, int] = {
    "alu": 1,
    "mul": 1,
    "mul64": 3,
    "mac": 2,
    "lookup": 4,
    "div32": 12,
    "div64": 100,
    "branch": 3,
    "call": 6,
    "load": 2,
}


def cycles(ops: Counter) -> int:
    return int(sum(CYCLES_PER_OP[k] * v for k, v in ops.items()))


def tanh_ops() -> Counter:
    # SSAT-style clamp (2), branch-free abs (2), index shift and mask (2), end-of-table test
    # (branch), two loads (lookup), subtract, multiply, round shift (2), add, conditional
    # negate (2, IT block)
    return Counter(alu=12, branch=1, lookup=1, mul=1)


def neuron_ops(n_in: int) -> Counter:
    # bias load + 64-bit shift into the accumulator (3), n_in MACs, 64-bit round shift
    # (ADDS/ADC + two shifts + ORR: 5), saturation to int32 (compare high word: 3 + branch),
    # tanh, store
    return Counter(mac=n_in, load=2, alu=12, branch=1) + tanh_ops()


def network_ops(layer_sizes: tuple[int, ...]) -> Counter:
    ops = Counter()
    # input: 3 x (sub, SMULL, 64-bit round shift, sat16)
    ops += Counter(mul=3, alu=3 * 6, load=6)
    for n_in, n_out in zip(layer_sizes[:-1], layer_sizes[1:], strict=True):
        for _ in range(n_out):
            ops += neuron_ops(n_in)
        ops += Counter(call=1, branch=n_out)  # layer call, loop back-edges
    # head: (t + 32768) * range, round shift, add lower
    ops += Counter(mul=layer_sizes[-1], alu=4 * layer_sizes[-1], load=2 * layer_sizes[-1])
    return ops


def sincos_ops() -> Counter:
    # mdeg -> BAM (SMULL + round shift), quadrant logic, interpolation: for sin and cos
    one = Counter(alu=9, branch=2, lookup=1, mul=1)
    return Counter(mul64=1, alu=3) + one + one


def fk_ops() -> Counter:
    ops = Counter()
    for _ in range(4):  # yaw and three cumulative pitch angles
        ops += sincos_ops()
    ops += Counter(alu=6)  # cumulative angles
    ops += Counter(mul=6)  # a_k cos, a_k sin (um x Q30 -> int64)
    ops += Counter(alu=2 * 10)  # 64-bit sums of r and h
    ops += Counter(mul64=2, alu=3 * 4)  # r_q8 x cos/sin yaw, round shifts, z
    ops += Counter(call=1)
    return ops


def step_ops() -> Counter:
    """One refinement step outside the 2 x 2 solves: error, rotation, yaw step, Jacobian,
    limit checks, clamping."""
    ops = Counter(alu=3 * 2)  # error components (64-bit subtract)
    ops += Counter(mul=4, alu=2 * 4 + 6, branch=3)  # rotate into (r, t), round shifts, clamps
    ops += Counter(mul=2, mul64=2, div32=1, alu=12, branch=2)  # yaw: r^2 + l^2, CLZ, recip, step
    ops += Counter(alu=6 * 2 + 6 * 4)  # suffix sums and round shifts of the Jacobian
    ops += Counter(alu=4 * 3, branch=4 * 2)  # apply steps, clamp to limits
    ops += Counter(call=1, branch=2)  # loop control, stop test (3 squares + compare)
    ops += Counter(alu=4 + 4, branch=1)  # joints unchanged by the last step? keep a copy
    ops += Counter(mul=3, alu=4)
    return ops


def solve_ops_2x2() -> Counter:
    """One 2 x 2 damped least-squares solve over (up to) 3 columns, plus its freeze check."""
    ops = Counter(mul=9, alu=9)  # J J^T (3 columns x 3 entries, int64 accumulate)
    ops += Counter(mul64=2, alu=4)  # det (products of values up to 2^30: SMULL)
    ops += Counter(mul64=4, alu=4)  # adj(A) e
    ops += Counter(div32=1, alu=8, mul64=2, branch=1)  # recip_q30 (CLZ, shift, SDIV), y0, y1
    ops += Counter(mul64=6, alu=3 * 6, mul=3, branch=3 * 2)  # J^T y, sat, rad->mdeg, clamp
    ops += Counter(alu=3 * 4, branch=3 * 2)  # freeze test per column
    return ops


def reseed_ops() -> Counter:
    """One pass from a second seed, outside its FK and steps: the seed (a yaw half turn with
    its range test, three mirrored or clamped pitch angles), the clamp to the limits, the
    comparison with the best pass and the copy of the better one (joints and FK parts)."""
    ops = Counter(alu=6, branch=3)  # yaw +-180 deg and its two range tests
    ops += Counter(alu=3 * 4, load=6)  # mirror / release of three pitch angles
    ops += Counter(alu=4 * 2, branch=4 * 2)  # clamp of four joints
    ops += Counter(alu=4, branch=2, load=4 + 26)  # best-pass test, copy of q and fk_parts_t
    ops += Counter(call=2)  # the seed function and the refinement loop
    return ops


def base_ops() -> Counter:
    # entry, target saturation, reach-sphere test (3 squares), status flags, limit clamps
    return Counter(call=2, alu=16 + 8, branch=7, load=8, mul=3)  # + clamp of the network's joints


def project_ops() -> Counter:
    """A target beyond the reach sphere: integer sqrt (up to 31 iterations) and 3 divides, each
    64 iterations of shift and subtract (the C twin's div_trunc64: no libgcc divide)."""
    return Counter(alu=31 * 5 + 8 + 3 * 64 * 8, branch=31 + 2 + 3 * 64, mul64=3)


@dataclass(frozen=True)
class CycleConstants:
    base: int
    network: int
    fk: int
    step: int
    solve: int
    project: int
    reseed: int

    def table_constants(self) -> dict[str, int]:
        """The coefficients under the tables' names (spec.CYCLE_KEYS), as the exporter writes them."""
        values = (self.base, self.network, self.fk, self.step, self.solve, self.project, self.reseed)
        return dict(zip(spec.CYCLE_KEYS, values, strict=True))

    def solve_cycles(self, steps: int, solves: int, projected: bool = False, reseeds: int = 0) -> int:
        """spec.solve_cycles: the one formula the firmware, fixed_vec and the C twin use."""
        return spec.solve_cycles(SimpleNamespace(**self.table_constants()), steps, solves, projected, reseeds)


def counted_cycle_constants(layer_sizes: tuple[int, ...]) -> CycleConstants:
    """The kernels' cycles from the hand operation counts alone (CYCLES_PER_OP)."""
    return CycleConstants(
        base=cycles(base_ops()),
        network=cycles(network_ops(layer_sizes)),
        fk=cycles(fk_ops()),
        step=cycles(step_ops()),
        solve=cycles(solve_ops_2x2()),
        project=cycles(project_ops()),
        reseed=cycles(reseed_ops()),
    )


# The measurement that calibrates the counts: `armctl crosscheck --record` runs the C twin on an
# emulated Cortex-M4 (arm-none-eabi-gcc) and fits cycles per kernel (ik_net/crosscheck).
CALIBRATION_ARM = "paper4dof"
CALIBRATION_OPT = "O2"


def calibration_ratios() -> dict[str, float] | None:
    """Measured / counted cycles per kernel group, from the recorded Cortex-M4 measurement
    (None when none is recorded). The ratios, not the absolute figures, carry over to another
    network size or arm: the same code runs, only the loop counts differ."""
    from ik_net.crosscheck.measured import measured_cost

    m = measured_cost(CALIBRATION_ARM, CALIBRATION_OPT)
    if m is None:
        return None
    c = counted_cycle_constants(tuple(m.layer_sizes))
    k = m.kernels
    per_step = k["per_step"] / (c.fk + c.step)  # one refinement step: an FK and the step
    fk = c.fk * per_step
    fixed = (k["fixed"] - fk) / (c.base + c.network)  # base + network + the first FK
    out = {"fixed": fixed, "per_step": per_step, "per_solve": k["per_solve"] / c.solve,
           "projected": k["projected"] / c.project}
    if "per_reseed" in k:  # one reseed pass outside its steps: its FK and the seed
        out["reseed"] = max(0.0, k["per_reseed"] - fk) / c.reseed
    return out


def cycle_constants(layer_sizes: tuple[int, ...], calibrated: bool = True) -> CycleConstants:
    """The cost model's kernel cycles: the operation counts, scaled per kernel group by the
    Cortex-M4 measurement when one is recorded (``calibrated``). These are what the exporter
    writes into the tables, so the firmware's cycle-budget telemetry and `armctl eval`'s cost
    block report the calibrated estimate."""
    c = counted_cycle_constants(layer_sizes)
    r = calibration_ratios() if calibrated else None
    if r is None:
        return c
    return CycleConstants(
        base=round(c.base * r["fixed"]),
        network=round(c.network * r["fixed"]),
        fk=round(c.fk * r["per_step"]),
        step=round(c.step * r["per_step"]),
        solve=round(c.solve * r["per_solve"]),
        project=round(c.project * r["projected"]),
        reseed=round(c.reseed * r.get("reseed", r["per_step"])),
    )


# refine.refine_step: a 2 x 2 solve, one more per freeze that leaves a joint active (the
# last one's ends the loop without a solve), and the stall step's, which runs only with two or
# more columns active: 3 solves (all active, stall) + ... at most 3 in every case.
MAX_SOLVES_PER_STEP = 3


def worst_case_cycles(tables, n_reseeds: int | None = None) -> dict[str, int]:
    """The most cycles one solve can take, from the tables' coefficients: every pass (the
    network's MAX_STEPS_SLOW, the second seeds' seeds.RESEED_STEP_BUDGET between them) runs
    its step limit with MAX_SOLVES_PER_STEP solves a step.
    A target beyond the reach sphere gets the projection but no second seed (solver.py), a
    pitch target neither, so the position solve inside the sphere is the worst path."""
    from firmware_sim.firmware.ik.seeds import RESEED_STEP_BUDGET, RESEEDS

    t = tables
    r = len(RESEEDS) if n_reseeds is None else n_reseeds
    steps = max(t.MAX_STEPS, t.MAX_STEPS_SLOW) + (RESEED_STEP_BUDGET if r else 0)
    position = spec.solve_cycles(t, steps, steps * MAX_SOLVES_PER_STEP, False, r)
    first = max(t.MAX_STEPS, t.MAX_STEPS_SLOW)
    far = spec.solve_cycles(t, first, first * MAX_SOLVES_PER_STEP, True, 0)
    return {"steps": steps, "reseeds": r, "cycles": max(position, far)}


def flash_bytes(tables) -> dict[str, int]:
    """Flash (read-only data) of the tables, bytes, as the generated C lays them out.
    ``tables`` is a tables module (or namespace): constants as in ik_net.export.constants."""
    n_rows = sum(tables.LAYER_SIZES[1:])
    weights = 2 * sum(len(w) for w in tables.W)
    biases = 2 * sum(len(b) for b in tables.B)
    shifts = 2 * n_rows  # int8 bias shift and accumulator shift per output row
    layer_descr = 20 * (len(tables.LAYER_SIZES) - 1)  # n_in, n_out and 4 pointers
    io = 3 * (4 + 8 + 1) + 4 * (4 + 4)  # input mid/mult/shift, head lower/range
    tanh = 2 * len(tables.TANH_TABLE_Q15)
    sin = 4 * len(tables.SIN_TABLE_Q30)
    arm = 4 * 4 * 4  # offsets, link lengths, lower and upper limits (int32)
    out = {
        "weights": weights,
        "biases": biases,
        "shifts": shifts + layer_descr,
        "io_scaling": io,
        "tanh_table": tanh,
        "sin_table": sin,
        "arm_constants": arm,
    }
    out["total"] = sum(out.values())
    return out


def ram_bytes(tables) -> dict[str, int]:
    """Stack of one solve, bytes (estimate from the C twin's locals; no static RAM, no heap).

    Deepest chain: armik_solve_ex (target 24, q 16, three pass_t of 144: the first pass, the
    best reseed and the running one; seed 16, scalars 40) ->
    refine_step (errors 24, jr/jh 48, dq 12, active 12, scalars 24) -> planar_step_mdeg
    (A and y 48) -> recip_q30 (8); or -> network (2 x MAX_WIDTH int32 buffers).
    Each call adds about 24 bytes of saved registers and return address.
    """
    width = max(tables.LAYER_SIZES)
    solve_frame = 24 + 16 + 3 * 144 + 16 + 40
    refine = 24 + 48 + 12 + 12 + 24 + 48 + 8
    network = 2 * 4 * width + 16
    calls = 4 * 24
    return {
        "stack_solve": solve_frame,
        "stack_refine_chain": refine,
        "stack_network": network,
        "call_overhead": calls,
        "stack_total": solve_frame + max(refine, network) + calls,
        "static": 0,
        "heap": 0,
    }


def solve_ops(steps: float, solves: float, layer_sizes: tuple[int, ...], reseeds: float = 0.0) -> dict[str, float]:
    """Operation counts of one solve with the given (mean) steps, 2 x 2 solves and reseeds."""
    total = {k: float(v) for k, v in (base_ops() + network_ops(layer_sizes)).items()}
    parts = ((fk_ops(), steps + 1 + reseeds), (step_ops(), steps), (solve_ops_2x2(), solves), (reseed_ops(), reseeds))
    for counter, times in parts:
        for k, v in counter.items():
            total[k] = total.get(k, 0.0) + v * times
    return total
