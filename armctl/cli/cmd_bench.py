"""`armctl bench`: the performance suite, every figure side by side in one run.

Sections (``--only``): ``ik`` (every IK engine and the third-party libraries, armctl/bench/ik.py),
``firmware`` (estimated Cortex-M4 cycles per solve and per control tick), ``sim`` (simulated
seconds per wall second, armctl/bench/sim.py), ``dryrun`` (whole shipped missions through
``armctl dryrun``, armctl/bench/dryrun.py), ``link`` (ping and command rates over pty and
virtual CAN, armctl/bench/link.py), ``train`` (time to reach the shipped model's accuracy).

Each figure is a median over ``--repeats`` with its min..max spread; ``--json`` prints one key
per figure with the unit in the key name. What could not run is listed under "skipped" with the
reason; a section that crashed is listed under "errors" and the exit code is 1. The goal rows
(issue 9) are PASS / MISS with the measured ratio. The benches are the importable package
``armctl.bench``, so this runs from an installed package as well as from a checkout.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path
from typing import Any

from armctl.cli.common import (
    CliError,
    add_arm_option,
    add_image_option,
    add_json_option,
    print_json,
)
from firmware_sim.board import BOARD
from ik_net.cost_model import REFERENCE_CPU_HZ

SECTIONS = ("ik", "firmware", "sim", "dryrun", "link", "train")
DRYRUN_MIN_REALTIME_X = 200.0  # issue 18: armctl dryrun paper7, kinematic plant
DLS_MAX_PER_TARGET_US = 200.0  # issue 18
TRAIN_BUDGET_S = 600.0
TRAIN_FAST_BUDGET_S = 120.0  # issue 18: the shipped recipe to its own accuracy  # issue 3: the default model trains in under 10 minutes here
# Issue 4's reference core (5,000 cycles = 50 us at 100 MHz): the keys that name it; the
# modelled board's own clock is BOARD.cpu_hz (firmware_sim/board.py)
CORE_HZ = REFERENCE_CPU_HZ
TICK_HZ = BOARD.tick_hz

EPILOG = """\
examples:
  armctl bench --quick                 # everything, small sizes (CI: seconds)
  armctl bench                         # the full suite (a few minutes)
  armctl bench --only ik --n 10000     # IK engines only
  armctl bench --only train            # the full time-to-accuracy training run (minutes)
  armctl bench --quick --json          # machine-readable: figures, spread, skipped, goals

Third-party comparisons need the bench extra: pip install -e '.[bench]' (ikpy,
roboticstoolbox-python); without it they are reported as skipped. docs/PERFORMANCE.md has the
latest table and the machine it came from.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="performance suite: IK engines, firmware cycles, simulator, link, training",
        description="Measure every engine and subsystem side by side on this machine.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arm_option(p)
    add_image_option(p)
    add_json_option(p)
    p.add_argument("--quick", action="store_true", help="small sizes for CI (well under a minute)")
    p.add_argument("--only", metavar="LIST", help=f"comma-separated sections: {','.join(SECTIONS)} (default: all)")
    p.add_argument("--n", type=int, metavar="N", help="IK targets (default 10000; --quick 300)")
    p.add_argument("--repeats", type=int, metavar="R", help="repeats per figure (default 5; --quick 3)")
    p.add_argument("--engines", metavar="LIST",
                   help="IK engines to run, comma-separated (e.g. analytic,numpy_dls,ann_numpy,c_twin,rtb,ikpy_dogbox; "
                        "an unknown name lists them all)")
    p.add_argument("--markdown", metavar="FILE",
                   help="also write the tables as Markdown between the bench markers of FILE "
                        "(e.g. docs/PERFORMANCE.md; the rest of the file is kept)")
    p.set_defaults(func=cmd_bench)


def parse_sections(text: str | None) -> list[str]:
    if not text:
        return list(SECTIONS)
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in SECTIONS]
    if bad or not names:
        raise CliError(f"--only: unknown section {', '.join(bad) or repr(text)} (choose from {','.join(SECTIONS)})")
    return names


