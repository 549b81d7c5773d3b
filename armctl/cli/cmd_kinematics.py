"""`armctl arms | fk | ik | urdf`: the arm model and the IK engines from the command line.

    armctl arms --json

Units at this boundary: millimetres and degrees; the Python API underneath is SI.
``reached_*`` and ``error_mm`` always come from the float64 forward kinematics of the joints
an engine returned (ik_net.ik_result.make_result), whatever the engine computed internally.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import TextIO

from armctl.cli.common import (
    CliError,
    add_arm_option,
    add_image_option,
    add_json_option,
    image_model_path,
    load_arm_or_fail,
    print_json,
)

IN_COLUMNS = ("x_mm", "y_mm", "z_mm")
PITCH_COLUMN = "pitch_deg"
OUT_COLUMNS = (
    "j1_deg", "j2_deg", "j3_deg", "j4_deg",
    "reached_x_mm", "reached_y_mm", "reached_z_mm",
    "error_mm", "reachable", "within_limits",
)  # fmt: skip
EXIT_BAD_ROWS = 1  # `ik --batch`: some rows were malformed (the good ones were still solved)

FK_EPILOG = """examples:
  armctl fk 5.847 22.54 15.157 54.94          tip of the paper's test point 1 answer
  armctl fk 45 30 30 45 --json                {"joints_deg": [...], "position_mm": [...]}
  armctl fk 0 0 0 0 --arm my_arm.toml         any arm file
"""

IK_EPILOG = """examples:
  armctl ik 163.9 17.22 211                   position only: the tool pitch is searched
  armctl ik 210 50 150 --pitch 78 --json      with a tool pitch (t2 + t3 + t4, degrees)
  armctl ik 185.4 82.5 122.8 --arm paper4dof-strict   unreachable: nearest point, reachable no
  armctl ik --batch targets.csv --out joints.csv --engine dls

batch files: IN.csv has the header x_mm,y_mm,z_mm (optional pitch_deg); OUT.csv repeats the
input columns and adds j1_deg..j4_deg, reached_x_mm, reached_y_mm, reached_z_mm, error_mm,
reachable, within_limits (true/false). A malformed row (missing column, text, NaN, inf) is
reported on stderr with its line number and left out of OUT.csv; the good rows are still
solved, and the exit code is 1 when any row was bad (0 when all were good).

