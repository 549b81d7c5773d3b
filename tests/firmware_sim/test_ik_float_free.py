"""The firmware is integer-only: an AST scan of every module under firmware_sim/firmware (all
of it, whoever wrote it) and of the generated tables, and a run of the IK on ints only."""

from __future__ import annotations

import ast
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware_sim" / "firmware"
GENERATED = ROOT / "firmware_sim" / "generated"
BANNED_MODULES = {"math", "cmath", "numpy", "torch", "decimal", "fractions", "statistics", "ik_net", "hostlink"}


def violations(path: Path, root: Path = ROOT) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        where = f"{path.relative_to(root)}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Constant) and isinstance(node.value, (float, complex)):
            out.append(f"{where}: float literal {node.value!r}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("float", "complex"):
            out.append(f"{where}: {node.func.id}() call")
        elif isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.Div):
            out.append(f"{where}: true division '/' (use // with C semantics, or shifts)")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            exp = node.right
            if isinstance(exp, ast.UnaryOp) and isinstance(exp.op, ast.USub):
                out.append(f"{where}: negative power (a float)")
        elif isinstance(node, ast.Import):
            out += [f"{where}: import {a.name}" for a in node.names if a.name.split(".")[0] in BANNED_MODULES]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] in BANNED_MODULES:
                out.append(f"{where}: from {node.module} import ...")
    return out


def firmware_files() -> list[Path]:
    return sorted(FIRMWARE.rglob("*.py")) + sorted(GENERATED.glob("*.py"))


def test_scan_finds_the_ik_and_the_tables():
    names = {p.name for p in firmware_files()}
    assert {"solver.py", "nn.py", "trig.py", "refine.py", "ik_tables_paper4dof.py"} <= names


@pytest.mark.parametrize("path", firmware_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_float_no_division_no_math(path: Path):
    assert violations(path) == []


def test_scanner_catches_each_kind(tmp_path: Path):
    bad = tmp_path / "bad.py"
    bad.write_text("import math\nfrom numpy import zeros\nx = 1.5\ny = float(3)\nz = 7 / 2\nw = 2 ** -1\nz /= 3\n")
    kinds = " ".join(violations(bad, root=tmp_path))
    for word in ("import math", "numpy", "float literal", "float() call", "true division", "negative power"):
        assert word in kinds


def test_generated_tables_are_plain_integers_and_import_fast():
    import importlib
    import sys

    name = "firmware_sim.generated.ik_tables_paper4dof"
    sys.modules.pop(name, None)
    t0 = time.perf_counter()
    mod = importlib.import_module(name)
    assert time.perf_counter() - t0 < 0.5
    for key, value in vars(mod).items():
        if key.isupper():
            assert _plain(value), key


def _plain(v) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, str)):
        return True
    return isinstance(v, tuple) and all(_plain(x) for x in v)


def test_solver_runs_on_ints_only():
    from firmware_sim.firmware.ik.solver import IkSolver
    from firmware_sim.generated import arm_paper4dof, ik_tables_paper4dof

    solver = IkSolver(ik_tables_paper4dof, arm_paper4dof)
    for target in ((163900, 17220, 211000), (0, 0, 0), (10**12, -(10**12), 5), (-250000, 3, -1)):
        sol = solver.solve(*target)
        values = (sol.status, sol.cycles, *sol.joints_mdeg, *sol.reached_um)
        assert all(type(v) is int for v in values), sol
    assert all(type(v) is int for v in solver.fk_um((45000, 30000, 30000, 45000)))
