"""`armctl crosscheck`: the C twin built with arm-none-eabi-gcc, run on an emulated Cortex-M4
(unicorn), equals the Python firmware IK bit for bit at -O2 and -Os; the ELF sizes, the stack
paint, the cycle table and the instruction counting are checked on their own; a corrupted
table or result is caught; bad CLI input gives a clear error. Skips, saying what to install,
where the toolchain or the emulator is missing."""

from __future__ import annotations

import json
import struct
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from armctl.cli.main import main as armctl
from firmware_sim.generated import ik_tables_paper4dof
from ik_net.crosscheck import cycles as cy
from ik_net.crosscheck.measured import MEASURED_FILE, measured_cost, record

N_TARGETS = 2000  # per optimisation level: about 10 s each on the emulator


@pytest.fixture(scope="module")
def toolchain():
    from ik_net.crosscheck.runner import EmulatorMissingError, require_emulator
    from ik_net.crosscheck.toolchain import ToolchainMissingError, find_toolchain

    try:
        tc = find_toolchain()
        require_emulator()
    except (ToolchainMissingError, EmulatorMissingError) as exc:
        pytest.skip(str(exc))
    return tc


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("crosscheck")


@pytest.fixture(scope="module")
def source(toolchain, work):
    from ik_net.arm import load_arm
    from ik_net.crosscheck.check import prepare_source

    return prepare_source(load_arm("paper4dof"), None, None, work)


@pytest.fixture(scope="module")
def image(toolchain, source, work):
    from ik_net.crosscheck.toolchain import build_image

    return build_image(toolchain, source.c_dir, work / "img", "O2")


@pytest.mark.parametrize("opt", ["O2", "Os"])
def test_bit_exact_on_the_emulated_cortex_m4(source, work, opt):
    from ik_net.crosscheck.check import crosscheck

    rep = crosscheck(source, opt, N_TARGETS, work)
    assert rep["n_targets"] == N_TARGETS
    assert rep["mismatches"] == [] and rep["bit_exact"]
    assert set(rep["targets_by_kind"]) == {"edge", "limits", "reachable", "wild", "huge", "pitch"}
    ins, cyc = rep["instructions"], rep["cycles"]
    assert 1_000 < ins["mean"] <= ins["p99"] <= ins["max"] < 100_000
    assert ins["mean"] < cyc["mean"] < 3 * ins["mean"]  # the M4 averages 1..3 cycles an instruction
    assert rep["cycles_best"]["mean"] < cyc["mean"] < rep["cycles_worst"]["mean"]
    # the estimate the solver reports, averaged over the same targets, and its correction
    assert rep["correction_factor"] == pytest.approx(cyc["mean"] / rep["estimate"]["mean"], rel=1e-3)
    assert rep["within_20pct_after_correction"] > 0.9
    assert rep["kernels_measured"]["rel_residual_p99"] < 0.2
    assert rep["goals"] == {"flash_ik_le_8192": True, "stack_le_1024": True}


def test_every_solver_path_is_covered(source):
    from firmware_sim.firmware.ik.solver import IkSolver
    from ik_net.crosscheck.check import python_outputs
    from ik_net.crosscheck.targets import INT32_MAX, INT32_MIN, make_jobs

    jobs = make_jobs(source.arm, IkSolver(source.tables, source.arm_consts), N_TARGETS)
    status = [out[0] for out in python_outputs(source, jobs)]
    assert 0 in status and any(s & 1 for s in status) and any(s & 2 for s in status)
    targets = {(j.x_um, j.y_um, j.z_um) for j in jobs}
    assert {(0, 0, 0), (INT32_MAX,) * 3, (INT32_MIN,) * 3} <= targets
    assert make_jobs(source.arm, IkSolver(source.tables, source.arm_consts), N_TARGETS) == jobs  # seeded


def test_elf_sizes_are_plausible(toolchain, image):
    from ik_net.cost_model import flash_bytes
    from ik_net.crosscheck.elfsize import read_sizes

    s = read_sizes(image.elf)
    out = subprocess.run([toolchain.gcc.replace("gcc", "size"), "-A", str(image.elf)], capture_output=True, text=True)
    sections = {ln.split()[0]: int(ln.split()[1]) for ln in out.stdout.splitlines() if ln.startswith(".")}
    assert s.text_bytes == sections[".text"] + sections[".isr_vector"]
    assert s.rodata_bytes == sections[".rodata"] + sections.get(".ARM.exidx", 0)
    assert s.flash_bytes == s.text_bytes + s.rodata_bytes + s.data_bytes
    # no libgcc helper: the far-target divides are the C twin's own div_trunc64
    assert 3_000 < s.ik_code_bytes < 6_000 and s.libgcc_bytes == 0 and 0 < s.harness_bytes < 400
    assert s.ik_code_bytes + s.libgcc_bytes + s.harness_bytes <= s.text_bytes
    tables = flash_bytes(ik_tables_paper4dof)["total"]  # the cost model's count of the tables
    assert abs(s.ik_rodata_bytes - tables) < 0.05 * tables
    assert s.ram_static_bytes == 0  # the IK keeps no state between solves
    assert s.stack_reserved_bytes == 4096


