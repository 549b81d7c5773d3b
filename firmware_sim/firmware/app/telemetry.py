"""Periodic output and cycle accounting: TELEMETRY frames at ``telemetry_hz``, the CAN
heartbeat, and the cycle cost model of one tick (worst tick since the last telemetry frame,
overruns of the budget). Cycle costs are estimates for the board's Cortex-M4.
"""

from dataclasses import dataclass

from firmware_sim.board import BOARD
from firmware_sim.firmware.link import codec
from firmware_sim.generated import protocol_defs as P

CAN_HEARTBEAT_MS = 100
NEVER_MS = 1 << 62  # a deadline that never comes (telemetry off)

# Cycle cost model (Cortex-M4 estimates), for cycles_per_tick and overruns.
CYCLES_TICK = 1_200
CYCLES_FRAME_RX = 3_000
CYCLES_SERVO_TASK = 6_000
CYCLES_TELEMETRY = 9_000


class CycleMeter:
    """Cycles of the tick under way, the worst since the last telemetry frame, the budget."""

    def __init__(self) -> None:
        self.budget_cycles = BOARD.cycles_per_tick
        self.extra_cycles = 0  # charged by the work of this tick (IK, FK, snapping)
        self.cycles_max = 0
        self.idle_fits = CYCLES_TICK <= self.budget_cycles  # an idle tick never overruns

    def idle_ticks(self) -> None:
        """Close idle ticks (nothing but CYCLES_TICK each) in one step, as start_tick and
        end_tick(CYCLES_TICK) would for each; only when ``idle_fits``."""
        self.extra_cycles = 0
        if CYCLES_TICK > self.cycles_max:
            self.cycles_max = CYCLES_TICK

    def start_tick(self) -> None:
        self.extra_cycles = 0

    def charge(self, cycles: int) -> None:
        self.extra_cycles += cycles

    def end_tick(self, base_cycles: int) -> bool:
        """Close the tick; True when it went over the budget."""
        cycles = base_cycles + self.extra_cycles
        if cycles > self.cycles_max:
            self.cycles_max = cycles
        return cycles > self.budget_cycles

    def take_max(self) -> int:
        """The worst tick since the previous call (a telemetry frame), then reset."""
        worst = self.cycles_max
        self.cycles_max = 0
        return worst


@dataclass(frozen=True)
class Snapshot:
    """What a TELEMETRY frame reports, gathered by the firmware."""

    now_ms: int
    state: int
    dry_run: int
    fault_flags: int
    cmd_mdeg: list[int]
    meas_mdeg: list[int]
    pulses_us: list[int]
    tip_um: tuple[int, int, int]
    tick_overruns: int
    link_errors: int
    uart_overrun_bytes: int
    can_overrun_frames: int
    tx_dropped_frames: int


class Telemetry:
    """When TELEMETRY and the CAN heartbeat are due, and their frames."""

    def __init__(self, now_ms: int) -> None:
        self.period_ms = 0
        self.next_ms = NEVER_MS
        self.next_heartbeat_ms = now_ms + CAN_HEARTBEAT_MS
        self.seq = 0
        self.heartbeat_seq = 0
        self.sent = 0  # TELEMETRY frames sent, counted per link

    def set_rate(self, hz: int, now_ms: int) -> None:
        if hz > 0:
            self.period_ms = max(1, 1000 // hz)
            self.next_ms = now_ms + self.period_ms
        else:
            self.period_ms = 0
            self.next_ms = NEVER_MS

    def schedule_next(self, now_ms: int) -> None:
        """A TELEMETRY frame goes out now (``now_ms >= next_ms``): set the next deadline,
        skipping any that were missed."""
        self.next_ms += self.period_ms
        if self.next_ms <= now_ms:
            self.next_ms = now_ms + self.period_ms

    def frame(self, s: Snapshot, cycles_per_tick: int) -> bytes:
        c, m, p = s.cmd_mdeg, s.meas_mdeg, s.pulses_us
        x, y, z = s.tip_um
        return codec.pack(P.MSG_TELEMETRY, P.Telemetry(
            tick_ms=s.now_ms & 0xFFFFFFFF, state=s.state, dry_run=s.dry_run, fault_flags=s.fault_flags & 0xFFFF,
            cmd1_mdeg=c[0], cmd2_mdeg=c[1], cmd3_mdeg=c[2], cmd4_mdeg=c[3],
            meas1_mdeg=m[0], meas2_mdeg=m[1], meas3_mdeg=m[2], meas4_mdeg=m[3],
            pulse1_us=p[0], pulse2_us=p[1], pulse3_us=p[2], pulse4_us=p[3],
            x_um=x, y_um=y, z_um=z, tick_overruns=min(s.tick_overruns, 0xFFFF),
            cycles_per_tick=cycles_per_tick, link_errors=min(s.link_errors, 0xFFFF),
            uart_overrun_bytes=s.uart_overrun_bytes & 0xFFFFFFFF,
            can_overrun_frames=s.can_overrun_frames & 0xFFFFFFFF,
            tx_dropped_frames=s.tx_dropped_frames & 0xFFFFFFFF))

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFF
        return self.seq

    def heartbeat(self, state: int, fault_flags: int, now_ms: int) -> tuple[int, bytes]:
        """(seq, payload) of the CAN heartbeat due now (``now_ms >= next_heartbeat_ms``)."""
        self.next_heartbeat_ms = now_ms + CAN_HEARTBEAT_MS
        self.heartbeat_seq = (self.heartbeat_seq + 1) & 0xFF
        return self.heartbeat_seq, codec.pack(P.MSG_HEARTBEAT, P.Heartbeat(
            state=state, fault_flags=fault_flags & 0xFFFF, uptime_ms=now_ms & 0xFFFFFFFF))
