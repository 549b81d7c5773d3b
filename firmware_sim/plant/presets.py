"""Servo presets (`presets/*.toml`): vendor figures with their source noted."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources


class PresetError(ValueError):
    """Unknown or malformed servo preset."""


@dataclass(frozen=True)
class ServoPreset:
    name: str
    source: str
    deadband_us: float
    speed_s_per_60deg: float
    time_constant_ms: float
    adc_noise_counts: float
    stall_torque_nm: float
    rotor_inertia_kgm2: float
    mass_kg: float = 0.055
    full_torque_error_deg: float = 2.0

    @property
    def speed_deg_s(self) -> float:
        return 60.0 / self.speed_s_per_60deg


_FIELDS = ("deadband_us", "speed_s_per_60deg", "time_constant_ms", "adc_noise_counts",
           "stall_torque_nm", "rotor_inertia_kgm2", "mass_kg", "full_torque_error_deg")


def preset_names() -> list[str]:
    files = resources.files("firmware_sim.plant") / "presets"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_preset(name: str) -> ServoPreset:
    key = name.lower()
    if key not in preset_names():
        raise PresetError(f"unknown servo preset {name!r}; choose one of {', '.join(preset_names())}")
    path = resources.files("firmware_sim.plant") / "presets" / f"{key}.toml"
    data = tomllib.loads(path.read_text())
    try:
        values = {f: float(data[f]) for f in _FIELDS}
        preset = ServoPreset(name=str(data["name"]), source=str(data["source"]), **values)
    except (KeyError, TypeError, ValueError) as exc:
        raise PresetError(f"servo preset {key}.toml: missing or bad field ({exc})") from exc
    if preset.speed_s_per_60deg <= 0 or preset.time_constant_ms <= 0 or preset.deadband_us < 0:
        raise PresetError(f"servo preset {key}.toml: speed and time constant must be > 0")
    return preset