def test_stack_paint_detects_usage(image):
    from ik_net.crosscheck.runner import CortexM4

    cm = CortexM4(image)
    boot = cm.stack_high_water_bytes()
    assert 0 < boot < 64  # Reset_Handler -> harness_main with no job
    cm.solve([(200_000, 10_000, 150_000, None)])
    used = cm.stack_high_water_bytes()
    assert 200 < used <= 1024
    cm.paint_stack()
    assert cm.stack_high_water_bytes() == 0
    lo = cm.sym["_sstack"]
    cm.poke(lo + 8, b"\x00\x00\x00\x00")  # a word written deep down is found
    assert cm.stack_high_water_bytes() == cm.stack_top() - (lo + 8)


def test_block_count_equals_instruction_count(image):
    from ik_net.crosscheck.runner import CortexM4

    jobs = [(200_000, 10_000, 150_000, None), (0, 0, 0, None), (900_000, -5, 3, None), (180_000, 0, 200_000, 45_000)]
    by_block = CortexM4(image, "block").solve(jobs)
    by_insn = CortexM4(image, "code").solve(jobs)  # UC_HOOK_CODE
    assert by_block == by_insn
    assert len({r.instructions for r in by_block}) == len(jobs)


def test_a_corrupted_table_or_result_is_a_mismatch(source, image):
    from ik_net.crosscheck.check import mismatches, python_outputs
    from ik_net.crosscheck.runner import CortexM4
    from ik_net.crosscheck.targets import Job

    jobs = [Job(200_000, 10_000, 150_000, None, "reachable"), Job(150_000, -40_000, 220_000, None, "reachable")]
    want = python_outputs(source, jobs)
    cm = CortexM4(image)
    runs = cm.solve([j.as_tuple() for j in jobs])
    assert mismatches(jobs, runs, want) == []
    bad = replace(runs[1], joints_mdeg=(runs[1].joints_mdeg[0] + 1, *runs[1].joints_mdeg[1:]))
    found = mismatches(jobs, [runs[0], bad], want)
    assert [m["target_um"] for m in found] == [[150_000, -40_000, 220_000]]
    w0 = cm.sym["W_0"]  # the first weight of the first layer, in the emulated flash
    (first,) = struct.unpack("<h", bytes(cm.uc.mem_read(w0, 2)))
    cm.poke(w0, struct.pack("<h", first + 500))
    assert len(mismatches(jobs, cm.solve([j.as_tuple() for j in jobs]), want)) == 2


def test_cycle_table():
    ldr = cy.Insn(0x100, 2, "ldr", "r0, [r1, #4]")
    assert cy.classify(ldr).cycles == (2, 1, 2)
    assert cy.classify(ldr, "load").cycles == (1, 1, 2)  # pipelined after a load (worst: not)
    assert cy.classify(cy.Insn(0, 4, "sdiv", "r0, r1, r2")).cycles == (12, 2, 12)
    assert cy.classify(cy.Insn(0, 4, "umull", "r0, r1, r2, r3")).cycles == (1, 1, 1)
    pop = cy.classify(cy.Insn(0, 4, "pop.w", "{r4, r5, r6, r7, r8, pc}"))
    assert pop.cycles == (7, 7, 7) and pop.writes_pc
    assert cy.classify(cy.Insn(0, 4, "push", "{r4-r7, lr}")).cycles == (6, 6, 6)
    assert cy.classify(cy.Insn(0, 2, "bne.n", "8000204")).writes_pc
    assert cy.classify(cy.Insn(0, 2, "movlt", "r3, r8")).cycles == (1, 1, 1)  # inside an IT block
    assert cy.classify(cy.Insn(0, 2, "itte", "ge")).cycles == (1, 0, 1)
    with pytest.raises(cy.UnknownInstructionError):
        cy.classify(cy.Insn(0, 4, "vadd.f32", "s0, s1, s2"))
    text = (
        " 8000204:\tf930 3b02 \tldrsh.w\tr3, [r0], #2\n"
        " 8000208:\tf854 5b04 \tldr.w\tr5, [r4], #4\n"
        " 800020c:\tfb05 f303 \tmul.w\tr3, r5, r3\n"
        " 8000210:\t189a      \tadds\tr2, r3, r2\n"
        " 8000218:\td1f4      \tbne.n\t8000204 <network+0x140>\n"
        " 8000380:\t20000000 \t.word\t0x20000000\n"
    )
    insns = cy.parse_objdump(text)
    assert sorted(insns) == [0x8000204, 0x8000208, 0x800020C, 0x8000210, 0x8000218]
    block = cy.CostTable(insns).run(0x8000204, 0x8000212 - 0x8000204)  # LDRSH, LDR (pipelined), MUL, ADDS
    assert (block.n_insns, block.cycles, block.ends_in_branch) == (4, (2 + 1 + 1 + 1, 1 + 1 + 1 + 1, 2 + 2 + 1 + 1), False)
    assert cy.CostTable(insns).run(0x8000218, 2).ends_in_branch