def cmd_bench(args: argparse.Namespace) -> int:
    sections = parse_sections(args.only)
    n = args.n if args.n is not None else (300 if args.quick else 10_000)
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 5)
    if n < 10 or repeats < 1:
        raise CliError("--n must be >= 10 and --repeats >= 1")
    from armctl.bench.common import Results, eprint, machine_info
    from ik_net.arm import ArmConfigError, load_arm

    try:
        load_arm(args.arm)
    except ArmConfigError as exc:
        raise CliError(str(exc)) from exc
    if args.engines:
        from armctl.bench.ik import engine_names

        unknown = sorted({e.strip() for e in args.engines.split(",") if e.strip()} - set(engine_names()))
        if unknown:
            raise CliError(f"--engines: unknown IK engine {', '.join(unknown)} (known: {', '.join(engine_names())})")
    res = Results()
    t_start = time.perf_counter()
    load_before = _loadavg()
    ctx = {"args": args, "n": n, "repeats": repeats, "quick": args.quick, "explicit": args.only is not None}
    for name in sections:
        t0 = time.perf_counter()
        if not args.json:
            eprint(f"bench: {name} ...")
        try:
            SECTION_RUNNERS[name](res, ctx)
        except _SectionSkip as exc:
            res.skip(name, str(exc))
        except Exception as exc:  # one broken section must not hide the others
            res.error(name, exc)
        res.put(f"bench.{name}.wall_s", round(time.perf_counter() - t0, 3))
    evaluate_goals(res, sections)
    info = machine_info()
    info["loadavg_1min_before"] = f"{load_before:.2f}"
    info["loadavg_1min_after"] = f"{_loadavg():.2f}"
    out = {
        "machine": info,
        "config": {"arm": args.arm, "quick": args.quick, "n": n, "repeats": repeats, "sections": sections,
                   "spread": "min..max over repeats", "core_hz": CORE_HZ, "tick_hz": TICK_HZ,
                   "board_cpu_hz": BOARD.cpu_hz},
        **res.as_json(),
        "wall_s": round(time.perf_counter() - t_start, 2),
    }
    if args.json:
        print_json(out)
    else:
        print(render_report(res, out))
    if args.markdown:
        write_markdown(Path(args.markdown), render_markdown(res, out), sections)
    return 1 if res.errors else 0


class _SectionSkip(Exception):
    pass


def _loadavg() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return math.nan


# -- sections -----------------------------------------------------------------------------------


def run_ik(res, ctx: dict) -> None:
    from armctl.bench.ik import IkConfig, run_ik_bench

    args = ctx["args"]
    from armctl.cli.common import image_model_path, load_arm_or_fail

    model = image_model_path(load_arm_or_fail(args.arm), None, args.image)  # --image: the model it carries
    cfg = IkConfig(
        arm_name=args.arm,
        model_path=str(model) if model else None,
        image=args.image,
        n=ctx["n"],
        repeats=ctx["repeats"],
        budget_s=0.05 if ctx["quick"] else 1.0,
        min_per_target=2 if ctx["quick"] else 20,
        max_per_target_batchable=100 if ctx["quick"] else 2_000,
        quick=ctx["quick"],
    )
    only = {e.strip() for e in args.engines.split(",") if e.strip()} if args.engines else None
    run_ik_bench(cfg, res, only)


def run_firmware(res, ctx: dict) -> None:
    from armctl.bench.ik import run_firmware_cost

    run_firmware_cost(ctx["args"].arm, 50 if ctx["quick"] else 1_000, CORE_HZ, TICK_HZ, res, callgrind=not ctx["quick"])
    # the same solves on the modelled board's clock (the keys above are at the reference clock)
    at_ref_us = res.get("firmware.solve_mean_at_core_us")
    if at_ref_us is not None:
        res.put("firmware.solve_mean_at_board_clock_us", at_ref_us * CORE_HZ / BOARD.cpu_hz)
        res.put("firmware.tick_share_at_board_clock_pct", res.get("firmware.tick_share_pct") * CORE_HZ / BOARD.cpu_hz)


# armctl/bench/sim.py's per-plant fields -> our key names (unit in the name), by kind.
SIM_MEDIAN_FIELDS = {"realtime_factor": "realtime_x", "us_per_tick": "tick_us", "wall_s": "wall_s"}
SIM_COUNT_FIELDS = {"sim_s": "sim_s", "telemetry_frames": "telemetry_frames_n", "telemetry_hz": "telemetry_hz",
                    "moves": "moves_n", "faults": "fault_flags_n", "tick_overruns": "tick_overruns_n",
                    "exceptions": "exceptions_n", "physics_substep_hz": "physics_substep_hz"}


