"""Kinematic servo plant: each servo follows its pulse (one per PWM frame) with a dead band,
a speed limit and a first-order response, integrated in closed form (so it is exact at any
step and costs nothing between PWM frames); its potentiometer feeds the board's ADC with
Gaussian noise.

A servo's state is its horn position expressed in pulse units (us): the pulse that would
command it there. It drives towards the commanded pulse at
    d pos / dt = clamp((target - pos) / tau, -vmax, +vmax)
and stops once |target - pos| <= dead band / 2, so it comes to rest half a dead band short
of the target on the side it approached from, as a real hobby servo does. No pulse: the
motor is off and the gear train holds the horn where it is.
"""

from __future__ import annotations

import math

from firmware_sim.board import BOARD, BoardSpec
from firmware_sim.plant.feedback import PotFeedback
from firmware_sim.plant.geometry import (
    SERVO_MAX_US,
    SERVO_MIN_US,
    SERVO_TRAVEL_DEG,
    SERVO_TRAVEL_US,
    ArmGeometry,
)
from firmware_sim.plant.presets import ServoPreset

US_PER_DEG = SERVO_TRAVEL_US / SERVO_TRAVEL_DEG


class KinematicServo:
    __slots__ = ("pos_us", "target_us", "vmax_us_s", "tau_s", "half_db_us", "stalled", "t_us")

    def __init__(self, preset: ServoPreset, pos_us: float) -> None:
        self.pos_us = pos_us
        self.target_us = 0.0  # 0: no pulse
        self.vmax_us_s = preset.speed_deg_s * US_PER_DEG
        self.tau_s = preset.time_constant_ms * 1e-3
        self.half_db_us = preset.deadband_us * 0.5
        self.stalled = False  # blocked horn or a dead motor: it does not move
        self.t_us = 0

    def advance(self, now_us: int) -> bool:
        """Move to ``now_us``; False when the servo is at rest (no pulse, stalled, or inside
        its dead band): it then stays put, whatever the time, until its pulse or stall
        changes (both advance it first, so its clock is current when it moves again)."""
        dt = (now_us - self.t_us) * 1e-6
        self.t_us = now_us
        target = self.target_us
        if not target or self.stalled:
            return False
        if dt <= 0.0:
            return True
        e = target - self.pos_us
        ae = e if e >= 0.0 else -e
        hdb = self.half_db_us
        if ae <= hdb or ae < 1e-9:
            return False
        sign = 1.0 if e > 0.0 else -1.0
        vmax = self.vmax_us_s
        tau = self.tau_s
        sat = vmax * tau  # beyond this error the speed limit binds
        if ae > sat:
            t_lin = (ae - sat) / vmax
            if dt <= t_lin:
                self.pos_us += sign * vmax * dt
                return True
            dt -= t_lin
            ae = sat
        if hdb > 0.0:
            t_stop = tau * math.log(ae / hdb) if ae > hdb else 0.0
            ae = hdb if dt >= t_stop else ae * math.exp(-dt / tau)
        else:
            ae = ae * math.exp(-dt / tau)
        pos = target - sign * ae
        self.pos_us = SERVO_MIN_US if pos < SERVO_MIN_US else (SERVO_MAX_US if pos > SERVO_MAX_US else pos)
        return True


class KinematicPlant:
    """Four kinematic servos on the arm; lazily advanced to the time of each observation."""

    kind = "kinematic"

    def __init__(self, geometry: ArmGeometry, preset: ServoPreset, *, seed: int = 0,
                 start_rad: tuple[float, ...] | None = None, board: BoardSpec = BOARD) -> None:
        self.geometry = geometry
        self.preset = preset
        start = start_rad if start_rad is not None else geometry.home_rad
        self.servos = [KinematicServo(preset, geometry.us_from_joint_rad(j, start[j]))
                       for j in range(geometry.dof)]
        self.pulses_us: tuple[int, ...] = (0,) * geometry.dof
        self.feedback = PotFeedback(board, preset.adc_noise_counts, seed)
        self.now_us = 0
        self._moving = False  # any servo not at rest (see KinematicServo.advance)
        # the last (horn positions, joint angles, tip): a plant at rest is measured again and
        # again (settling, dwells); keyed on the positions, so a horn moved from outside counts
        self._measured: tuple[tuple[float, ...], tuple[float, ...], tuple[float, float, float] | None] = ((), (), None)

    # --- board side ----------------------------------------------------------------------
    def set_pulses(self, now_us: int, pulses_us: tuple[int, ...]) -> None:
        """A PWM frame starts: advance to now, then take the new pulses (0 = no pulse)."""
        self.now_us = now_us
        for s, p in zip(self.servos, pulses_us, strict=True):
            s.advance(now_us)
            s.target_us = float(p)
        self.pulses_us = pulses_us
        self._moving = True

    def adc_counts(self, channel: int, now_us: int) -> int:
        s = self.servos[channel]
        s.advance(now_us)
        return self.feedback.counts(s.pos_us)

    def advance(self, now_us: int) -> None:
        self.now_us = now_us
        if self._moving:  # servos at rest cost nothing between frames
            moving = False
            for s in self.servos:
                if s.advance(now_us):
                    moving = True
            self._moving = moving

    # --- fault knobs ---------------------------------------------------------------------
    def stall(self, joint: int, stalled: bool = True) -> None:
        """Block joint `joint` where it is (a jammed horn or a burnt motor)."""
        self.servos[joint].advance(self.now_us)
        self.servos[joint].stalled = stalled
        self._moving = True

    # --- measurement ---------------------------------------------------------------------
    @property
    def joint_rad(self) -> tuple[float, ...]:
        positions = tuple([s.pos_us for s in self.servos])
        if positions != self._measured[0]:
            g = self.geometry
            joints = tuple([g.joint_rad_from_us(j, pos) for j, pos in enumerate(positions)])
            self._measured = (positions, joints, None)
        return self._measured[1]

    def tip_m(self) -> tuple[float, float, float]:
        joints = self.joint_rad
        tip = self._measured[2]
        if tip is None:
            tip = self.geometry.fk_m(joints)
            self._measured = (self._measured[0], joints, tip)
        return tip
