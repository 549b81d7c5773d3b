"""Issue 12's "three arms that we design" measurement, rerunnable for any arm of the family.

    nice .venv/bin/python tools/designed_arms.py [ARM.toml ...] [--out DIR] [--reuse]
                                                 [--budget-s S] [--n N] [--json]

For each arm (default: ik_net/arms/examples/*.toml) it runs the commands a user runs, in
turn, each in its own process, and prints them:

1. ``armctl build --arm FILE --out DIR/<arm> --json --quiet`` (default budget), timed
   end to end (wall clock, torch start-up included); ``--reuse`` keeps an image already in
   ``DIR/<arm>`` built for the same arm hash and its recorded time;
2. ``armctl eval --arm FILE --image DIR/<arm> --n N --json``: float, fixed and firmware
   figures on held-out uniform targets, near-limit targets and their mix (25 % near-limit);
3. ``armctl dryrun workspace --arm FILE --image DIR/<arm> --json`` (ideal servos), and the
   same for every shipped mission whose waypoints the arm can reach (analytic IK says so).

Then one table (firmware mix columns: mean and max mm, "told %" the share of targets the
firmware reported reached, "fk %" the share within 0.01 mm by float64 FK, "limits %" within
joint limits) and a JSON document (``DIR/designed_arms.json``; ``--json`` prints it), with a
verdict per arm against issue 12's goals (GOALS). Run it with ``nice``: one build at a time.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EXAMPLES_DIR = ROOT / "ik_net" / "arms" / "examples"
DEFAULT_OUT = Path("/tmp/designed_arms")
DEFAULT_EVAL_N = 4000
GOALS = {  # issue 12, "Must show", for the designed arms
    "build_s": 600.0,  # armctl build <= 10 minutes here
    "firmware_mix_mean_mm": 0.02,
    "firmware_mix_max_mm": 0.5,
    "firmware_mix_within_limits": 1.0,
    "firmware_mix_reported_reachable": 1.0,  # every target reported reachable
    "dryrun_mean_mm": 0.25,  # every waypoint reached, ideal servos
}


class ToolError(RuntimeError):
    """A command that failed: its command line and the last line it wrote."""


DRYRUN_STOPPED_EXIT = 3  # armctl dryrun: the report is complete, the mission stopped (a result)


def armctl(*args: str, results_exit: tuple[int, ...] = (0,)) -> tuple[dict, str]:
    """Run ``armctl ARGS --json`` in its own process; its JSON and the command line. An exit
    code in ``results_exit`` still carries a JSON result (a dry run that stopped)."""
    cmd = [sys.executable, "-m", "armctl.cli.main", *args, "--json"]
    shown = "armctl " + " ".join(args) + " --json"
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=dict(os.environ))
    if proc.returncode not in results_exit or not proc.stdout.strip().startswith("{"):
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise ToolError(f"{shown}: exit {proc.returncode}: {last}")
    return json.loads(proc.stdout), shown


def build_image(arm, arm_file: Path, image_dir: Path, budget_s: float | None,
                extra: list[str], reuse: bool) -> dict:
    """The build's JSON plus ``wall_s`` and ``command``; reused when asked and still valid."""
    record = image_dir / "build.json"
    if reuse and record.is_file():
        old = json.loads(record.read_text())
        if old.get("manifest", {}).get("arm_hash") == arm.hash and (image_dir / "firmware.img").is_file():
            return {**old, "reused": True}
    args = ["build", "--arm", str(arm_file), "--out", str(image_dir), "--quiet", *extra]
    if budget_s is not None:
        args += ["--budget-s", f"{budget_s:g}"]
    t0 = time.monotonic()
    out, shown = armctl(*args)
    out.update(wall_s=round(time.monotonic() - t0, 1), command=shown, reused=False)
    record.write_text(json.dumps(out, indent=1))
    return out