def test_cli_json_keys_and_exit_code(toolchain, capsys):
    assert armctl(["crosscheck", "--n", "40", "--opt", "Os", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    for key in ("arm", "model_hash", "opt", "n_targets", "bit_exact", "n_mismatches", "flash_bytes", "flash_ik_bytes",
                "ram_static_bytes", "stack_bytes", "instructions", "cycles", "estimate", "correction_factor",
                "kernels_measured", "timing_source", "assumptions"):  # fmt: skip
        assert key in rep, key
    assert rep["opt"] == "Os" and rep["n_targets"] == 40 and rep["bit_exact"]


def test_cli_bad_inputs(tmp_path, capsys):
    assert armctl(["crosscheck", "--n", "0"]) == 2
    assert "--n must be between 1" in capsys.readouterr().err
    assert armctl(["crosscheck", "--image", str(tmp_path / "nope")]) == 2
    assert "no such directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        armctl(["crosscheck", "--opt", "O3"])
    assert "invalid choice" in capsys.readouterr().err


def test_cli_image_of_other_tables_is_refused(toolchain, tmp_path, capsys):
    assert armctl(["export", "--arm", "paper4dof-strict", "--c", str(tmp_path)]) == 0
    capsys.readouterr()
    assert armctl(["crosscheck", "--image", str(tmp_path), "--n", "10"]) == 1
    err = capsys.readouterr().err
    assert "differ from arm 'paper4dof'" in err and "Traceback" not in err
    assert armctl(["crosscheck", "--image", str(tmp_path), "--arm", "paper4dof-strict", "--n", "30"]) == 0


def test_cli_without_toolchain_says_what_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))
    assert armctl(["crosscheck", "--n", "10"]) == 3
    assert "apt-get install gcc-arm-none-eabi" in capsys.readouterr().err


def test_measured_cost_is_recorded_for_the_shipped_tables(tmp_path):
    for opt in ("O2", "Os"):
        m = measured_cost("paper4dof", opt, ik_tables_paper4dof)
        assert m is not None, f"no measurement for paper4dof/{opt}: run `armctl crosscheck --opt both --record`"
        assert m.bit_exact and m.n_targets >= 10_000
        assert m.instructions_mean < m.cycles_mean < m.cycles_max
        assert m.correction_factor == pytest.approx(m.cycles_mean / m.estimate_mean, rel=1e-3)
        assert m.flash_ik_bytes <= 8192 and m.stack_solve_bytes < m.stack_bytes <= 1024 and m.ram_static_bytes == 0
    other = type("Tables", (), {"MODEL_HASH": "0" * 16, "ARM_HASH": ik_tables_paper4dof.ARM_HASH})
    assert measured_cost("paper4dof", "O2", other) is None  # stale for another model
    assert measured_cost("nosuch-arm", "O2") is None
    doc = json.loads(MEASURED_FILE.read_text())
    report = dict(doc["entries"]["paper4dof/O2"])
    fake = {
        "arm": "x", "opt": "O2", "arm_hash": "a", "model_hash": "m", "table_hash": "t", "toolchain": "gcc",
        "n_targets": 5, "bit_exact": True, "instructions": {"mean": 1.0, "p99": 2.0, "max": 3},
        "cycles": {"mean": 2.0, "p99": 3.0, "max": 4}, "by_kind": {}, "estimate": {"mean": 1.0},
        "correction_factor": 2.0, "kernels_measured": report["kernels"], "flash_bytes": 9, "flash_ik_bytes": 8,
        "ram_static_bytes": 0, "stack_bytes": 7, "stack_solve_bytes": 6, "timing_source": "TRM", "assumptions": "none",
        "layer_sizes": [3, 4, 4],
    }  # fmt: skip
    path = record([fake], tmp_path / "m.json")
    got = measured_cost("x", "O2", path=path)
    assert (got.cycles_mean, got.estimate_reachable_mean, got.stack_bytes) == (2.0, 1.0, 7)
    assert list(got.layer_sizes) == [3, 4, 4]
