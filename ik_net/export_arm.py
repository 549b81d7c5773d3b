"""Export an arm's geometry, limits and servo calibration as firmware integer constants.

Writes ``firmware_sim/generated/arm_<name>.py``: plain integer constants (um, mdeg, us) that
the firmware uses as its factory-default configuration, plus the arm hash the firmware checks
its IK tables against. Regenerate with ``python -m ik_net.export_arm [ARM ...]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ik_net.arm import Arm, load_arm, shipped_arms

GENERATED_DIR = Path(__file__).resolve().parent.parent / "firmware_sim" / "generated"


def module_name(arm_name: str) -> str:
    return "arm_" + arm_name.replace("-", "_")


def _mdeg(rad: float) -> int:
    return int(round(float(np.rad2deg(rad)) * 1000.0))


def _um(m: float) -> int:
    return int(round(m * 1e6))


def arm_constants(arm: Arm) -> dict[str, object]:
    joints = arm.joints
    return {
        "ARM_NAME": arm.name,
        "ARM_HASH": arm.hash,
        "DOF": arm.dof,
        "THETA_OFFSET_MDEG": tuple(_mdeg(j.theta_offset_rad) for j in joints),
        "LINK_D_UM": tuple(_um(j.d_m) for j in joints),
        "LINK_A_UM": tuple(_um(j.a_m) for j in joints),
        "ALPHA_MDEG": tuple(_mdeg(j.alpha_rad) for j in joints),
        "LOWER_MDEG": tuple(_mdeg(j.lower_rad) for j in joints),
        "UPPER_MDEG": tuple(_mdeg(j.upper_rad) for j in joints),
        "HOME_MDEG": tuple(_mdeg(j.home_rad) for j in joints),
        "MAX_SPEED_MDEG_S": tuple(_mdeg(j.max_speed_rad_s) for j in joints),
        "MAX_ACCEL_MDEG_S2": tuple(_mdeg(j.max_accel_rad_s2) for j in joints),
        "PULSE_AT_LOWER_US": tuple(j.servo.pulse_at_lower_us for j in joints),
        "PULSE_AT_UPPER_US": tuple(j.servo.pulse_at_upper_us for j in joints),
    }


def render_arm_module(arm: Arm) -> str:
    lines = [
        f'"""GENERATED from ik_net/arms/{arm.name}.toml by ik_net/export_arm.py. DO NOT EDIT.',
        "",
        f"Arm {arm.name!r}: factory-default firmware configuration as integers.",
        "Units: um (lengths), mdeg (angles), mdeg/s, mdeg/s^2, us (servo pulses).",
        '"""',
        "",
    ]
    for key, value in arm_constants(arm).items():
        lines.append(f"{key} = {value!r}")
    return "\n".join(lines) + "\n"


def write_arm_module(arm: Arm, out_dir: Path = GENERATED_DIR) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{module_name(arm.name)}.py"
    path.write_text(render_arm_module(arm))
    return path


def main(argv: list[str]) -> int:
    for name in argv or shipped_arms():
        print(write_arm_module(load_arm(name)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
