"""Simulated clock, PWM timer, ADC, GPIO, watchdog, hash peripheral and core clock."""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Callable

from firmware_sim.board import BOARD
from firmware_sim.hal.interfaces import Adc, Clock, Cpu, Crypto, Gpio, Pwm, Watchdog


class SimClock(Clock):
    """One simulated time base (us since power-up of the simulation); the MCU's millis count
    from its last reset."""

    def __init__(self) -> None:
        self.now_us = 0
        self.boot_us = 0

    def millis(self) -> int:
        return (self.now_us - self.boot_us) // 1000

    def micros(self) -> int:
        return self.now_us - self.boot_us


class SimPwm(Pwm):
    """Preloaded compare registers latched at each frame start (every ``frame_us``).

    `outputs_us` is what appears on the pins during the current frame (0 = no pulse: output
    disabled or channel never written). `frames` counts frames with outputs enabled."""

    def __init__(self, channels: int = BOARD.pwm_channels, frame_us: int = BOARD.pwm_frame_us) -> None:
        self.channels = channels
        self.frame_us = frame_us
        self.compare_us = [0] * channels
        self.outputs_us = (0,) * channels
        self.enabled = False
        self._update_flag = False
        self.frames = 0
        self.max_pulse_us = 0
        self.min_pulse_us = 1 << 30

    def set_pulse_us(self, channel: int, pulse_us: int) -> None:
        # 1 us timer resolution, 16-bit compare register
        self.compare_us[channel] = max(0, min(0xFFFF, int(pulse_us)))

    def enable_outputs(self, enabled: bool) -> None:
        self.enabled = bool(enabled)

    @property
    def frame_pending(self) -> bool:
        """A frame started that the MCU has not yet seen (``frame_started`` not called)."""
        return self._update_flag

    def frame_started(self) -> bool:
        flag = self._update_flag
        self._update_flag = False
        return flag

    def latch(self) -> tuple[int, ...]:
        """Start a frame (called by the world at each frame boundary)."""
        self._update_flag = True
        if self.enabled:
            out = tuple(self.compare_us)
            self.frames += 1
            for p in out:
                if p:
                    if p > self.max_pulse_us:
                        self.max_pulse_us = p
                    if p < self.min_pulse_us:
                        self.min_pulse_us = p
        else:
            out = (0,) * self.channels
        self.outputs_us = out
        return out

    def reset(self) -> None:
        self.compare_us = [0] * self.channels
        self.enabled = False
        self.outputs_us = (0,) * self.channels
        self._update_flag = False


class SimAdc(Adc):
    """ADC sampling a source (the plant's potentiometers) at read time, saturating at 0 and
    at its full scale as a converter does."""

    def __init__(self, sample: Callable[[int], int], full_scale: int = BOARD.adc_full_scale) -> None:
        self._sample = sample
        self.full_scale = full_scale
        self.conversions = 0

    def connect(self, sample: Callable[[int], int]) -> None:
        """Wire another source to the inputs (a different plant, before the board runs)."""
        self._sample = sample

    def read(self, channel: int) -> int:
        self.conversions += 1
        v = self._sample(channel)
        top = self.full_scale
        return 0 if v < 0 else (top if v > top else v)


class SimGpio(Gpio):
    def __init__(self, *, node_id: int = 1, dry_run: bool = False) -> None:
        self.estop_pressed = False  # the e-stop input (active: pressed)
        self.dry_run_jumper = dry_run
        self.node_straps = node_id

    def estop_active(self) -> bool:
        return self.estop_pressed

    def dry_run_strap(self) -> bool:
        return self.dry_run_jumper

    def node_id_straps(self) -> int:
        return self.node_straps


class SimWatchdog(Watchdog):
    """Counts simulated time since the last kick; the board resets the MCU when it expires."""

    def __init__(self, clock: SimClock) -> None:
        self._clock = clock
        self.timeout_us = 0  # 0: not started (a real IWDG cannot be stopped once started)
        self._last_kick_us = 0
        self.last_reset_was_watchdog = False
        self.resets = 0

    def start(self, timeout_ms: int) -> None:
        self.timeout_us = timeout_ms * 1000
        self._last_kick_us = self._clock.now_us

    def kick(self) -> None:
        self._last_kick_us = self._clock.now_us

    def reset_was_watchdog(self) -> bool:
        return self.last_reset_was_watchdog

    def expired(self) -> bool:
        return bool(self.timeout_us) and self._clock.now_us - self._last_kick_us > self.timeout_us

    def on_reset(self, by_watchdog: bool) -> None:
        self.last_reset_was_watchdog = by_watchdog
        if by_watchdog:
            self.resets += 1
        self.timeout_us = 0


class SimCrypto(Crypto):
    """The HASH peripheral; hashlib stands in for the silicon."""

    def __init__(self) -> None:
        self.operations = 0

    def hmac_sha256(self, key: bytes, data: bytes) -> bytes:
        self.operations += 1
        return hmac.new(bytes(key), bytes(data), hashlib.sha256).digest()


class SimCpu(Cpu):
    """Core clock of the modelled MCU (the board's ``cpu_hz``) and the fault knob of a hung
    main loop."""

    def __init__(self, hz: int = BOARD.cpu_hz) -> None:
        self.hz = hz
        self.hang_us = 0  # while > 0 the main loop makes no progress (stuck in an ISR, say)

    def hang_ms(self, ms: int) -> None:
        """Hang the main loop for `ms` of simulated time (the watchdog sees no kicks)."""
        self.hang_us += ms * 1000