def run_sim(res, ctx: dict) -> None:
    """armctl/bench/sim.py's run_sim_bench, repeated R times: median and spread per plant."""
    from armctl.bench.common import Stat

    mod = _import_external("armctl.bench.sim")
    runs = [mod.run_sim_bench(ctx["quick"]) for _ in range(ctx["repeats"])]
    for plant in ("kinematic", "physics"):
        rows = [r.get(plant) for r in runs]
        if not rows[0]:
            res.skip(f"sim.{plant}", "run_sim_bench returned no figures for this plant")
            continue
        if "error" in rows[0]:
            res.skip(f"sim.{plant}", str(rows[0]["error"]))
            continue
        for field, name in SIM_MEDIAN_FIELDS.items():
            if isinstance(rows[0].get(field), int | float):
                res.put(f"sim.{plant}.{name}", Stat.of([float(r[field]) for r in rows]))
        for field, name in SIM_COUNT_FIELDS.items():
            v = rows[-1].get(field)
            if isinstance(v, int | float) and not isinstance(v, bool):
                res.put(f"sim.{plant}.{name}", v)
        res.notes[f"sim.{plant}"] = f"servo {rows[0].get('servo')}, IK moves {'on' if rows[0].get('ik') else 'off'}"


def run_dryrun(res, ctx: dict) -> None:
    """armctl/bench/dryrun.py: shipped missions through the whole dry run, R timed runs each."""
    from armctl.bench.common import Stat, fmt_stat
    from armctl.bench.dryrun import run_dryrun_bench

    rows = []
    for runs in run_dryrun_bench(ctx["quick"], ctx["repeats"], ctx["args"].arm):
        first = runs[0]
        key = f"dryrun.{first.mission}.{first.transport}"
        res.put(f"{key}.realtime_x", Stat.of([r.realtime_x for r in runs]))
        res.put(f"{key}.run_realtime_x", Stat.of([r.run_realtime_x for r in runs]))
        res.put(f"{key}.wall_s", Stat.of([r.wall_s for r in runs]))
        res.put(f"{key}.sim_s", first.sim_s)
        res.put(f"{key}.reached_n", first.reached)
        res.put(f"{key}.waypoints_n", first.waypoints)
        rows.append([first.mission, first.transport, f"{first.sim_s:.2f}", fmt_stat(res, f"{key}.wall_s"),
                     fmt_stat(res, f"{key}.realtime_x"), fmt_stat(res, f"{key}.run_realtime_x"),
                     f"{first.reached}/{first.waypoints}"])
    res.tables.append((f"Dry run: shipped missions, kinematic plant, ideal servos ({ctx['repeats']} runs each)",
                       ["mission", "transport", "simulated s", "wall s (whole call)", "x real time",
                        "x real time (runner only)", "reached"], rows))


def _import_external(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name):
            raise _SectionSkip(f"{module.replace('.', '/')}.py not there yet") from exc
        raise


def run_link(res, ctx: dict) -> None:
    """armctl/bench/link.py's run_link_bench (its keys already carry units), once in --quick,
    up to 3 times otherwise: every figure then a median with its spread over the runs."""
    from armctl.bench.common import Stat, fmt_stat

    mod = _import_external("armctl.bench.link")
    runs = [flatten(mod.run_link_bench(ctx["quick"]), "link") for _ in range(1 if ctx["quick"] else min(ctx["repeats"], 3))]
    for key, first in runs[0].items():
        values = [r.get(key) for r in runs]
        if isinstance(first, bool) or not isinstance(first, int | float):
            if first is None:
                res.skip(key, "not measured")
            elif isinstance(first, str | bool):
                res.put(key, first)
            continue
        nums = [float(v) for v in values if isinstance(v, int | float)]
        res.put(key, Stat.of(nums) if len(set(nums)) > 1 else first)
    transports = sorted({k.split(".")[1] for k in res.figures if k.startswith("link.") and k.endswith(".ping_p50_ms")})
    rows = [[t, fmt_stat(res, f"link.{t}.ping_p50_ms"), fmt_stat(res, f"link.{t}.ping_p99_ms"),
             fmt_stat(res, f"link.{t}.commands_per_s"), str(res.get(f"link.{t}.pings_n"))] for t in transports]
    if rows:
        res.tables.append((f"Link: round trips to the simulated firmware ({len(runs)} run(s))",
                           ["transport", "ping p50 ms", "ping p99 ms", "commands/s", "pings"], rows))


