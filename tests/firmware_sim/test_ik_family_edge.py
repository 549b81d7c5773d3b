"""The designed test arms on near-limit targets: the Python firmware, the vectorised engine and
the C twin give the same bits (second seeds included), and the firmware's accuracy there.

- tests/fixtures/family_edge.toml: base height, negative limits, mirrored elbow, 270-degree base;
- tests/fixtures/family_overbase.toml: the shoulder turns 0..180 deg (the tip reaches over the
  base, two yaw branches), a radial offset a1, a wrist offset (issue 12)."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.board import BOARD
from firmware_sim.firmware.ik.solver import IkSolver
from ik_net.arm import load_arm
from ik_net.data import held_out_targets
from ik_net.engine_fixed import targets_to_um
from ik_net.evaluate import evaluate
from ik_net.export import arm_namespace, export_c, make_tables, tables_namespace
from ik_net.fixed_vec import VecSolver
from ik_net.model import load_model

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
ARM_FILE = FIXTURES / "family_edge.toml"
MODEL_FILE = FIXTURES / "family_edge_model.json"
OVERBASE_ARM = FIXTURES / "family_overbase.toml"
OVERBASE_MODEL = FIXTURES / "family_overbase_model.json"
ARMS = {"edge": (ARM_FILE, MODEL_FILE), "overbase": (OVERBASE_ARM, OVERBASE_MODEL)}
I3 = ctypes.c_int32 * 3
I4 = ctypes.c_int32 * 4
CC = shutil.which("cc") or shutil.which("gcc")


def call_c(lib, t, pitch=None):
    j, r, c = I4(), I3(), ctypes.c_int32()
    p = None if pitch is None else ctypes.byref(ctypes.c_int32(int(pitch)))
    status = lib.armik_solve_ex(I3(*(int(v) for v in t)), p, j, r, ctypes.byref(c))
    return status, tuple(j), tuple(r), c.value


@pytest.fixture(scope="module", params=sorted(ARMS))
def which(request):
    return request.param


@pytest.fixture(scope="module")
def arm(which):
    return load_arm(ARMS[which][0])


@pytest.fixture(scope="module")
def model_file(which):
    return ARMS[which][1]


@pytest.fixture(scope="module")
def engines(arm, model_file):
    model = load_model(model_file)
    tables = tables_namespace(make_tables(model, arm, model_file.stem))
    arm_ns = arm_namespace(arm)
    return IkSolver(tables, arm_ns), VecSolver(tables, arm_ns)


@pytest.fixture(scope="module")
def near_limit_um(arm):
    return targets_to_um(held_out_targets(arm, 2000, 4242, "limits").p_m)


def test_arms_are_the_ones_designed():
    edge, over = load_arm(ARM_FILE), load_arm(OVERBASE_ARM)
    assert edge.joints[0].d_m == pytest.approx(0.06)
    assert np.rad2deg(edge.upper_rad[0] - edge.lower_rad[0]) == pytest.approx(270.0)
    assert (edge.upper_rad[2] < 0) and edge.joints[2].servo.direction == -1
    assert np.rad2deg([over.lower_rad[1], over.upper_rad[1]]) == pytest.approx([0.0, 180.0])
    assert over.joints[0].a_m == pytest.approx(0.02) and over.joints[1].servo.direction == -1


def test_python_firmware_equals_vectorised_on_near_limit_targets(engines, near_limit_um):
    fw, vec = engines
    status, q, reached, cycles, _, _, _, reseeds = vec.solve_detail(near_limit_um)
    # every 4th target, and every one that needed a second seed
    rows = sorted(set(range(0, len(near_limit_um), 4)) | set(np.flatnonzero(reseeds).tolist()))
    assert (reseeds[rows] > 0).sum() >= 5  # the second seeds are exercised
    for i in rows:
        sol = fw.solve(*map(int, near_limit_um[i]))
        assert (sol.status, sol.joints_mdeg, sol.reached_um, sol.cycles) == (
            int(status[i]), tuple(map(int, q[i])), tuple(map(int, reached[i])), int(cycles[i])
        ), near_limit_um[i]


def test_c_twin_equals_vectorised_on_near_limit_targets(arm, model_file, engines, near_limit_um, tmp_path):
    if CC is None:
        pytest.skip("no C compiler (cc or gcc) on PATH: cannot build the C twin")
    export_c(tmp_path, model_file, arm)
    so = tmp_path / "armik.so"
    subprocess.run([CC, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(so), str(tmp_path / "armik.c")], check=True)
    lib = ctypes.CDLL(str(so))
    lib.armik_solve_ex.argtypes = [I3, ctypes.POINTER(ctypes.c_int32), I4, I3, ctypes.POINTER(ctypes.c_int32)]
    lib.armik_solve_ex.restype = ctypes.c_int
    _, vec = engines
    status, q, reached, cycles = vec.solve(near_limit_um)
    for i in range(len(near_limit_um)):
        want = (int(status[i]), tuple(map(int, q[i])), tuple(map(int, reached[i])), int(cycles[i]))
        assert call_c(lib, near_limit_um[i]) == want, near_limit_um[i]
    pitch = np.random.default_rng(5).integers(-120_000, 120_000, 300)
    status, q, reached, cycles = vec.solve(near_limit_um[:300], pitch)
    for i in range(300):
        want = (int(status[i]), tuple(map(int, q[i])), tuple(map(int, reached[i])), int(cycles[i]))
        assert call_c(lib, near_limit_um[i], pitch[i]) == want


def test_firmware_accuracy_on_the_edge_arm():
    """Issue 12's goals on the edge arm: the second seeds (ik/seeds.py) reach the targets near
    and behind the base axis where the network seeds the wrong yaw branch or a pinned minimum
    (before them: 99.2 % reported reachable, max 12.4 mm)."""
    out = evaluate(load_arm(ARM_FILE), MODEL_FILE, n=1500, seed=77)
    for name in ("uniform", "near_limit", "mix"):
        fw = out[name]["firmware"]
        assert fw["within_limits"] == 1.0, name
        assert fw["mean_mm"] <= 0.02 and fw["max_mm"] <= 0.5, (name, fw)
        assert fw["reported_reachable"] == 1.0, (name, fw)
    assert out["cost"]["cycles_worst_case"] <= BOARD.cycles_per_tick


def test_firmware_accuracy_on_the_overbase_arm():
    """The measured state on the over-the-base arm with its modest model (12 mm mean seed
    error): 99.85 % of the mix reached; the rest are near-axis targets at the limits."""
    out = evaluate(load_arm(OVERBASE_ARM), OVERBASE_MODEL, n=1500, seed=77)
    for name in ("uniform", "near_limit", "mix"):
        fw = out[name]["firmware"]
        assert fw["within_limits"] == 1.0, name
        assert fw["p99_mm"] <= 0.01, (name, fw)
    assert out["uniform"]["firmware"]["mean_mm"] <= 0.005
    assert out["mix"]["firmware"]["reported_reachable"] >= 0.998
