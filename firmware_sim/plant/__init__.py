"""The world the firmware drives: virtual servos and the arm (floats and pymunk are fine here)."""

from firmware_sim.plant.presets import ServoPreset, load_preset, preset_names

__all__ = ["ServoPreset", "load_preset", "preset_names"]
