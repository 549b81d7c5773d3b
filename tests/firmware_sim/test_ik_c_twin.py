"""Bit-exactness: the compiled C twin (`armctl export --c`) == the Python firmware IK == the
vectorised numpy engine, on 10,000 random targets plus the edges, with and without pitch."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess

import numpy as np
import pytest

from firmware_sim.firmware.ik.solver import IkSolver
from firmware_sim.generated import arm_paper4dof, ik_tables_paper4dof

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
I3 = ctypes.c_int32 * 3
I4 = ctypes.c_int32 * 4
CC = shutil.which("cc") or shutil.which("gcc")


@pytest.fixture(scope="module")
def c_dir(tmp_path_factory):
    from ik_net.export import export_c

    out = tmp_path_factory.mktemp("armik")
    export_c(out)  # the shipped default model and arm
    return out


@pytest.fixture(scope="module")
def lib(c_dir):
    if CC is None:
        pytest.skip("no C compiler (cc or gcc) on PATH: cannot build the C twin")
    so = c_dir / "armik.so"
    subprocess.run([CC, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(so), str(c_dir / "armik.c")], check=True)
    lib = ctypes.CDLL(str(so))
    lib.armik_solve_ex.argtypes = [I3, ctypes.POINTER(ctypes.c_int32), I4, I3, ctypes.POINTER(ctypes.c_int32)]
    lib.armik_solve_ex.restype = ctypes.c_int
    lib.armik_solve.argtypes = [I3, I4]
    lib.armik_solve.restype = ctypes.c_int
    lib.armik_fk_um.argtypes = [I4, I3]
    return lib


def test_c_builds_strict_c99_without_warnings(c_dir):
    if CC is None:
        pytest.skip("no C compiler (cc or gcc) on PATH")
    cmd = [CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", str(c_dir / "armik.c"), "-o", str(c_dir / "a.o")]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    src = (c_dir / "armik.c").read_text() + (c_dir / "armik.h").read_text()
    code = re.sub(r"/\*.*?\*/", "", src, flags=re.S)  # comments may say "no float"
    for banned in (r"\bfloat\b", r"\bdouble\b", r"\bmalloc\b", r"math\.h", r"stdlib\.h", r"\d\.\d"):
        assert not re.search(banned, code), banned
    assert re.findall(r"#include\s*<(\w+\.h)>", code) == ["stdint.h"]
    assert "int armik_solve(const int32_t target_um[3], int32_t joints_mdeg[4]);" in src
    assert ik_tables_paper4dof.MODEL_HASH in src and arm_paper4dof.ARM_HASH in src


def targets() -> np.ndarray:
    rng = np.random.default_rng(20240)
    from ik_net.arm import load_arm
    from ik_net.data import held_out_targets

    reachable = np.rint(held_out_targets(load_arm("paper4dof"), 6000, 99).p_m * 1e6).astype(np.int64)
    wild = rng.integers(-450_000, 450_000, (3000, 3))
    huge = rng.integers(INT32_MIN, INT32_MAX, (1000, 3), endpoint=True)
    a = arm_paper4dof
    limits = []
    for corner in range(16):  # every corner of the joint box, and its FK
        q = [a.UPPER_MDEG[j] if corner >> j & 1 else a.LOWER_MDEG[j] for j in range(4)]
        limits.append(IkSolver(ik_tables_paper4dof, a).fk_um(q))
    edges = [
        (0, 0, 0), (1, 1, 1), (-1, -1, -1), (INT32_MAX,) * 3, (INT32_MIN,) * 3, (INT32_MAX, INT32_MIN, 0),
        (0, 0, INT32_MAX), (0, 0, INT32_MIN), (310000, 0, 0), (0, 310000, 0), (-310000, 0, 0), (0, 0, 310000),
        (4194304, 4194305, -4194305), (159000, 0, 0), (0, 0, 1),
    ]  # fmt: skip
    return np.concatenate([reachable, wild, huge, np.array(limits + edges, dtype=np.int64)])


def call_c(lib, t, pitch=None):
    j, r, c = I4(), I3(), ctypes.c_int32()
    p = None if pitch is None else ctypes.byref(ctypes.c_int32(int(pitch)))
    status = lib.armik_solve_ex(I3(*(int(v) for v in t)), p, j, r, ctypes.byref(c))
    return status, tuple(j), tuple(r), c.value


def test_c_equals_vectorised_on_10000_targets_and_edges(lib):
    from ik_net.fixed_vec import VecSolver

    tg = targets()
    assert len(tg) >= 10_000
    status, q, reached, cycles = VecSolver(ik_tables_paper4dof, arm_paper4dof).solve(tg)
    mismatches = []
    for i, t in enumerate(tg):
        got = call_c(lib, t)
        want = (int(status[i]), tuple(map(int, q[i])), tuple(map(int, reached[i])), int(cycles[i]))
        if got != want:
            mismatches.append((tuple(t), got, want))
    assert mismatches == []
    assert (status & 1).any() and (status == 0).any() and (status & 2).any()  # every path was taken


def test_c_equals_python_firmware(lib):
    solver = IkSolver(ik_tables_paper4dof, arm_paper4dof)
    tg = targets()
    picks = list(range(0, len(tg), 60)) + list(range(len(tg) - 31, len(tg)))
    for i in picks:
        sol = solver.solve(*map(int, tg[i]))
        assert call_c(lib, tg[i]) == (sol.status, sol.joints_mdeg, sol.reached_um, sol.cycles), tg[i]
        out = I4()
        assert lib.armik_solve(I3(*map(int, tg[i])), out) == sol.status and tuple(out) == sol.joints_mdeg


def test_c_equals_python_with_pitch(lib):
    from ik_net.fixed_vec import VecSolver

    rng = np.random.default_rng(8)
    tg = targets()[::5]
    pitch = rng.integers(-400_000, 400_000, len(tg))
    pitch[:4] = [INT32_MAX, INT32_MIN, 0, 180000]
    status, q, reached, cycles = VecSolver(ik_tables_paper4dof, arm_paper4dof).solve(tg, pitch)
    solver = IkSolver(ik_tables_paper4dof, arm_paper4dof)
    for i in range(len(tg)):
        want = (int(status[i]), tuple(map(int, q[i])), tuple(map(int, reached[i])), int(cycles[i]))
        assert call_c(lib, tg[i], pitch[i]) == want
        if i % 40 == 0:
            sol = solver.solve(*map(int, tg[i]), pitch_mdeg=int(pitch[i]))
            assert (sol.status, sol.joints_mdeg, sol.reached_um, sol.cycles) == want


def test_c_fk_equals_python(lib):
    solver = IkSolver(ik_tables_paper4dof, arm_paper4dof)
    rng = np.random.default_rng(2)
    for q in rng.integers(-100_000, 200_000, (300, 4)):
        out = I3()
        lib.armik_fk_um(I4(*map(int, q)), out)
        assert tuple(out) == solver.fk_um(tuple(map(int, q)))
