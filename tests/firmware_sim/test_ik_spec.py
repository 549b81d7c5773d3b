"""firmware_sim/firmware/ik/spec.py is the one source of the IK's formats: a stdlib-only leaf
that the generated tables, the firmware, ik_net and the C twin agree with."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from firmware_sim.firmware.ik import nn, refine, solver, spec, trig
from firmware_sim.generated import ik_tables_paper4dof, ik_tables_paper4dof_strict

SPEC_PATH = Path(spec.__file__)


def test_spec_imports_only_the_stdlib():
    tree = ast.parse(SPEC_PATH.read_text())
    mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert mods == {"__future__", "dataclasses"}


def test_formats_and_derived_values():
    assert (spec.Q15.name, spec.Q14.name, spec.Q12.name, spec.Q30.name) == ("Q0.15", "Q1.14", "Q19.12", "Q1.30")
    assert (spec.Q15.int_min, spec.Q15.int_max, spec.Q30.one) == (-32768, 32767, 1 << 30)
    assert spec.TANH.in_max == 8 << 12 and spec.TANH.seg_shift == 7 and spec.TANH.entries == 257
    assert spec.TRIG.quarter_bam == 1 << 30 and spec.TRIG.entries == 257 and spec.TRIG.frac_bits == 22
    assert spec.TRIG.mdeg_to_bam_mult == round(2**56 / 360000)
    assert spec.NETWORK.out_offset == 32768 and spec.NETWORK.out_shift == 16
    with pytest.raises(AttributeError):
        spec.TANH.segments = 128  # frozen


@pytest.mark.parametrize("tables", [ik_tables_paper4dof, ik_tables_paper4dof_strict])
def test_shipped_tables_have_the_spec_layout(tables):
    assert tables.TABLES_FORMAT == spec.TABLES_FORMAT
    assert tables.TANH_SEG_SHIFT == spec.TANH.seg_shift and len(tables.TANH_TABLE_Q15) == spec.TANH.entries
    assert tables.SIN_SEG_BITS == spec.TRIG.seg_bits and len(tables.SIN_TABLE_Q30) == spec.TRIG.entries
    assert tables.SIN_TABLE_Q30[-1] == spec.Q30.one and tables.TANH_TABLE_Q15[-1] == spec.Q15.int_max


def test_firmware_names_are_the_spec_values():
    assert nn.TANH_IN_MAX_Q12 == spec.TANH.in_max
    assert (trig.MDEG_TO_BAM_MULT, trig.QUARTER_BAM) == (spec.TRIG.mdeg_to_bam_mult, spec.TRIG.quarter_bam)
    assert (refine.RAD_TO_MDEG, refine.Y_FRAC, refine.S_MAX) == (spec.REFINE.rad_to_mdeg, spec.REFINE.y_frac, spec.REFINE.s_max)
    assert (solver.TABLES_FORMAT, solver.STATUS_UNREACHABLE, solver.STATUS_CLAMPED) == (2, 1, 2)


def test_cycle_formula_is_one_function():
    from ik_net.cost_model import cycle_constants

    c = cycle_constants(ik_tables_paper4dof.LAYER_SIZES)
    t = ik_tables_paper4dof
    assert c.table_constants() == {k: getattr(t, k) for k in spec.CYCLE_KEYS}
    want = t.CYCLES_BASE + t.CYCLES_NETWORK + 4 * t.CYCLES_FK + 3 * t.CYCLES_STEP + 5 * t.CYCLES_SOLVE + t.CYCLES_PROJECT
    assert spec.solve_cycles(t, 3, 5, True) == c.solve_cycles(3, 5, True) == want
    assert spec.solve_cycles(t, 0, 0, False) == t.CYCLES_BASE + t.CYCLES_NETWORK + t.CYCLES_FK
    # two passes from second seeds: each adds its own first FK and the seed's cost
    want2 = want - t.CYCLES_PROJECT + 2 * (t.CYCLES_FK + t.CYCLES_RESEED)
    assert spec.solve_cycles(t, 3, 5, False, 2) == c.solve_cycles(3, 5, False, 2) == want2


def test_c_twin_reads_the_spec_not_literals():
    from ik_net.arm import load_arm
    from ik_net.export import make_tables, render_c, spec_defines
    from ik_net.model import load_model

    arm = load_arm("paper4dof")
    h, src = render_c(make_tables(load_model(None), arm), arm)
    assert f"#define ARMIK_TABLES_FORMAT {spec.TABLES_FORMAT}" in h
    assert f"#define ARMIK_UNREACHABLE {spec.STATUS_UNREACHABLE}" in h
    for name, value in spec_defines().items():
        assert f"#define {name} {value}\n" in src, name
    template = (Path(__file__).resolve().parents[2] / "ik_net" / "c_twin" / "armik.c.in").read_text()
    for literal in ("32768", "0x40000000", "0x3FFFFFFF", "<< 30", ", 22)", ", 38)"):
        assert literal not in template, literal
    assert not re.search(r"\b8 << 12\b", template)