def flatten(obj: Any, prefix: str) -> dict[str, Any]:
    """Nested dicts -> dotted keys (lower-case, [a-z0-9_] segments)."""
    import re

    out: dict[str, Any] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            seg = re.sub(r"[^a-z0-9_]+", "_", str(k).lower()).strip("_") or "x"
            out.update(flatten(v, f"{prefix}.{seg}"))
    elif isinstance(obj, list | tuple) and all(isinstance(v, int | float) for v in obj) and len(obj) == 2:
        out[prefix] = obj[0]  # a (value, spread) pair is not a convention here: keep the value
    else:
        out[prefix] = obj
    return out


def run_train(res, ctx: dict) -> None:
    """Full (only with an explicit `--only ...train` and no --quick): the shipped default
    model's recipe, timed until its validation mean error reaches the shipped model's.
    Otherwise a tiny run (a few seconds) that shows the error falling, plus the shipped
    model's recorded training time."""
    try:
        import torch  # noqa: F401
    except ImportError as exc:
        raise _SectionSkip(f"torch not installed: {exc}") from exc
    from ik_net.arm import load_arm
    from ik_net.model import ModelFileError, load_model

    arm = load_arm(ctx["args"].arm)
    try:
        model = load_model(None)
    except ModelFileError as exc:
        raise _SectionSkip(f"no default model: {exc}") from exc
    report = (model.metadata or {}).get("training", {})
    goal_mm = report.get("val_mean_mm")
    if report.get("train_time_s") is not None:
        res.put("train.default_model.recorded_train_s", float(report["train_time_s"]))
    if goal_mm is not None:
        res.put("train.default_model.val_mean_mm", float(goal_mm))
    if report.get("train_time_s") and report.get("epochs_run"):
        res.put("train.default_model.recorded_epoch_ms", 1e3 * float(report["train_time_s"]) / int(report["epochs_run"]))
    if ctx["explicit"] and not ctx["quick"]:
        if goal_mm is None or "config" not in report or model.arm_name != arm.name:
            raise _SectionSkip("the default model carries no training config/val error for this arm")
        _time_to_accuracy(arm, report["config"], float(goal_mm), res)
    else:
        _tiny_train(arm, res)
        res.skip("train.to_default_accuracy_s", "full run only with `armctl bench --only train` (minutes)")


def _timed_trainer(arm, cfg, goal_mm: float | None):
    """A Trainer that notes when validation first reaches goal_mm and stops there."""
    from ik_net.train import Trainer

    class TimedTrainer(Trainer):
        reached_s: float | None = None
        first_val_mm: float | None = None
        last_val_mm: float | None = None

        def check_val(self, epoch, train_loss, extra=None):
            val, val_mm = super().check_val(epoch, train_loss, extra)
            if self.first_val_mm is None:
                self.first_val_mm = val_mm
            self.last_val_mm = val_mm
            if goal_mm is not None and self.reached_s is None and val_mm <= goal_mm:
                self.reached_s = time.monotonic() - self.t0
            return val, val_mm

        def out_of_time(self) -> bool:
            return self.reached_s is not None or super().out_of_time()

    return TimedTrainer(arm, cfg, progress=False)


def _time_to_accuracy(arm, config: dict, goal_mm: float, res) -> None:
    from ik_net.train import TrainConfig

    cfg = TrainConfig.from_recorded(config)  # the shipped model's recipe as it ran, not today's defaults
    recorded = res.get("train.default_model.recorded_train_s") or 600.0
    # Give up (MISS) at twice the recorded time, or the 10 minutes issue 3 allows, if longer.
    cfg.time_limit_s = max(2.0 * float(recorded), TRAIN_BUDGET_S)
    t0 = time.perf_counter()
    trainer = _timed_trainer(arm, cfg, goal_mm)
    trainer.run()
    res.put("train.full.wall_s", time.perf_counter() - t0)
    res.put("train.full.epochs_n", int(trainer.state.epochs_run))
    res.put("train.full.last_val_mean_mm", float(trainer.last_val_mm or math.nan))
    res.put("train.full.epoch_ms", 1e3 * (time.perf_counter() - t0) / max(int(trainer.state.epochs_run), 1))
    if trainer.reached_s is None:
        res.skip("train.to_default_accuracy_s", f"not reached within {cfg.time_limit_s:.0f} s")
        res.put("train.full.gave_up_after_s", float(cfg.time_limit_s))
    else:
        res.put("train.to_default_accuracy_s", trainer.reached_s)