def reachable_missions(arm) -> list[str]:
    """Shipped missions every waypoint of which ``arm`` reaches (analytic IK, float64)."""
    import numpy as np

    from hostlink.mission import load_mission, shipped_missions
    from ik_net.engines import get_engine

    analytic = get_engine("analytic")
    names = []
    for name in shipped_missions():
        ok = True
        for action in load_mission(name).actions:
            if action.joints_deg is not None:
                ok &= bool(arm.within_limits(np.deg2rad(action.joints_deg)))
            elif action.target_mm is not None:
                pitch = None if action.pitch_deg is None else np.deg2rad([action.pitch_deg])
                res = analytic(arm, np.array([action.target_mm]) * 1e-3, pitch)
                ok &= bool(res.reachable[0])
        if ok:
            names.append(name)
    return names


def dryrun_summary(report: dict, command: str) -> dict:
    measured = [w for w in report["waypoints"] if w["kind"] in ("move", "joints")]
    reached = sum(w["status"] == "reached" for w in measured)
    return {"command": command, "ok": bool(report["ok"]), "reached": reached, "waypoints": len(measured),
            "mean_mm": report["mean_error_mm"], "max_mm": report["max_error_mm"],
            "faults": report["faults"]}


def verdict(build: dict, figures: dict, dryruns: dict[str, dict]) -> dict[str, bool]:
    """Each goal of GOALS: met or not (the numbers are beside it in the JSON)."""
    fw = figures["mix"]["firmware"]
    out = {
        "build_s": build.get("wall_s", float("inf")) <= GOALS["build_s"],
        "firmware_mix_mean_mm": fw["mean_mm"] <= GOALS["firmware_mix_mean_mm"],
        "firmware_mix_max_mm": fw["max_mm"] <= GOALS["firmware_mix_max_mm"],
        "firmware_mix_within_limits": fw["within_limits"] >= GOALS["firmware_mix_within_limits"],
        "firmware_mix_reported_reachable": fw["reported_reachable"] >= GOALS["firmware_mix_reported_reachable"],
    }
    for name, d in dryruns.items():
        out[f"dryrun_{name}"] = (d["ok"] and d["reached"] == d["waypoints"]
                                 and d["mean_mm"] is not None and d["mean_mm"] <= GOALS["dryrun_mean_mm"])
    return out


def measure_arm(arm_file: Path, out_dir: Path, budget_s: float | None, n: int, extra: list[str],
                reuse: bool) -> dict:
    from ik_net.arm import load_arm

    arm = load_arm(arm_file)
    image_dir = out_dir / arm.name
    image_dir.mkdir(parents=True, exist_ok=True)
    row: dict = {"arm": arm.name, "arm_file": str(arm_file), "arm_hash": arm.hash, "image": str(image_dir)}
    try:
        _progress(f"{arm.name}: armctl build (up to the build budget; its own progress bar is off)")
        build = build_image(arm, arm_file, image_dir, budget_s, extra, reuse)
        _progress(f"{arm.name}: built in {build['wall_s']:.0f} s; armctl eval --n {n}")
        row["build"] = {k: build[k] for k in ("command", "wall_s", "reused", "training", "timings_s")}
        doc, shown = armctl("eval", "--arm", str(arm_file), "--image", str(image_dir), "--n", str(n))
        row["eval_command"] = shown
        row["figures"] = {kind: doc[kind] for kind in ("uniform", "near_limit", "mix")}
        row["figures"]["mix"]["near_limit_share"] = doc["mix"]["near_limit_share"]
        dryruns = {}
        for mission in ["workspace", *reachable_missions(arm)]:
            _progress(f"{arm.name}: armctl dryrun {mission}")
            report, shown = armctl("dryrun", mission, "--arm", str(arm_file), "--image", str(image_dir),
                                   results_exit=(0, DRYRUN_STOPPED_EXIT))
            dryruns[mission] = dryrun_summary(report, shown)
        row["dryruns"] = dryruns
        row["goals"] = verdict(build, row["figures"], dryruns)
        row["pass"] = all(row["goals"].values())
    except ToolError as exc:
        row["error"], row["pass"] = str(exc), False
    return row


