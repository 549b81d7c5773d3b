"""Issue 12's designed arms (ik_net/arms/examples) and their measuring tool
(tools/designed_arms.py): each arm is a distinct, valid member of the family, and the tool
builds, measures and flies any arm file, with an honest verdict."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ik_net.arm import load_arm
from ik_net.engines import get_engine

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "ik_net" / "arms" / "examples").glob("*.toml"))
sys.path.insert(0, str(ROOT / "tools"))

import designed_arms  # noqa: E402

US_PER_DEG_180 = 2000 / 180  # a 180-degree hobby servo: 2000 us of travel
US_PER_DEG_270 = 2000 / 270


def us_per_deg(joint) -> float:
    span_deg = np.degrees(joint.upper_rad - joint.lower_rad)
    return abs(joint.servo.pulse_at_upper_us - joint.servo.pulse_at_lower_us) / span_deg


def test_three_examples_ship_and_load():
    arms = [load_arm(p) for p in EXAMPLES]
    assert [a.name for a in arms] == ["compact_mirrored", "long_upper", "reach_over"]
    assert len({a.hash for a in arms}) == 3


def test_together_they_cover_what_issue_12_asks_for():
    arms = {p.stem: load_arm(p) for p in EXAMPLES}
    for arm in arms.values():
        assert arm.joints[0].d_m > 0  # a base height
        assert not np.allclose([j.a_m for j in arm.joints[1:]], [0.09, 0.11, 0.11])  # not the paper's links
        for j in arm.joints:  # every servo is a 180 or a 270-degree one, at about 1 us resolution
            assert min(abs(us_per_deg(j) - US_PER_DEG_180), abs(us_per_deg(j) - US_PER_DEG_270)) < 0.02
    ro, cm, lu = arms["reach_over"], arms["compact_mirrored"], arms["long_upper"]
    assert ro.joints[0].servo.direction == -1 and abs(us_per_deg(ro.joints[0]) - US_PER_DEG_270) < 0.02
    assert np.degrees(ro.joints[1].upper_rad) == pytest.approx(180.0)  # reaches over the base
    assert (cm.upper_rad < 0).all() and all(j.theta_offset_rad != 0 for j in cm.joints)
    assert [j.servo.direction for j in cm.joints] == [1, 1, -1, -1]
    assert lu.joints[1].a_m / lu.joints[2].a_m > 3 and abs(us_per_deg(lu.joints[2]) - US_PER_DEG_270) < 0.02
    assert np.degrees(lu.joints[0].alpha_rad) == pytest.approx(-90.0)
    assert max(np.degrees(lu.upper_rad - lu.lower_rad)) < 60.001  # narrow limits


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_home_and_the_workspace_mission_are_reachable(path):
    from armctl.dryrun.workspace import workspace_mission

    arm = load_arm(path)
    points = np.array([a.target_mm for a in workspace_mission(arm).actions if a.kind == "move"]) * 1e-3
    res = get_engine("analytic")(arm, np.vstack([arm.fk(arm.home_rad), points]), None)
    assert res.reachable.all()


def test_shipped_missions_an_arm_reaches():
    assert designed_arms.reachable_missions(load_arm("paper4dof")) == ["line_circle", "paper7", "pick_place"]
    assert designed_arms.reachable_missions(load_arm(ROOT / "ik_net/arms/examples/compact_mirrored.toml")) == []


def _row(fw_mix: dict, build_s: float, dry: dict) -> tuple[dict, dict, dict]:
    figures = {"mix": {"firmware": {"mean_mm": 0.01, "max_mm": 0.3, "within_limits": 1.0,
                                    "reported_reachable": 1.0, **fw_mix}}}
    return {"wall_s": build_s}, figures, {"workspace": {"ok": True, "reached": 5, "waypoints": 5,
                                                         "mean_mm": 0.1, **dry}}


def test_verdict_names_each_goal_met_or_missed():
    assert all(designed_arms.verdict(*_row({}, 500.0, {})).values())
    v = designed_arms.verdict(*_row({"reported_reachable": 0.999, "max_mm": 2.2}, 601.0, {"reached": 4}))
    assert [k for k, ok in v.items() if not ok] == ["build_s", "firmware_mix_max_mm",
                                                    "firmware_mix_reported_reachable", "dryrun_workspace"]
    assert not designed_arms.verdict(*_row({"mean_mm": 0.021}, 1.0, {"mean_mm": 0.26}))["firmware_mix_mean_mm"]
    assert not designed_arms.verdict(*_row({}, 1.0, {"mean_mm": 0.26}))["dryrun_workspace"]


def test_a_missing_arm_file_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "tools/designed_arms.py", str(tmp_path / "nope.toml")], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no such arm file" in proc.stderr and "Traceback" not in proc.stderr


def test_the_tool_builds_measures_and_flies_an_arm_it_has_not_seen(tmp_path):
    """A new arm (the paper's on a 40 mm base, yaw -30..90 deg) built in seconds (40 epochs): whatever
    the figures, the verdict is the goals applied to the numbers the commands measured."""
    paper = (ROOT / "ik_net" / "arms" / "paper4dof.toml").read_text()
    text = paper.replace('name = "paper4dof"', 'name = "unseen"').replace("d_m = 0.0\na_m = 0.0", "d_m = 0.04\na_m = 0.0", 1)
    arm_file = tmp_path / "unseen.toml"
    arm_file.write_text(text.replace("lower_deg = 0.0\nupper_deg = 90.0", "lower_deg = -30.0\nupper_deg = 90.0", 1))
    assert load_arm(arm_file).joints[0].d_m == 0.04 and load_arm(arm_file).joints[0].lower_rad < 0
    out = tmp_path / "out"
    cmd = [sys.executable, "tools/designed_arms.py", str(arm_file), "--out", str(out), "--budget-s", "120",
           "--build-args", "--epochs 40 --hidden 6,6 --n-train 1000", "--n", "300", "--json"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    doc = json.loads(proc.stdout)
    assert doc == json.loads((out / "designed_arms.json").read_text())
    (row,) = doc["arms"]
    assert proc.returncode == (0 if doc["pass"] else 1) and row["pass"] == all(row["goals"].values())
    assert 0 < row["build"]["wall_s"] < 300 and not row["build"]["reused"]
    mix = row["figures"]["mix"]
    assert mix["firmware"]["n"] == 400 and mix["near_limit_share"] == pytest.approx(0.25)
    assert row["goals"]["firmware_mix_mean_mm"] == (mix["firmware"]["mean_mm"] <= 0.02)
    ws = row["dryruns"]["workspace"]
    assert ws["waypoints"] == 5 and ws["reached"] == 5 and "--image" in ws["command"]
    # a second run keeps the image built for the same arm hash
    proc = subprocess.run([*cmd, "--reuse"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    again = json.loads(proc.stdout)["arms"][0]
    assert again["build"]["reused"] and again["build"]["wall_s"] == row["build"]["wall_s"]
    assert again["figures"] == row["figures"]
