"""Determinism guard for refactors: `armctl dryrun --json` of every shipped mission over every
transport gives the report recorded in tests/golden/dryrun/ (recorded at commit e1e24c9,
before the issue-17 redesign, shipped paper4dof image). Only the URL (pty path, TCP port) and
the wall time may differ between runs, and a float in its last bits: numpy's SIMD sums (the
error budget's means) round differently on CPUs with other vector units, so floats compare to
1e-12 relative (a behaviour change moves them by far more); everything else compares exactly.
A change that alters the firmware's behaviour on
purpose re-records the goldens: `python tests/test_golden_dryrun.py --record`."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden" / "dryrun"
MISSIONS = ("paper7", "pick_place", "line_circle")
TRANSPORTS = ("serial", "pty", "tcp", "can", "slcan")
VOLATILE = ("url", "wall_time_s")
FLOAT_REL_TOL = 1e-12  # last-bit differences between CPUs' SIMD summation orders


def armctl_json(argv: list[str]) -> dict:
    """Run the installed `armctl` as a user would (survives package moves) and parse --json."""
    exe = Path(sys.executable).with_name("armctl")
    proc = subprocess.run([str(exe), *argv], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def run_report(mission: str, transport: str) -> dict:
    report = armctl_json(["dryrun", mission, "--transport", transport, "--json"])
    for key in VOLATILE:
        report.pop(key, None)
    return json.loads(json.dumps(report, sort_keys=True))


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("mission", MISSIONS)
def test_dryrun_report_matches_the_recorded_one(mission: str, transport: str) -> None:
    want = json.loads((GOLDEN / f"{mission}_{transport}.json").read_text())
    got = run_report(mission, transport)
    assert differences(got, want) == []


def differences(got: object, want: object, path: str = "") -> list[str]:
    """Where two JSON values differ: floats within FLOAT_REL_TOL, everything else exactly."""
    if isinstance(got, dict) and isinstance(want, dict):
        out = [f"{path}.{k}: only in {'got' if k in got else 'want'}" for k in sorted(set(got) ^ set(want))]
        for k in sorted(set(got) & set(want)):
            out += differences(got[k], want[k], f"{path}.{k}")
        return out
    if isinstance(got, list) and isinstance(want, list):
        if len(got) != len(want):
            return [f"{path}: {len(got)} items, {len(want)} recorded"]
        return [d for i, (g, w) in enumerate(zip(got, want, strict=True)) for d in differences(g, w, f"{path}[{i}]")]
    if type(got) is float and type(want) is float:
        close = math.isclose(got, want, rel_tol=FLOAT_REL_TOL, abs_tol=FLOAT_REL_TOL)
        return [] if close else [f"{path}: {got!r} != {want!r}"]
    return [] if (type(got) is type(want) and got == want) else [f"{path}: {got!r} != {want!r}"]


def test_differences_tolerate_only_last_bits_of_floats() -> None:
    want = {"a": [1, 0.1 + 0.2], "b": "x", "c": True}
    assert differences({"a": [1, 0.30000000000000004 * (1 + 1e-15)], "b": "x", "c": True}, want) == []
    assert differences({"a": [1, 0.3001], "b": "x", "c": True}, want) == [".a[1]: 0.3001 != 0.30000000000000004"]
    assert differences({"a": [1.0, 0.1 + 0.2], "b": "x", "c": 1}, want) == [".a[0]: 1.0 != 1", ".c: 1 != True"]
    assert differences({"a": [1], "b": "x"}, want) == [".c: only in want", ".a: 1 items, 2 recorded"]


if __name__ == "__main__" and "--record" in sys.argv:
    for m in MISSIONS:
        for t in TRANSPORTS:
            (GOLDEN / f"{m}_{t}.json").write_text(json.dumps(run_report(m, t), indent=1, sort_keys=True))