def _tiny_train(arm, res) -> None:
    import torch

    from ik_net.train import TrainConfig

    cfg = TrainConfig(method="lm", loss="fk", hidden=[10, 10, 10, 10], epochs=6, n_train=600, n_val=200,
                      lm_batch=600, max_fail=50, time_limit_s=15.0, sampling="joint")
    t0 = time.perf_counter()
    trainer = _timed_trainer(arm, cfg, None)
    # One thread for the tiny run: Trainer's 2-thread setting makes a small LM epoch ~10x
    # slower on this 2-core machine whenever the other core is busy (the full run keeps it).
    torch.set_num_threads(1)
    trainer.run()
    wall = time.perf_counter() - t0
    epochs = max(int(trainer.state.epochs_run), 1)
    res.put("train.tiny.wall_s", wall)
    res.put("train.tiny.epochs_n", epochs)
    res.put("train.tiny.epoch_ms", 1e3 * wall / epochs)
    res.put("train.tiny.first_val_mean_mm", float(trainer.first_val_mm))
    res.put("train.tiny.last_val_mean_mm", float(trainer.last_val_mm))
    res.notes["train.tiny"] = "LM, fk loss, 10-10-10-10, 600 joint-uniform points, 6 epochs, 1 torch thread (shows the error falling)"


SECTION_RUNNERS = {"ik": run_ik, "firmware": run_firmware, "sim": run_sim, "dryrun": run_dryrun,
                   "link": run_link, "train": run_train}


# -- goals ---------------------------------------------------------------------------------------


