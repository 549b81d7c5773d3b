"""`armctl build --arm FILE`: a firmware image for the arm (docs/IMAGE.md).

Trains (bounded by --budget-s, a progress bar while it runs), quantises, exports, verifies
(float, fixed and firmware accuracy on held-out uniform and near-limit targets; the C twin
bit-exact when a C compiler exists) and writes the image: to --out, else to the per-user
cache keyed by the arm hash, where `armctl dryrun/sim --arm FILE` find it.
"""

from __future__ import annotations

import argparse
import sys

from armctl.cli.common import CliError, add_json_option, load_arm_or_fail, print_json

EPILOG = """examples:
  armctl build --arm myarm.toml                       # ~10 minutes; the image goes to the cache
  armctl dryrun workspace --arm myarm.toml            # then fly it (finds the image by hash)
  armctl build --arm myarm.toml --out img/ --model models/mine.json   # no training
"""


def register(sub: argparse._SubParsersAction) -> None:
    from armctl.build import DEFAULT_BUDGET_S, DEFAULT_WARMUP_EPOCHS

    p = sub.add_parser("build", help="train, quantise, verify and write a firmware image for an arm",
                       description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arm", required=True, metavar="NAME_OR_PATH", help="arm TOML file (or shipped arm name)")
    p.add_argument("--out", metavar="DIR", help="image directory (default: $ARMSIM_CACHE or "
                   "$XDG_CACHE_HOME/armsim, images/<arm-hash>/)")
    p.add_argument("--budget-s", type=float, default=DEFAULT_BUDGET_S, metavar="S",
                   help=f"training time budget in seconds (default {DEFAULT_BUDGET_S:.0f}: the build fits 10 minutes)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--model", metavar="PATH", help="use this trained model (JSON) and skip training")
    p.add_argument("--hidden", metavar="N,N,...", help="hidden layer sizes (default: the training default, 10,10,10,10)")
    p.add_argument("--n-train", type=int, metavar="N", help="training samples (default: the training default, 20000)")
    p.add_argument("--warmup-epochs", type=int, metavar="N",
                   help=f"Adam epochs before Levenberg-Marquardt (default {DEFAULT_WARMUP_EPOCHS})")
    p.add_argument("--epochs", type=int, metavar="N",
                   help="training epochs at most (default: the training default, 1000); with a budget "
                   "that is not reached, the same seed gives the same image on any load")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_json_option(p)
    p.set_defaults(func=cmd_build)


def _hidden(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        sizes = [int(v) for v in text.split(",")]
    except ValueError as exc:
        raise CliError(f"--hidden takes sizes like 10,10,10, not {text!r}") from exc
    if not sizes or min(sizes) < 1:
        raise CliError(f"--hidden: sizes must be positive, not {text!r}")
    return sizes


def _fmt(block: dict) -> str:
    text = (f"mean {block['mean_mm']:.4f} mm, p99 {block['p99_mm']:.4f}, max {block['max_mm']:.4f}, "
            f"{100 * block['within_limits']:.1f} % within limits")
    if "reported_reachable" in block:
        text += f", {100 * block['reported_reachable']:.1f} % reported reached"
    return text + f" (n {block['n']})"


def cmd_build(args: argparse.Namespace) -> int:
    from armctl.build import BuildError, build
    from ik_net.export import ExportError

    arm = load_arm_or_fail(args.arm)
    if args.n_train is not None and args.n_train < 10:
        raise CliError(f"--n-train must be >= 10, not {args.n_train}")
    if args.epochs is not None and args.epochs < 1:
        raise CliError(f"--epochs must be >= 1, not {args.epochs}")
    if args.warmup_epochs is not None and args.warmup_epochs < 0:
        raise CliError(f"--warmup-epochs must be >= 0, not {args.warmup_epochs}")
    try:
        res = build(arm, out_dir=args.out, budget_s=args.budget_s, seed=args.seed, model_path=args.model,
                    hidden=_hidden(args.hidden), n_train=args.n_train,
                    warmup_epochs=args.warmup_epochs, epochs=args.epochs, progress=not args.quiet and sys.stderr.isatty())
    except (BuildError, ExportError) as exc:
        raise CliError(str(exc)) from exc
    except OSError as exc:
        raise CliError(f"cannot write the image: {exc}") from exc
    m = res.manifest
    if args.json:
        print_json({"image": str(res.image_dir), "model": str(res.model_path), "training": res.training,
                    "timings_s": {k: round(v, 2) for k, v in res.timings_s.items()}, "manifest": m})
        return 0
    print(f"image {res.image_dir}: arm {m['arm_name']} ({m['arm_hash']}), model {m['model_hash']}, "
          f"network {'-'.join(map(str, m['network']))}, firmware.img {m['image_bytes']} B")
    if res.training:
        t = res.training
        print(f"  training {t.get('epochs_run')} epochs, stopped by {t.get('stop_reason')}")
    for engine in ("float", "fixed", "firmware"):
        for kind, block in m["accuracy"].get(engine, {}).items():
            print(f"  {engine:8s} {kind:10s} {_fmt(block)}")
    twin = m["accuracy"].get("c_twin", {})
    print("  C twin   " + (f"{twin['solves']} solves, {twin['mismatches']} mismatches "
                           f"({'bit-exact' if twin['bit_exact'] else 'NOT bit-exact'})"
                           if twin.get("checked") else f"not checked: {twin.get('reason')}"))
    print("  " + ", ".join(f"{k} {v:.1f} s" for k, v in res.timings_s.items()))
    print(f"run it: armctl dryrun workspace --arm {arm.source}" + (f" --image {res.image_dir}" if args.out else ""))
    return 0
