"""`armctl bench`: runs end to end on a tiny N, reports figures with units and spreads, and says
what it skipped. No timing assertions: the figures depend on the machine and its load.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from armctl.bench.common import UNIT_SUFFIXES, Goal, Results, Stat

ROOT = Path(__file__).resolve().parents[2]

KEY_RE = re.compile(r"^[a-z0-9_]+(\.[a-z0-9_]+)+$")
FAST_ENGINES = "analytic,numpy_dls,ann_numpy,fast_ann_f32,rtb,ikpy_dogbox,c_twin,firmware_py,fixed_vec"

# Run armctl with some third-party packages made unimportable, as on a machine without them.
BLOCKER = textwrap.dedent(
    """
    import importlib.abc, sys
    BLOCKED = set(sys.argv[1].split(","))
    class Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
            return None
    sys.meta_path.insert(0, Blocker())
    from armctl.cli.main import main
    sys.exit(main(sys.argv[2:]))
    """
)


def run_bench(*args: str, blocked: str = "") -> tuple[int, dict | None, str]:
    cmd = [sys.executable, "-c", BLOCKER, blocked or "-", "bench", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    data = json.loads(proc.stdout) if "--json" in args and proc.stdout.strip().startswith("{") else None
    return proc.returncode, data, proc.stderr


@pytest.fixture(scope="module")
def ik_run() -> dict:
    code, data, err = run_bench(
        "--quick", "--json", "--only", "ik,firmware,sim,dryrun", "--n", "30", "--repeats", "1", "--engines", FAST_ENGINES,
        blocked="torch",
    )
    assert data is not None, err
    assert code == (1 if data["errors"] else 0)
    return data


def test_json_shape_and_keys(ik_run: dict) -> None:
    for block in ("machine", "config", "figures", "spread", "skipped", "errors", "goals"):
        assert block in ik_run
    assert ik_run["errors"] == {}, ik_run["errors"]
    assert ik_run["machine"]["numpy"] == np.__version__
    for key, value in ik_run["figures"].items():
        assert KEY_RE.match(key), key
        assert isinstance(value, int | float | bool | str), (key, value)
        if isinstance(value, float):
            assert math.isfinite(value), key
            assert key.endswith(UNIT_SUFFIXES), f"{key}: no unit in the name"
    for key, (lo, hi) in ik_run["spread"].items():
        median = ik_run["figures"][key]
        assert lo <= median <= hi, key


def test_baselines_measured_on_the_same_targets(ik_run: dict) -> None:
    fig = ik_run["figures"]
    assert fig["ik.targets_n"] == 30
    for eng in ("analytic", "numpy_dls", "ann_numpy"):
        assert fig[f"ik.{eng}.per_target_us"] > 0
        assert fig[f"ik.{eng}.batch_targets_per_s"] > 0
        assert fig[f"ik.{eng}.n_targets"] == 30
        assert 0 <= fig[f"ik.{eng}.mean_mm"] <= fig[f"ik.{eng}.max_mm"]
    # The exact solver is exact, the plain DLS converges on these targets, the network is close.
    assert fig["ik.analytic.max_mm"] < 1e-6
    assert fig["ik.numpy_dls.success_pct"] == 100.0
    assert fig["ik.ann_numpy.mean_mm"] < 2.0
    # The float32 "idea" path computes the same network as IKModel.predict.
    assert abs(fig["ik.fast_ann_numpy_float32.mean_mm"] - fig["ik.ann_numpy.mean_mm"]) < 0.01


def test_every_requested_engine_is_measured_or_skipped_with_a_reason(ik_run: dict) -> None:
    fig, skipped = ik_run["figures"], ik_run["skipped"]
    keys = {"rtb": "ik.rtb_ik_lm", "ikpy_dogbox": "ik.ikpy_dogbox", "c_twin": "ik.c_twin",
            "firmware_py": "ik.firmware_py", "fixed_vec": "ik.fixed_vec"}
    for name, key in keys.items():
        measured = f"{key}.per_target_us" in fig
        assert measured or (f"ik.{name}" in skipped and skipped[f"ik.{name}"]), name
    assert "firmware.solve_mean_cycles" in fig or skipped.get("firmware")
    for plant in ("kinematic", "physics"):
        assert fig.get(f"sim.{plant}.realtime_x", 0) > 0 or skipped.get(f"sim.{plant}") or skipped.get("sim")
    # the dry run flew the whole paper7 mission; its factor is simulated over wall seconds
    assert fig["dryrun.paper7.serial.reached_n"] == fig["dryrun.paper7.serial.waypoints_n"] == 7
    assert fig["dryrun.paper7.serial.sim_s"] > 5.0
    assert 0 < fig["dryrun.paper7.serial.realtime_x"] <= fig["dryrun.paper7.serial.run_realtime_x"]
    dry = next(g for g in ik_run["goals"] if g["key"] == "dryrun.paper7.serial.realtime_x")
    assert dry["threshold"] == 200 and dry["measured"] == fig["dryrun.paper7.serial.realtime_x"]
    statuses = {g["goal"]: g["status"] for g in ik_run["goals"]}
    assert statuses and set(statuses.values()) <= {"PASS", "MISS", "SKIP"}
    ann = next(g for g in ik_run["goals"] if g["key"] == "ik.ann_numpy.batch_targets_per_s")
    assert ann["measured"] == fig["ik.ann_numpy.batch_targets_per_s"]
    assert ann["ratio"] == pytest.approx(ann["measured"] / ann["threshold"])
    assert ann["status"] == ("PASS" if ann["measured"] >= ann["threshold"] else "MISS")


def test_missing_libraries_are_reported_as_skipped() -> None:
    code, data, err = run_bench(
        "--quick", "--json", "--only", "ik,train", "--n", "10", "--repeats", "1",
        "--engines", "analytic,rtb,ikpy,ann_torch", blocked="roboticstoolbox,ikpy,torch",
    )
    assert data is not None, err
    assert code == 0, data["errors"]
    skipped = data["skipped"]
    assert "not installed" in skipped["ik.rtb"]
    assert "not installed" in skipped["ik.ikpy"]
    assert "torch" in skipped["ik.ann_torch"]
    assert "torch" in skipped["train"]
    assert data["figures"]["ik.analytic.n_targets"] == 10
    rtb_goal = next(g for g in data["goals"] if g["key"] == "ik.c_twin.speedup_vs_rtb_x")
    assert rtb_goal["status"] == "SKIP"


@pytest.mark.parametrize("args", [("--only", "ik,bogus"), ("--only", "ik", "--engines", "nope"), ("--n", "3")])
def test_bad_options_give_one_line_errors(args: tuple[str, ...]) -> None:
    code, _, err = run_bench(*args, "--quick", "--repeats", "1")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in err


def test_stat_median_spread_and_inverse() -> None:
    s = Stat.of([3.0, 1.0, 2.0, 10.0])
    assert (s.median, s.lo, s.hi, s.n) == (2.5, 1.0, 10.0, 4)
    inv = s.inverse(100.0)
    assert (inv.median, inv.lo, inv.hi) == (40.0, 10.0, 100.0)
    assert s.scaled(-1.0).lo == -10.0


def test_goal_status_and_ratio() -> None:
    assert Goal("g", "k", 3.0, 2.0).status == "PASS"
    assert Goal("g", "k", 3.0, 2.0, extra_ok=False).status == "MISS"
    assert Goal("g", "k", 1.0, 2.0).status == "MISS"
    assert Goal("g", "k", None, 2.0).status == "SKIP"
    low = Goal("g", "k", 4000.0, 5000.0, higher_is_better=False)
    assert low.status == "PASS" and low.ratio == pytest.approx(1.25)


def test_results_reject_bad_keys() -> None:
    res = Results()
    res.put("ik.x.per_target_us", Stat.of([1.0, 2.0, 3.0]))
    assert res.spread["ik.x.per_target_us"] == [1.0, 3.0]
    with pytest.raises(ValueError):
        res.put("No Dots", 1.0)


def test_flatten_names_other_benches_figures() -> None:
    from armctl.cli.cmd_bench import flatten

    out = flatten({"pty": {"ping_p50_ms": 1.0, "Commands/s": 700}, "can load": {"bus_load_pct": 15.3}}, "link")
    assert out == {"link.pty.ping_p50_ms": 1.0, "link.pty.commands_s": 700, "link.can_load.bus_load_pct": 15.3}


def test_markdown_blocks_are_replaced_in_place(tmp_path: Path) -> None:
    from armctl.cli.cmd_bench import SECTIONS, write_markdown

    doc = tmp_path / "PERF.md"
    doc.write_text("# Title\n\nhand-written\n")
    write_markdown(doc, "run 1", list(SECTIONS))
    write_markdown(doc, "train 1", ["train"])
    write_markdown(doc, "run 2", list(SECTIONS))
    text = doc.read_text()
    assert text.startswith("# Title\n\nhand-written\n")
    assert "run 2" in text and "run 1" not in text and "train 1" in text
    assert text.count(":begin") == 2 and text.count(":end -->") == 2