def evaluate_goals(res, sections: list[str]) -> None:
    from armctl.bench.common import Goal

    goals: list[Goal] = []
    if "ik" in sections:
        c_us, rtb_us = res.get("ik.c_twin.per_target_us"), res.get("ik.rtb_ik_lm.per_target_us")
        c_mean = res.get("ik.c_twin.mean_mm")
        speedup = rtb_us / c_us if c_us and rtb_us else None
        if speedup is not None:
            res.put("ik.c_twin.speedup_vs_rtb_x", speedup)
        goals.append(Goal("C twin per target faster than rtb ets.ik_LM (same run)", "ik.c_twin.speedup_vs_rtb_x",
                          speedup, 1.0, extra_ok=c_mean is not None and c_mean <= 0.02,
                          note=f"C twin mean {_mm(c_mean)} mm, needs <= 0.02"))
        goals.append(Goal("C twin mean error at firmware accuracy", "ik.c_twin.mean_mm", c_mean, 0.02, higher_is_better=False))
        c_same = res.get("ik.c_twin.same_bits_as_firmware")
        goals.append(Goal("C twin: same bits as pure-Python firmware", "ik.c_twin.same_bits_as_firmware",
                          None if c_same is None else float(bool(c_same)), 1.0,
                          note=f"{res.get('ik.c_twin.bits_checked_n')} targets compared" if c_same is not None else ""))
        fw_us, vec_us = res.get("ik.firmware_py.per_target_us"), res.get("ik.fixed_vec.per_target_us")
        vec_batch = res.get("ik.fixed_vec.batch_targets_per_s")
        same = res.get("ik.fixed_vec.same_bits_as_firmware")
        vec_speed = fw_us * vec_batch / 1e6 if fw_us and vec_batch else None
        if vec_speed is not None:
            res.put("ik.fixed_vec.speedup_vs_firmware_py_x", vec_speed)
        goals.append(Goal("vectorised integer engine: same bits as pure-Python firmware", "ik.fixed_vec.same_bits_as_firmware",
                          None if same is None else float(bool(same)), 1.0,
                          note=f"{res.get('ik.fixed_vec.bits_checked_n')} targets compared" if same is not None else ""))
        goals.append(Goal("vectorised integer engine >= 100x faster per target (batched)", "ik.fixed_vec.speedup_vs_firmware_py_x",
                          vec_speed, 100.0, extra_ok=bool(same),
                          note=f"firmware_py {_us(fw_us)} us vs fixed_vec batch; one-per-call {_us(vec_us)} us"))
        goals.append(Goal("vectorised integer engine throughput", "ik.fixed_vec.batch_targets_per_s", vec_batch, 500_000.0))
        goals.append(Goal("vectorised integer engine throughput (issue 18)", "ik.fixed_vec.batch_targets_per_s",
                          vec_batch, 1_000_000.0, extra_ok=bool(same)))
        goals.extend(_float_solver_goals(res, rtb_us))
        goals.append(Goal("float ANN numpy batch throughput", "ik.ann_numpy.batch_targets_per_s",
                          res.get("ik.ann_numpy.batch_targets_per_s"), 2_000_000.0,
                          note=f"at N = {res.get('ik.targets_n')}"))
    if "firmware" in sections:
        goals.append(Goal("firmware IK estimated Cortex-M4 cycles per solve (issue 4)", "firmware.solve_mean_cycles",
                          res.get("firmware.solve_mean_cycles"), 5_000.0, higher_is_better=False,
                          note=f"max {fmt_int(res.get('firmware.solve_max_cycles'))}"))
        goals.append(Goal("share of a 1 kHz tick at 100 MHz (one solve per tick)", "firmware.tick_share_pct",
                          res.get("firmware.tick_share_pct"), 100.0, higher_is_better=False))
    if "sim" in sections:
        for plant, floor in (("kinematic", 50.0), ("physics", 10.0)):
            k = f"sim.{plant}.realtime_x"
            goals.append(Goal(f"simulator, {plant} plant, 4 servos, 1 kHz, telemetry on: x real time", k,
                              res.get(k), floor, extra_ok=not res.get(f"sim.{plant}.exceptions_n"),
                              note=f"{_us(res.get(f'sim.{plant}.tick_us'))} us wall per tick" if res.get(k) else ""))
    if "dryrun" in sections:
        k = "dryrun.paper7.serial.realtime_x"
        goals.append(Goal("armctl dryrun paper7, kinematic plant, end to end: x real time (issue 18)", k,
                          res.get(k), DRYRUN_MIN_REALTIME_X,
                          extra_ok=res.get("dryrun.paper7.serial.reached_n") == res.get("dryrun.paper7.serial.waypoints_n"),
                          note=f"runner only {_x(res.get('dryrun.paper7.serial.run_realtime_x'))}"))
    if "train" in sections and (res.get("train.to_default_accuracy_s") or res.get("train.full.gave_up_after_s")):
        reached = res.get("train.to_default_accuracy_s")
        gave_up = res.get("train.full.gave_up_after_s")
        goals.append(Goal("training reaches the shipped model's validation mean error (issue 3: < 10 min)",
                          "train.to_default_accuracy_s", reached if reached else gave_up, TRAIN_BUDGET_S,
                          higher_is_better=False, extra_ok=reached is not None,
                          note=f"{_mm(res.get('train.default_model.val_mean_mm'))} mm"
                               + ("" if reached else f"; not reached, gave up after {gave_up:.0f} s")))
        goals.append(Goal("training reaches the shipped model's validation mean error (issue 18: <= 120 s)",
                          "train.to_default_accuracy_s", reached if reached else gave_up, TRAIN_FAST_BUDGET_S,
                          higher_is_better=False, extra_ok=reached is not None))
    res.goals.extend(goals)


def _float_solver_goals(res, rtb_us: float | None) -> list:
    """Issue 18: the float solvers as fast as the C++ reference, each on the bench targets."""
    from armctl.bench.common import Goal

    an_us = res.get("ik.analytic.per_target_us")
    an_vs_rtb = rtb_us / an_us if an_us and rtb_us else None
    if an_vs_rtb is not None:
        res.put("ik.analytic.speedup_vs_rtb_x", an_vs_rtb)
    ok = lambda key: (res.get(f"{key}.mean_mm") or 0.0) < 1e-6  # noqa: E731  (exact solvers stay exact)
    return [
        Goal("analytic per target faster than rtb ets.ik_LM (same run, issue 18)", "ik.analytic.speedup_vs_rtb_x",
             an_vs_rtb, 1.0, extra_ok=ok("ik.analytic"),
             note=f"analytic {_us(an_us)} us, rtb {_us(rtb_us)} us"),
        Goal("analytic batched throughput (issue 18)", "ik.analytic.batch_targets_per_s",
             res.get("ik.analytic.batch_targets_per_s"), 1_000_000.0, extra_ok=ok("ik.analytic")),
        Goal("dls per target (issue 18)", "ik.dls.per_target_us", res.get("ik.dls.per_target_us"),
             DLS_MAX_PER_TARGET_US, higher_is_better=False, extra_ok=ok("ik.dls")),
    ]


