"""Dry-run speed: simulated seconds of a whole shipped mission per wall second.

    armctl bench --only dryrun

Each run is one in-process ``armctl.dryrun.run.dryrun(...)`` call (what ``armctl dryrun``
does after parsing its options): open the link (boot the simulated MCU from its image), fly
the mission, close. Two figures per mission and transport:

- ``realtime_x``: the report's simulated time over the wall time of the whole call, link set-up
  and tear-down included (issue 18's "end to end");
- ``run_realtime_x``: the same over the mission runner's own wall time, which is what the
  dry-run report prints (``time: ... simulated, ... wall``).

Interpreter start-up and imports are not counted (they do not grow with the mission); one warm-up
call per mission comes first so the first run's imports and code-page faults are not counted either.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

DEFAULT_CASES = (("paper7", "serial"), ("line_circle", "serial"), ("paper7", "can"))
QUICK_CASES = (("paper7", "serial"),)


@dataclass(frozen=True)
class DryRunTiming:
    mission: str
    transport: str
    sim_s: float
    wall_s: float  # the whole dryrun() call
    run_wall_s: float  # the mission runner only (the report's wall time)
    reached: int
    waypoints: int

    @property
    def realtime_x(self) -> float:
        return self.sim_s / self.wall_s

    @property
    def run_realtime_x(self) -> float:
        return self.sim_s / self.run_wall_s


def time_dryrun(mission_name: str, transport: str = "serial", arm: str = "paper4dof") -> DryRunTiming:
    """One dry run of a shipped mission with the kinematic plant and ideal servos."""
    from armctl.dryrun.model import REACHED
    from armctl.dryrun.run import dryrun
    from hostlink.mission import load_mission

    mission = load_mission(mission_name)
    t0 = time.perf_counter()
    report = dryrun(mission, transport=transport, arm=arm, plant="kinematic", servo="ideal")
    wall = time.perf_counter() - t0
    reached = sum(w.status in REACHED for w in report.waypoints)
    return DryRunTiming(mission_name, transport, report.sim_time_s, wall, report.wall_time_s,
                        reached, len(report.waypoints))


def run_dryrun_bench(quick: bool, repeats: int, arm: str = "paper4dof") -> list[list[DryRunTiming]]:
    """Per case, ``repeats`` timed runs after one untimed warm-up."""
    cases = QUICK_CASES if quick else DEFAULT_CASES
    out = []
    for mission, transport in cases:
        time_dryrun(mission, transport, arm)
        out.append([time_dryrun(mission, transport, arm) for _ in range(max(1, repeats))])
    return out