reachable means: joints inside the limits and the tip within 0.01 mm of the target (and the
pitch within 1e-5 rad when asked for). An unreachable target gets the nearest reachable
configuration; error_mm is then its distance.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("arms", help="list the shipped arms", description="List the shipped arm files.")
    add_json_option(p)
    p.set_defaults(func=cmd_arms)

    p = sub.add_parser(
        "fk",
        help="forward kinematics: joint angles (deg) -> tip position (mm)",
        description="Tip position (mm) of the arm at the given joint angles (degrees).",
        epilog=FK_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("joints", nargs="+", metavar="J", help="joint angles in degrees, base first (J1 J2 J3 J4)")
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=cmd_fk)

    p = sub.add_parser(
        "ik",
        help="inverse kinematics: tip position (mm) -> joint angles (deg)",
        description="Joint angles that put the tip at X Y Z (mm), and what they reach.",
        usage=(
            "armctl ik X Y Z [--pitch DEG] [--engine NAME] [--arm NAME_OR_PATH] [--json]\n"
            "       armctl ik --batch IN.csv --out OUT.csv [--engine NAME] [--arm NAME_OR_PATH]"
        ),
        epilog=IK_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("xyz", nargs="*", metavar="X Y Z", help="target in millimetres")
    p.add_argument("--pitch", metavar="DEG", help="tool pitch in degrees (default: searched)")
    p.add_argument("--engine", default="analytic", metavar="NAME", help=_engine_help())
    p.add_argument("--model", metavar="PATH", help="model file for the ann/fixed/firmware engines (default: shipped)")
    p.add_argument("--batch", metavar="IN.csv", help="solve every row of a CSV file")
    p.add_argument("--out", metavar="OUT.csv", help="where --batch writes its results ('-' = stdout)")
    add_arm_option(p)
    add_image_option(p)
    add_json_option(p)
    p.set_defaults(func=cmd_ik)

    p = sub.add_parser(
        "urdf",
        help="export the arm as URDF (ROS, PyBullet, ikpy)",
        description="Write the arm as a URDF file; the 'tool' link is the tip frame of `armctl fk`.",
        epilog="examples:\n  armctl urdf --out paper4dof.urdf\n  armctl urdf --arm paper4dof-strict > strict.urdf\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", metavar="FILE", help="output file (default: stdout)")
    add_arm_option(p)
    p.set_defaults(func=cmd_urdf)


def _engine_help() -> str:
    from ik_net.engines import ENGINES

    return f"IK engine: {', '.join(ENGINES)} (default: analytic)"


# ---------------------------------------------------------------- arms


def cmd_arms(args: argparse.Namespace) -> int:
    from ik_net.arm import DEFAULT_ARM, load_arm, shipped_arms

    arms = [load_arm(name) for name in shipped_arms()]
    if args.json:
        print_json([_arm_summary(arm, arm.name == DEFAULT_ARM) for arm in arms])
        return 0
    rows = [["name", "dof", "reach mm", "limits deg", "description"]]
    for arm in arms:
        limits = " ".join(f"{math.degrees(j.lower_rad):g}..{math.degrees(j.upper_rad):g}" for j in arm.joints)
        name = arm.name + (" *" if arm.name == DEFAULT_ARM else "")
        rows.append([name, str(arm.dof), f"{arm.reach_m * 1000:.1f}", limits, arm.description])
    _print_table(rows, left=(0, 3, 4))
    print("(* default; any arm TOML file works too: --arm path/to/arm.toml)")
    return 0


def _arm_summary(arm, is_default: bool) -> dict:
    return {
        "name": arm.name,
        "description": arm.description,
        "default": is_default,
        "dof": arm.dof,
        "hash": arm.hash,
        "reach_mm": arm.reach_m * 1000,
        "joints": [
            {
                "name": j.name,
                "lower_deg": round(math.degrees(j.lower_rad), 9),  # undo the rad round trip
                "upper_deg": round(math.degrees(j.upper_rad), 9),
            }
            for j in arm.joints
        ],
    }


# ---------------------------------------------------------------- fk


def cmd_fk(args: argparse.Namespace) -> int:
    import numpy as np

    arm = load_arm_or_fail(args.arm)
    if len(args.joints) != arm.dof:
        raise CliError(f"arm {arm.name} has {arm.dof} joints: give {arm.dof} angles, got {len(args.joints)}")
    joints_deg = [_finite(v, f"J{i + 1}") for i, v in enumerate(args.joints)]
    q = np.deg2rad(joints_deg)
    position_mm = [float(v) * 1000 for v in arm.fk(q)]
    if not arm.within_limits(q):
        print("armctl fk: note: joints outside the arm's limits", file=sys.stderr)
    if args.json:
        print_json({"joints_deg": joints_deg, "position_mm": position_mm})
        return 0
    rows = [["joint", "deg", "limits deg"]]
    for j, v in zip(arm.joints, joints_deg, strict=True):
        rows.append([j.name, f"{v:.3f}", f"{math.degrees(j.lower_rad):g}..{math.degrees(j.upper_rad):g}"])
    _print_table(rows)
    print()
    _print_table([["", "x mm", "y mm", "z mm"], ["tip", *(f"{v:.3f}" for v in position_mm)]])
    return 0


# ---------------------------------------------------------------- ik


def cmd_ik(args: argparse.Namespace) -> int:
    arm = load_arm_or_fail(args.arm)
    from ik_net.engines import MODEL_ENGINES

    model = image_model_path(arm, args.model, args.image)  # --image: the model it was built from
    options = {"model_path": model} if model and args.engine in MODEL_ENGINES else {}
    if args.batch:
        if args.xyz or args.pitch is not None:
            raise CliError("give either X Y Z (and --pitch) or --batch IN.csv, not both")
        if not args.out:
            raise CliError("--batch needs --out OUT.csv ('-' for stdout)")
        return _ik_batch(arm, args.engine, Path(args.batch), args.out, options)
    if args.out:
        raise CliError("--out goes with --batch")
    if len(args.xyz) != 3:
        raise CliError(f"give the target as X Y Z in mm (3 numbers), got {len(args.xyz)}")
    target_mm = [_finite(v, name) for v, name in zip(args.xyz, "XYZ", strict=True)]
    pitch_deg = None if args.pitch is None else _finite(args.pitch, "--pitch")
    res = _solve(arm, args.engine, [target_mm], None if pitch_deg is None else [pitch_deg], options)
    joints_deg = [math.degrees(v) for v in res.joints_rad[0]]
    position_mm = [float(v) * 1000 for v in res.position_m[0]]
    error_mm = float(res.error_m[0]) * 1000
    reachable, inside = bool(res.reachable[0]), bool(res.within_limits[0])
    if args.json:
        print_json(
            {
                "joints_deg": joints_deg,
                "position_mm": position_mm,
                "error_mm": error_mm,
                "reachable": reachable,
                "within_limits": inside,
            }
        )
        return 0
    print(f"arm {arm.name}, engine {args.engine}" + ("" if pitch_deg is None else f", pitch {pitch_deg:g} deg"))
    rows = [["joint", "deg", "limits deg"]]
    for j, v in zip(arm.joints, joints_deg, strict=True):
        rows.append([j.name, f"{v:.3f}", f"{math.degrees(j.lower_rad):g}..{math.degrees(j.upper_rad):g}"])
    _print_table(rows)
    print()
    _print_table(
        [
            ["", "x mm", "y mm", "z mm"],
            ["target", *(f"{v:.3f}" for v in target_mm)],
            ["reached", *(f"{v:.3f}" for v in position_mm)],
        ]
    )
    print()
    print(f"error {error_mm:.4f} mm, reachable {_yes(reachable)}, within limits {_yes(inside)}")
    return 0


def _solve(arm, engine: str, targets_mm, pitch_deg, options: dict):
    """Run an engine on mm/deg inputs; judge its joints with float64 FK (make_result)."""
    import numpy as np

    from ik_net.engines import EngineError, get_engine
    from ik_net.ik_result import make_result

    try:
        solver = get_engine(engine)
    except EngineError as exc:
        raise CliError(str(exc)) from exc
    targets_m = np.asarray(targets_mm, dtype=float).reshape(-1, 3) / 1000
    pitch_rad = None if pitch_deg is None else np.deg2rad(np.asarray(pitch_deg, dtype=float))
    try:
        res = solver(arm, targets_m, pitch_rad, **options)
    except (ValueError, TypeError) as exc:  # e.g. an arm this engine cannot solve
        raise CliError(f"engine {engine!r}: {exc}") from exc
    return make_result(arm, engine, targets_m, res.joints_rad, pitch_rad)


def _ik_batch(arm, engine: str, in_path: Path, out: str, options: dict) -> int:
    header, good, n_bad = _read_targets(in_path)
    repeat = [c for c in header if c not in OUT_COLUMNS]
    results: list[list[str] | None] = [None] * len(good)
    # One engine call per kind of row: with a pitch, and position only (empty pitch_deg).
    for with_pitch in (False, True):
        idx = [i for i, g in enumerate(good) if (g[2] is not None) == with_pitch]
        if not idx:
            continue
        res = _solve(
            arm,
            engine,
            [good[i][1] for i in idx],
            [good[i][2] for i in idx] if with_pitch else None,
            options,
        )
        for k, i in enumerate(idx):
            results[i] = _result_cells(res, k)
    stream = sys.stdout if out == "-" else _open_out(out)
    try:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow([*repeat, *OUT_COLUMNS])
        for (cells, _, _), result in zip(good, results, strict=True):
            writer.writerow([cells.get(c, "") for c in repeat] + (result or []))
    finally:
        if stream is not sys.stdout:
            stream.close()
    n_ok = sum(1 for r in results if r and r[-2] == "true")
    print(
        f"armctl ik: {len(good)} rows solved ({n_ok} reachable), {n_bad} bad rows skipped"
        + ("" if out == "-" else f" -> {out}"),
        file=sys.stderr,
    )
    return EXIT_BAD_ROWS if n_bad else 0


def _result_cells(res, k: int) -> list[str]:
    joints = [f"{math.degrees(v):.6f}" for v in res.joints_rad[k]]
    reached = [f"{v * 1000:.6f}" for v in res.position_m[k]]
    return [
        *joints,
        *reached,
        f"{res.error_m[k] * 1000:.9g}",
        "true" if res.reachable[k] else "false",
        "true" if res.within_limits[k] else "false",
    ]


def _read_targets(path: Path):
    """Parse IN.csv. Returns (header, good rows as (cells, target_mm, pitch_deg|None), #bad).
    Bad rows are reported on stderr with their line number."""
    try:
        # utf-8-sig: a spreadsheet's UTF-8 byte-order mark is not part of the first column's name
        handle = path.open(newline="", encoding="utf-8-sig")
    except OSError as exc:
        raise CliError(f"{path}: cannot read: {exc.strerror}") from exc
    try:
        with handle:
            return _parse_targets(path, handle)
    except UnicodeDecodeError as exc:
        raise CliError(f"{path}: not UTF-8 text (byte {exc.start}): save the CSV as UTF-8") from exc


def _parse_targets(path: Path, handle: TextIO) -> tuple[list[str], list, int]:
    reader = csv.DictReader(handle)
    header = [h.strip() for h in (reader.fieldnames or [])]
    missing = [c for c in IN_COLUMNS if c not in header]
    if missing:
        raise CliError(f"{path}: header must have columns x_mm,y_mm,z_mm (optional pitch_deg); missing {','.join(missing)}")
    reader.fieldnames = header
    good, n_bad = [], 0
    for row in reader:
        try:
            target = [_cell(row, c) for c in IN_COLUMNS]
            raw_pitch = row.get(PITCH_COLUMN)
            pitch = None if raw_pitch is None or raw_pitch.strip() == "" else _cell(row, PITCH_COLUMN)
        except ValueError as exc:
            print(f"{path}:{reader.line_num}: bad row: {exc}", file=sys.stderr)
            n_bad += 1
            continue
        if None in row:  # more cells than header columns
            print(f"{path}:{reader.line_num}: bad row: more cells than header columns", file=sys.stderr)
            n_bad += 1
            continue
        good.append(({k: v for k, v in row.items() if k is not None}, target, pitch))
    return header, good, n_bad


def _cell(row: dict, column: str) -> float:
    raw = row.get(column)
    if raw is None or raw.strip() == "":
        raise ValueError(f"column {column} is missing")
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"column {column} = {raw.strip()!r}: expected a number") from None
    if not math.isfinite(value):
        raise ValueError(f"column {column} = {raw.strip()!r}: expected a finite number")
    return value


def _open_out(out: str):
    try:
        return open(out, "w", newline="")  # noqa: SIM115 - closed by the caller
    except OSError as exc:
        raise CliError(f"{out}: cannot write: {exc.strerror}") from exc


# ---------------------------------------------------------------- urdf


def cmd_urdf(args: argparse.Namespace) -> int:
    from ik_net.urdf import to_urdf

    text = to_urdf(load_arm_or_fail(args.arm))
    if not args.out:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text)
    except OSError as exc:
        raise CliError(f"{args.out}: cannot write: {exc.strerror}") from exc
    print(f"armctl urdf: wrote {args.out}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------- helpers


def _finite(text: str, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"{name} = {text!r}: expected a number") from None
    if not math.isfinite(value):
        raise CliError(f"{name} = {text!r}: expected a finite number")
    return value


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _print_table(rows: list[list[str]], left: tuple[int, ...] = (0,)) -> None:
    """Columns in `left` left-aligned (names), the others right-aligned (numbers)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        cells = [c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))]
        print("  ".join(cells).rstrip())