def _x(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}x"


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{v:.4f}"


def _us(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def fmt_int(v: float | None) -> str:
    return "-" if v is None else f"{v:,.0f}"


# -- output --------------------------------------------------------------------------------------


def md_markers(sections: list[str]) -> tuple[str, str]:
    """One marked block per section set: a full run and an `--only train` run keep their own."""
    tag = "bench" if list(sections) == list(SECTIONS) else f"bench[{','.join(sections)}]"
    return (f"<!-- {tag}:begin (generated by `armctl bench --markdown`; edits here are replaced) -->",
            f"<!-- {tag}:end -->")


def write_markdown(path: Path, body: str, sections: list[str]) -> None:
    """Replace the text between this run's markers (or append a marked block)."""
    begin, end = md_markers(sections)
    old = path.read_text() if path.exists() else ""
    block = f"{begin}\n{body}\n{end}"
    if begin in old and end in old:
        head, _, rest = old.partition(begin)
        _, _, tail = rest.partition(end)
        text = head + block + tail
    else:
        text = (old.rstrip() + "\n\n" if old else "") + block + "\n"
    path.write_text(text)


def render_markdown(res, out: dict) -> str:
    from armctl.bench.common import fmt_stat, render_goals, render_markdown_table

    m, c = out["machine"], out["config"]
    parts = [
        f"Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} with "
        f"`armctl bench{' --quick' if c['quick'] else ''} --n {c['n']} --repeats {c['repeats']}"
        f"{' --only ' + ','.join(c['sections']) if c['sections'] != list(SECTIONS) else ''}` "
        f"(wall {out['wall_s']} s). Each figure: median [min..max] over {c['repeats']} repeats.",
        "",
        "Machine: " + ", ".join(f"{k} {v}" for k, v in m.items()),
    ]
    for title, header, rows in res.tables:
        parts += ["", f"**{title}**", "", render_markdown_table(header, rows)]
    other = [k for k in res.figures if not k.startswith(("ik.", "bench."))]
    derived = [k for k in res.figures if k.startswith("ik.") and k.endswith(("_x", "same_bits_as_firmware"))]
    rows = [[f"`{k}`", fmt_stat(res, k)] for k in [*derived, *other]]
    if rows:
        parts += ["", "**Other figures**", "", render_markdown_table(["figure", "value [min..max]"], rows)]
    header, rows = render_goals(res.goals)
    if rows:
        parts += ["", "**Goals** (each names its issue where it is not issue 9)", "", render_markdown_table(header, rows)]
    if res.skipped:
        parts += ["", "**Skipped**", ""] + [f"- `{k}`: {v}" for k, v in res.skipped.items()]
    if res.errors:
        parts += ["", "**Errors**", ""] + [f"- `{k}`: {v}" for k, v in res.errors.items()]
    return "\n".join(parts)


def render_report(res, out: dict) -> str:
    from armctl.bench.common import fmt_stat, render_goals, render_table

    parts = []
    m = out["machine"]
    parts.append(
        f"armctl bench on {m.get('cpu')} ({m.get('cores')} cores), Python {m.get('python')}, numpy {m.get('numpy')}, "
        f"load {m.get('loadavg_1min_before')} -> {m.get('loadavg_1min_after')}; "
        f"N = {out['config']['n']}, R = {out['config']['repeats']}, spread = min..max over repeats"
    )
    for title, header, rows in res.tables:
        parts.append(render_table(title, header, rows))
    derived = [k for k in res.figures if k.startswith("ik.") and k.endswith(("_x", "same_bits_as_firmware"))]
    other = derived + [k for k in res.figures if not k.startswith(("ik.", "bench."))]
    if other:
        rows = [[k, fmt_stat(res, k)] for k in other]
        parts.append(render_table("Other figures", ["figure", "value [min..max]"], rows))
    header, rows = render_goals(res.goals)
    if rows:
        parts.append(render_table("Goals (each names its issue where it is not issue 9)", header, rows))
    if res.skipped:
        parts.append("Skipped:\n" + "\n".join(f"  {k}: {v}" for k, v in res.skipped.items()))
    if res.errors:
        parts.append("ERRORS:\n" + "\n".join(f"  {k}: {v}" for k, v in res.errors.items()))
    parts.append(f"wall time {out['wall_s']} s")
    return "\n\n".join(parts)