def _progress(line: str) -> None:
    """One line per step on stderr (a whole run takes about half an hour per three arms)."""
    print(f"designed_arms: {line}", file=sys.stderr, flush=True)


def _cell(block: dict, key: str, fmt: str = ".4f") -> str:
    return format(block[key], fmt)


def table(rows: list[dict]) -> str:
    head = (f"{'arm':17s} {'build s':>7s} | {'float mean/p99 mm: uniform':>26s} {'near-limit':>15s} "
            f"{'mix':>15s} | {'firmware mix mean':>17s} {'max':>7s} {'told %':>6s} {'fk %':>6s} {'limits %':>8s} | "
            f"{'dry runs (reached/waypoints, mean mm)':s}  verdict")
    lines = [head, "-" * len(head)]
    for r in rows:
        if "figures" not in r:
            lines.append(f"{r['arm']:17s} FAILED: {r.get('error')}")
            continue
        f, fw = r["figures"], r["figures"]["mix"]["firmware"]
        floats = [f"{_cell(f[k]['float'], 'mean_mm', '.3f')}/{_cell(f[k]['float'], 'p99_mm', '.2f')}"
                  for k in ("uniform", "near_limit", "mix")]
        runs = ", ".join(f"{m} {d['reached']}/{d['waypoints']} "
                         + ("-" if d["mean_mm"] is None else f"{d['mean_mm']:.3f}")
                         for m, d in r.get("dryruns", {}).items())
        if "error" in r:  # measured up to a step that failed: show what there is, then why
            runs = f"{runs} FAILED: {r['error']}".strip()
        missed = [k for k, ok in (r.get("goals") or {}).items() if not ok]
        lines.append(f"{r['arm']:17s} {r['build']['wall_s']:7.1f} | {floats[0]:>26s} {floats[1]:>15s} {floats[2]:>15s} | "
                     f"{_cell(fw, 'mean_mm'):>17s} {_cell(fw, 'max_mm', '.3f'):>7s} "
                     f"{100 * fw['reported_reachable']:6.2f} {100 * fw['reachable']:6.2f} {100 * fw['within_limits']:8.1f} | {runs}  "
                     + ("PASS" if r["pass"] else "MISS " + ",".join(missed)))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("arms", nargs="*", type=Path, help="arm TOML files (default: ik_net/arms/examples/*.toml)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"image directory root (default {DEFAULT_OUT})")
    p.add_argument("--budget-s", type=float, help="armctl build --budget-s (default: the build's default)")
    p.add_argument("--build-args", default="", metavar="ARGS",
                   help="more armctl build options, e.g. '--hidden 6,6 --n-train 1000' (tests)")
    p.add_argument("--n", type=int, default=DEFAULT_EVAL_N, help=f"armctl eval --n (default {DEFAULT_EVAL_N})")
    p.add_argument("--reuse", action="store_true", help="keep an image already built for the same arm hash")
    p.add_argument("--json", action="store_true", help="print the JSON document instead of the table")
    args = p.parse_args(argv)
    arms = args.arms or sorted(EXAMPLES_DIR.glob("*.toml"))
    missing = [str(a) for a in arms if not a.is_file()]
    if missing:
        print(f"designed_arms: no such arm file: {', '.join(missing)}", file=sys.stderr)
        return 2
    rows = [measure_arm(a.resolve(), args.out.resolve(), args.budget_s, args.n, args.build_args.split(), args.reuse)
            for a in arms]
    doc = {"goals": GOALS, "load_average": os.getloadavg(), "arms": rows, "pass": all(r["pass"] for r in rows)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "designed_arms.json").write_text(json.dumps(doc, indent=1))
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print(table(rows))
        print(f"\nJSON: {args.out / 'designed_arms.json'}; load average {os.getloadavg()[0]:.2f}")
    return 0 if doc["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
