"""`armctl train`, `armctl eval`, `armctl plot` through the real CLI entry point."""

from __future__ import annotations

import json

import pytest

from armctl.cli import cmd_train
from armctl.cli.main import main
from firmware_sim.board import BOARD
from ik_net.model import load_model, resolve_model_path
from ik_net.train import TrainConfig


def test_eval_json_keys(capsys):
    assert main(["eval", "--n", "500", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["float"]) == {"mean_mm", "p95_mm", "p99_mm", "max_mm", "within_limits"}
    assert len(out["paper_points"]) == 7
    for row in out["paper_points"]:
        assert set(row) == {"desired_mm", "reached_mm", "error_mm", "joints_deg"}
        assert len(row["desired_mm"]) == 3 and len(row["joints_deg"]) == 4
    assert out["float"]["within_limits"] == 1.0
    # issue 4: fixed and firmware blocks with the same keys, and the cost block
    for block in ("fixed", "firmware"):
        assert set(out[block]) == set(out["float"])
        assert out[block]["within_limits"] == 1.0
    assert abs(out["fixed"]["mean_mm"] - out["float"]["mean_mm"]) <= 0.05
    assert out["firmware"]["mean_mm"] <= 0.02 and out["firmware"]["max_mm"] <= 0.5
    cost = out["cost"]
    # calibrated on the Cortex-M4 measurement: a mean solve fits a tenth of the board's 1 kHz tick
    assert 0 < cost["cycles_mean"] <= BOARD.cycles_per_tick // 10 and cost["flash_bytes"] <= 4096
    assert {"multiplies", "macs", "table_lookups", "divides", "branches"} <= set(cost["ops_per_solve"])
    assert all(row["error_mm"] < 0.05 for row in out["paper_points_firmware"])


def test_eval_plain_prints_the_table(capsys):
    assert main(["eval", "--n", "300"]) == 0
    out = capsys.readouterr().out
    assert "16.39" in out and "paper" in out and "within limits" in out
    assert out.count("\n") > 10


def test_train_tiny_via_cli_then_eval_it(tmp_path, capsys):
    out = tmp_path / "tiny"
    rc = main(["train", "--hidden", "4,4", "--epochs", "3", "--n-train", "400", "--n-val", "100",
               "--lm-batch", "400", "--warmup-epochs", "2", "--sampling", "joint", "--seed", "3", "--threads", "1", "--out", str(out), "--quiet"])
    assert rc == 0
    assert "wrote" in capsys.readouterr().out
    model = load_model(out)
    assert model.hidden_sizes == [4, 4]
    assert model.metadata["method"] == "lm" and model.metadata["loss"] == "fk"
    report = json.loads(out.with_suffix(".report.json").read_text())
    assert report["epochs_run"] == 2 + 3 and report["config"]["seed"] == 3  # Adam warm-up, then LM
    assert main(["eval", "--model", str(out.with_suffix(".json")), "--n", "100", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["float"]["within_limits"] == 1.0


def test_help_defaults_match_train_config():
    cfg = TrainConfig()
    for key, shown in cmd_train.HELP_DEFAULTS.items():
        value = getattr(cfg, key)
        if key == "hidden":
            value = ",".join(map(str, value))
        assert value == shown, key


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--hidden", "10,x", "--out", "m"], "--hidden"),
        (["eval", "--model", "/nonexistent/m.json"], "not found"),
        (["eval", "--arm", "paper4dof-strict", "--model", str(resolve_model_path(None))], "trained for arm"),
        (["train", "--limit-share", "2", "--out", "m", "--quiet"], "limit_share 2.0: expected a share in [0, 1]"),
        (["train", "--init", "/nonexistent/m", "--out", "m", "--quiet"], "not found"),
        (["train", "--gram-dtype", "float32", "--damping", "identity", "--out", "m", "--quiet"], "needs damping 'scaled'"),
        (["train", "--head-margin", "0.7", "--out", "m", "--quiet"], "head_margin 0.7"),
        (["train", "--arm", "paper4dof-strict", "--init", str(resolve_model_path(None)), "--out", "m", "--quiet"], "trained for arm"),
    ],
)
def test_bad_input_is_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_plot_writes_pngs(tmp_path, capsys):
    assert main(["plot", "all", "--out", str(tmp_path), "--n", "300"]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["error_hist.png", "error_map.png", "points.png", "workspace.png"]
    for p in tmp_path.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_eval_of_a_shipped_arm_runs_that_arms_own_model(capsys):
    """`armctl eval --arm paper4dof-strict` without --model: the strict arm's shipped model (it
    used to load the paper4dof default and stop on the arm-hash check)."""
    from ik_net.arm import load_arm
    from ik_net.evaluate import evaluate

    assert main(["eval", "--arm", "paper4dof-strict", "--n", "60", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    strict = resolve_model_path(None).parent / "paper4dof-strict.json"
    want = evaluate(load_arm("paper4dof-strict"), strict, n=60)
    assert got["float"]["mean_mm"] == pytest.approx(want["float"]["mean_mm"], rel=1e-12)
    assert got["firmware"]["mean_mm"] < 0.02
