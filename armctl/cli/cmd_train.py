"""`armctl train`, `armctl eval`, `armctl plot`: the neural IK's offline tools (need torch to train).

    armctl eval --n 2000                     the shipped model against held-out targets
    armctl plot errors --out plots

torch and matplotlib are imported inside the handlers only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from armctl.cli.common import (
    CliError,
    add_arm_option,
    add_image_option,
    add_json_option,
    image_model_path,
    load_arm_or_fail,
    print_json,
)

TRAIN_EPILOG = """\
examples:
  armctl train --out models/mine                       # the shipped default's recipe
  armctl train --method lm --loss joint --sampling joint --out paper   # the paper's recipe
  armctl train --method adam --hidden 40,40,40 --epochs 300 --out big
  armctl eval --model models/mine.json

The model is written as PATH.json + PATH.npz (no pickle) and the training report as
PATH.report.json (also inside the model's metadata). Ctrl-C stops early and keeps the best
model so far. See docs/ANN.md for the measured numbers.
"""


def register(sub: argparse._SubParsersAction) -> None:
    _register_train(sub)
    _register_eval(sub)
    _register_plot(sub)


# Defaults live in ik_net.train.TrainConfig (importing it pulls in torch, which `armctl --help`
# must not); options left unset fall through to it. tests/ik_net/test_cli_train.py checks
# that these help defaults match TrainConfig.
HELP_DEFAULTS = {
    "method": "lm",
    "loss": "fk",
    "hidden": "10,10,10,10",
    "activation": "tanh",
    "epochs": 1200,
    "n_train": 20000,
    "n_val": 4000,
    "sampling": "mixed",
    "limit_share": 0.25,
    "head_margin": 0.0,
    "seed": 0,
    "posture_weight": 0.001,
    "lm_batch": 2000,
    "max_fail": 50,
    "damping": "identity",
    "gram_dtype": "float64",
    "warmup_epochs": 3,
    "lr": 0.003,
    "adam_batch": 256,
    "threads": 1,
    "lbfgs_steps": 0,
}


def _register_train(sub: argparse._SubParsersAction) -> None:
    d = HELP_DEFAULTS
    p = sub.add_parser(
        "train",
        help="train the neural IK (torch, CPU)",
        description="Train the IK network (3 inputs, 4 joint outputs, bounded to the joint limits).",
        epilog=TRAIN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arm_option(p)
    opt = p.add_argument
    opt("--method", choices=("lm", "adam"),
        help=f"lm: Levenberg-Marquardt as MATLAB trainlm (the paper's); adam: for larger nets (default: {d['method']})")
    opt("--loss", choices=("joint", "fk"),
        help="joint: MSE on joint angles (the paper's); fk: tip-position MSE through the forward "
             f"kinematics + a small posture term (default: {d['loss']})")
    opt("--hidden", metavar="N,N,...", help=f"hidden layer sizes (default: {d['hidden']}, the paper's 40 neurons)")
    opt("--activation", choices=("tanh", "relu"), help=f"hidden activation (default: {d['activation']})")
    opt("--epochs", type=int, help=f"LM or Adam epochs (default: {d['epochs']})")
    opt("--n-train", type=int, help=f"training points (default: {d['n_train']})")
    opt("--n-val", type=int, help=f"validation points (default: {d['n_val']})")
    opt("--sampling", choices=("joint", "workspace", "mixed", "limits"),
        help="training targets uniform in joint space (paper), in the workspace, half each, or only near "
             f"joint limits (default: {d['sampling']})")
    opt("--limit-share", type=float, metavar="SHARE",
        help="share of the training points with one or more joints at or within 1e-3 rad of a limit, "
             f"on top of --sampling (default: {d['limit_share']:g})")
    opt("--head-margin", type=float, metavar="SHARE",
        help="widen the bounded head's range by this share of each joint's range on both sides, then clip "
             f"to the limits, so the net can land exactly on a limit (default: {d['head_margin']:g})")
    opt("--seed", type=int, help=f"seed for data, init and batches (default: {d['seed']})")
    opt("--posture-weight", type=float,
        help=f"weight of the pull toward mid-range joints, fk loss only (default: {d['posture_weight']:g})")
    opt("--lm-batch", type=int, help=f"points per LM epoch, a fresh random subset each epoch (default: {d['lm_batch']})")
    opt("--max-fail", type=int,
        help=f"LM: stop after this many epochs without a better validation loss (default: {d['max_fail']})")
    opt("--damping", choices=("identity", "scaled"),
        help="LM damping: identity (trainlm's mu I) or scaled (Marquardt's mu diag(J^T J), Jacobi-scaled "
             f"solve) (default: {d['damping']})")
    opt("--gram-dtype", choices=("float64", "float32"),
        help=f"LM: precision of the J^T J product; float32 needs --damping scaled (default: {d['gram_dtype']})")
    opt("--warmup-epochs", type=int, help=f"LM: Adam epochs before LM starts (default: {d['warmup_epochs']})")
    opt("--lr", type=float, help=f"Adam learning rate (default: {d['lr']:g})")
    opt("--adam-batch", type=int, help=f"Adam: points per step (default: {d['adam_batch']})")
    opt("--lbfgs-steps", type=int, help=f"Adam: L-BFGS iterations after Adam (default: {d['lbfgs_steps']})")
    opt("--threads", type=int,
        help=f"torch CPU threads (default: {d['threads']}); 1 wastes far less CPU on a busy machine")
    opt("--init", dest="init_model", metavar="PATH",
        help="start from this model's weights (same arm, layers and activation) instead of a random init")
    opt("--time-limit", type=float, metavar="SECONDS", help="stop after this many seconds, keeping the best model")
    opt("--out", required=True, metavar="PATH", help="write PATH.json + PATH.npz (+ PATH.report.json)")
    opt("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)


def _register_eval(sub: argparse._SubParsersAction) -> None:
    from ik_net.evaluate import DEFAULT_EVAL_N, DEFAULT_EVAL_SEED  # numpy only, no torch

    p = sub.add_parser(
        "eval",
        help="tip error of a model on held-out targets and the paper's 7 points",
        description="Measure a model: float64 forward kinematics of its joints against the targets.",
    )
    add_arm_option(p)
    p.add_argument("--model", default=None, metavar="PATH", help="model .json (default: the shipped model)")
    add_image_option(p)
    p.add_argument("--n", type=int, default=DEFAULT_EVAL_N, help=f"held-out random reachable targets (default: {DEFAULT_EVAL_N})")
    p.add_argument("--seed", type=int, default=DEFAULT_EVAL_SEED, help=f"seed of the held-out set (default: {DEFAULT_EVAL_SEED})")
    p.add_argument("--averaging", action="store_true",
                   help="also measure the joint-MSE recipe's averaging floor (adds an 'averaging' block)")
    add_json_option(p)
    p.set_defaults(func=cmd_eval)


def _register_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="PNG figures: workspace cloud, test points, error maps",
        description="Figures like the paper's 4-7 (workspace, test points) and error plots, as PNGs.",
    )
    p.add_argument("what", choices=("workspace", "points", "errors", "all"), help="which figure(s)")
    add_arm_option(p)
    p.add_argument("--model", default=None, metavar="PATH", help="model .json (default: the shipped model)")
    p.add_argument("--out", default="plots", metavar="DIR", help="output directory (default: plots)")
    p.add_argument("--n", type=int, default=5000, help="points in clouds and error maps (default: 5000)")
    p.set_defaults(func=cmd_plot)


def _parse_hidden(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise CliError(f"--hidden {text!r}: expected comma-separated integers like 10,10,10,10") from None
    if not sizes or min(sizes) < 1:
        raise CliError(f"--hidden {text!r}: expected positive layer sizes")
    return sizes


def cmd_train(args: argparse.Namespace) -> int:
    arm = load_arm_or_fail(args.arm)
    try:
        from ik_net.train import TrainConfig, train
    except ImportError as exc:
        raise CliError(f"training needs torch ({exc}); install with: pip install -e .[train]") from exc
    given = {key: getattr(args, key) for key in HELP_DEFAULTS if getattr(args, key) is not None}
    if "hidden" in given:
        given["hidden"] = _parse_hidden(given["hidden"])
    cfg = TrainConfig(**given, time_limit_s=args.time_limit, init_model=args.init_model)
    if cfg.posture_weight < 0 or min(cfg.lm_batch, cfg.adam_batch, cfg.threads) < 1 or cfg.max_fail < 1 or cfg.lr <= 0:
        raise CliError("--posture-weight >= 0, --lm-batch >= 1, --max-fail >= 1 and --lr > 0 expected")
    try:
        model, report = train(arm, cfg, progress=not args.quiet)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    report["command"] = "armctl " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("armctl") else None
    model.metadata["training"] = report
    json_path = model.save(args.out)
    report_path = json_path.with_suffix(".report.json")
    report_path.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"wrote {json_path} (+ .npz, {report_path.name}): {model.n_params} params, "
        f"{report['epochs_run']} epochs in {report['train_time_s']:.0f} s ({report['stop_reason']}), "
        f"val mean {report['val_mean_mm']:.3f} mm, p99 {report['val_p99_mm']:.3f} mm, "
        f"max {report['val_max_mm']:.3f} mm; model hash {model.hash}"
    )
    return 0


def _load_checked_model(arm, path: str | None):
    from ik_net.model import ModelFileError, check_model_arm, load_model

    try:
        model = load_model(path)
        check_model_arm(model, arm.name, arm.hash)
    except ModelFileError as exc:
        raise CliError(str(exc)) from exc
    return model


def cmd_eval(args: argparse.Namespace) -> int:
    from ik_net.evaluate import averaging_floor, evaluate
    from ik_net.paper import paper_errors_mm

    arm = load_arm_or_fail(args.arm)
    if args.n < 1:
        raise CliError("--n must be >= 1")
    args.model = image_model_path(arm, args.model, args.image)  # --image: the model it was built from
    model = _load_checked_model(arm, args.model)
    try:
        result = evaluate(arm, args.model, n=args.n, seed=args.seed)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    if args.averaging:
        result["averaging"] = averaging_floor(arm)
    if args.json:
        print_json(result)
        return 0
    _print_eval(result, model, paper_errors_mm(), args.n)
    return 0


def _print_eval(result: dict, model, paper_err_mm, n: int) -> None:
    from ik_net.evaluate import EVAL_BLOCKS

    meta = model.metadata
    print(
        f"model {model.hash}: {model.arm_name}, {'-'.join(map(str, [3, *model.hidden_sizes, len(model.lower_rad)]))} "
        f"{model.activation}, {model.n_params} params, trained {meta.get('method', '?')}/{meta.get('loss', '?')}"
    )
    _print_paper_points("float network", result["paper_points"], paper_err_mm)
    if "paper_points_firmware" in result:
        _print_paper_points("firmware engine (network + integer refinement)", result["paper_points_firmware"], paper_err_mm)
    print(f"\nHeld-out: {n} random reachable targets (float64 FK of the returned joints):")
    for block in EVAL_BLOCKS:
        _print_summary(block, result[block])
    titles = {"near_limit": "near-limit targets (one or more joints within 1e-3 rad of a limit)",
              "mix": f"the mix ({100 * result['mix']['near_limit_share']:.0f} % near-limit)"}
    for name, title in titles.items():
        print(f"\nOn {result[name]['float']['n']} {title}:")
        for block in EVAL_BLOCKS:
            _print_summary(block, result[name][block])
    if "cost" in result:
        c = result["cost"]
        print(f"\nFirmware cost per solve (Cortex-M4 estimate, docs/FIXED_POINT.md): mean {c['cycles_mean']:.0f} cycles "
              f"(p99 {c['cycles_p99']:.0f}, max {c['cycles_max']}; {100 * c['within_budget']:.2f} % within {c['cycles_budget']}), "
              f"{c['us_at_100mhz_mean']:.1f} us at 100 MHz; tables {c['flash_bytes']} B flash, stack {c['stack_bytes']} B")
    if "averaging" in result:
        a = result["averaging"]
        print(f"\nJoint-MSE averaging floor (ideal regressor on joint-uniform data): mean {a['mean_mm']:.2f} mm, "
              f"p99 {a['p99_mm']:.2f} mm, max {a['max_mm']:.2f} mm; joint spread {a['joint_spread_rms_deg']:.1f} deg RMS")


def _print_summary(block: str, m: dict) -> None:
    line = (f"  {block:8s} mean {m['mean_mm']:.3f} mm  p95 {m['p95_mm']:.3f}  p99 {m['p99_mm']:.3f}  "
            f"max {m['max_mm']:.3f} mm  within limits {100 * m['within_limits']:.2f} %")
    if "reported_reachable" in m:
        line += f"  reported reachable {100 * m['reported_reachable']:.2f} %"
    print(line)


def _print_paper_points(title: str, rows: list[dict], paper_err_mm) -> None:
    print(f"\nThe paper's 7 test points (cm), as its Table 2, {title}:")
    print(f"{'#':>2}  {'desired x, y, z':>22}  {'obtained x, y, z':>22}  {'error mm':>8}  {'paper mm':>8}")
    for k, row in enumerate(rows):
        d = ", ".join(f"{v / 10:6.2f}" for v in row["desired_mm"])
        r = ", ".join(f"{v / 10:6.2f}" for v in row["reached_mm"])
        print(f"{k + 1:>2}  {d:>22}  {r:>22}  {row['error_mm']:8.3f}  {paper_err_mm[k]:8.3f}")
    errs = [row["error_mm"] for row in rows]
    print(f"    mean {sum(errs) / len(errs):.3f} mm, max {max(errs):.3f} mm "
          f"(paper: {paper_err_mm.mean():.2f} mm mean, {paper_err_mm.max():.2f} mm max)")


def cmd_plot(args: argparse.Namespace) -> int:
    from ik_net import plots

    arm = load_arm_or_fail(args.arm)
    if args.n < 10:
        raise CliError("--n must be >= 10")
    out = Path(args.out)
    needs_model = args.what in ("points", "errors", "all")
    model = _load_checked_model(arm, args.model) if needs_model else None
    written = plots.make_plots(args.what, arm, model, out, n=args.n)
    for path in written:
        print(path)
    return 0
