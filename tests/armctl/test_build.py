"""`armctl build`: a tiny arm built in seconds, then flown; --model images equal the shipped ones."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_sim.images import SHIPPED_DIR

ROOT = Path(__file__).resolve().parents[2]
PAPER = (ROOT / "ik_net" / "arms" / "paper4dof.toml").read_text()


def tiny_toml() -> str:
    """Another arm of the family: base height, shorter shoulder link, negative limits."""
    text = PAPER.replace('name = "paper4dof"', 'name = "tiny"').replace("a_m = 0.09", "a_m = 0.07")
    text = text.replace("d_m = 0.0\na_m = 0.0", "d_m = 0.03\na_m = 0.0", 1)
    return text.replace("lower_deg = 0.0\nupper_deg = 90.0\nmax_speed_deg_s = 120.0\nmax_accel_deg_s2 = 600.0\nhome_deg = 45.0",
                        "lower_deg = -30.0\nupper_deg = 90.0\nmax_speed_deg_s = 120.0\nmax_accel_deg_s2 = 600.0\nhome_deg = 45.0", 1)


def armctl(*args: str, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, ARMSIM_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "armctl.cli.main", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600, env=env)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    arm = d / "tiny.toml"
    arm.write_text(tiny_toml())
    # stopped by its epochs, not the clock: the same image however busy the machine is
    proc = armctl("build", "--arm", str(arm), "--budget-s", "120", "--epochs", "40", "--hidden", "6,6",
                  "--n-train", "1000", "--quiet", "--json", cache=d / "cache")
    assert proc.returncode == 0, proc.stderr
    return arm, d / "cache", json.loads(proc.stdout)


def test_tiny_arm_builds_into_the_cache_keyed_by_its_hash(tiny):
    arm, cache, out = tiny
    from ik_net.arm import load_arm

    h = load_arm(arm).hash
    assert Path(out["image"]) == cache / "images" / h
    m = out["manifest"]
    assert m["arm_name"] == "tiny" and m["arm_hash"] == h and m["network"] == [3, 6, 6, 4]
    assert out["training"]["stop_reason"] == "epochs" and out["training"]["epochs_run"] == 60  # 20 Adam + 40 LM
    for kind in ("uniform", "near_limit"):
        fwb = m["accuracy"]["firmware"][kind]
        assert fwb["n"] == 1000 and fwb["within_limits"] == 1.0
        assert fwb["mean_mm"] < 0.05  # the refinement, even behind a 3 s network (~14 mm)
        assert m["accuracy"]["float"][kind]["mean_mm"] > 0  # measured, not left out
        assert fwb["reachable"] >= 0.99 and fwb["reported_reachable"] >= 0.99  # the firmware's own verdict too
    mix, uni, near = (m["accuracy"]["firmware"][k] for k in ("mix", "uniform", "near_limit"))
    assert mix["n"] == 2000 and mix["max_mm"] == max(uni["max_mm"], near["max_mm"])
    assert mix["mean_mm"] == pytest.approx((uni["mean_mm"] + near["mean_mm"]) / 2, abs=1e-4)
    assert "reported_reachable" not in m["accuracy"]["float"]["mix"]  # only the firmware reports
    twin = m["accuracy"]["c_twin"]
    assert not twin["checked"] or twin["bit_exact"]
    assert (Path(out["image"]) / "firmware.img").stat().st_size == m["image_bytes"]
    assert (Path(out["image"]) / "model.json").is_file() and (Path(out["image"]) / "c" / "armik.c").is_file()


def test_tiny_arm_flies_the_workspace_mission_found_by_hash(tiny):
    arm, cache, out = tiny
    proc = armctl("dryrun", "workspace", "--arm", str(arm), "--json", cache=cache)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    wps = [w for w in rep["waypoints"] if w["label"].startswith("W")]
    assert len(wps) == 5 and all(w["status"] == "reached" for w in wps)
    assert rep["ok"] and rep["mean_error_mm"] < 0.25  # ideal servos: 1 us pulses dominate
    proc = armctl("dryrun", "workspace", "--arm", str(arm), "--image", out["image"], "--json", cache=cache)
    assert proc.returncode == 0, proc.stderr


def test_tiny_arm_without_an_image_names_the_exact_build_command(tiny, tmp_path):
    arm, _, _ = tiny
    proc = armctl("dryrun", "workspace", "--arm", str(arm), cache=tmp_path)
    assert proc.returncode == 2
    assert f"make one with `armctl build --arm {arm}`" in proc.stderr and "Traceback" not in proc.stderr


def test_model_option_skips_training_and_rebuilds_the_shipped_image(tmp_path):
    copy = tmp_path / "copy.toml"
    copy.write_text(PAPER)
    proc = armctl("build", "--arm", str(copy), "--model", "ik_net/models/default.json", "--out", str(tmp_path / "img"),
                  "--json", cache=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert "train_s" not in out["timings_s"] and out["training"] == {}
    # the same integers as the shipped image, byte for byte
    assert (tmp_path / "img" / "firmware.img").read_bytes() == (SHIPPED_DIR / "paper4dof" / "firmware.img").read_bytes()


def test_model_for_another_arm_and_bad_options_are_one_line(tmp_path):
    copy = tmp_path / "copy.toml"
    copy.write_text(PAPER.replace('name = "paper4dof"', 'name = "other"'))
    proc = armctl("build", "--arm", str(copy), "--model", "ik_net/models/default.json", "--out", str(tmp_path / "x"),
                  cache=tmp_path)
    assert proc.returncode == 2 and "paper4dof" in proc.stderr and proc.stderr.count("\n") == 1
    proc = armctl("build", "--arm", str(copy), "--budget-s", "0", cache=tmp_path)
    assert proc.returncode == 2 and "--budget-s must be > 0" in proc.stderr
    proc = armctl("build", "--arm", str(copy), "--warmup-epochs", "-1", cache=tmp_path)
    assert proc.returncode == 2 and "--warmup-epochs must be >= 0" in proc.stderr
    proc = armctl("build", "--arm", str(copy), "--epochs", "0", cache=tmp_path)
    assert proc.returncode == 2 and "--epochs must be >= 1" in proc.stderr
