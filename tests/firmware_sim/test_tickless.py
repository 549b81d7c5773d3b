"""Tickless idle (World.tickless): stepping over the milliseconds where every MCU only idles
leaves exactly the state that ticking each of them does — firmware RAM, HAL peripherals,
bus, plants, the bytes out — through motion, telemetry, CAN traffic, the host-lost timeout,
the e-stop, a hung main loop and a power cut."""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any

from firmware_sim.generated import protocol_defs as P
from firmware_sim.world import STEP_US, World
from hostlink.protocol.can_mapping import encode_can
from hostlink.protocol.framing import encode_serial
from hostlink.protocol.packet import Packet


def _frame(name: str, seq: int, node: int = 1, **fields: Any) -> bytes:
    return encode_serial(Packet(name, seq, node, fields))


#: what never changes after boot (the arm, its tables, the dispatch table), and the tickless
#: switch and counter themselves
CONSTANT = ("arm", "arm_module", "ik", "ik_solver", "handlers", "geometry", "preset", "tickless", "skipped_ms")


def _state(obj: Any, seen: dict[int, str] | None = None, path: str = "") -> Any:
    """Everything an object holds, as plain values (shared objects by first path), so two
    worlds compare field by field; functions and bound methods are wiring, not state."""
    seen = {} if seen is None else seen
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        return obj
    if isinstance(obj, bytearray):
        return bytes(obj)
    if callable(obj) and not hasattr(obj, "__dict__") or type(obj).__name__ in ("function", "method", "module"):
        return "<code>"
    if id(obj) in seen:
        return f"<same as {seen[id(obj)]}>"
    seen[id(obj)] = path
    if isinstance(obj, random.Random):
        return obj.getstate()
    if isinstance(obj, (list, tuple)):
        return [_state(v, seen, f"{path}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, dict):
        return {repr(k): _state(v, seen, f"{path}[{k!r}]") for k, v in obj.items()}
    fields = dict(getattr(obj, "__dict__", {}))
    for cls in type(obj).__mro__:
        for name in getattr(cls, "__slots__", ()):
            if hasattr(obj, name):
                fields[name] = getattr(obj, name)
    if not fields and hasattr(obj, "value"):  # an Enum member
        return repr(obj)
    return {type(obj).__name__: {k: _state(v, seen, f"{path}.{k}") for k, v in sorted(fields.items())
                                 if k not in CONSTANT}}


def _scenario(tickless: bool) -> tuple[list[bytes], list[Any], int, list[tuple[int, int]]]:
    """One script on a two-board world: (bytes and CAN frames out, and the whole world's
    state, after each run_ms call; milliseconds the world skipped; board 1's (state, fault
    flags) after each step of the script)."""
    world = World(seed=5, tickless=tickless)
    a = world.add_board(node_id=1, servo="SG90", telemetry_hz=20)
    b = world.add_board(node_id=2, seed=9, uart=False)
    out: list[bytes] = []
    states: list[Any] = []

    chunks = random.Random(11)

    def run(ms: int, per_ms: bool = False) -> None:
        """``ms`` in calls of random length (1 ms each with ``per_ms``), the state after each."""
        while ms > 0:
            n = 1 if per_ms else min(ms, chunks.randint(1, 60))
            world.run_ms(n)
            ms -= n
            out.append(a.uart.host_read() + b"".join(bytes([arb >> 8, arb & 0xFF]) + data
                                                     for arb, data in world.can_bus.host_recv()))
            states.append(_state(world))

    steps: list[Callable[[], None]] = [
        lambda: run(3),
        lambda: a.uart.host_write(_frame("ARM", 1)),
        lambda: run(40),
        lambda: [world.can_bus.host_send(arb, d) for arb, d in encode_can(Packet("ARM", 2, 2, {}))],
        lambda: run(30, per_ms=True),
        lambda: a.uart.host_write(_frame("MOVE_JOINTS", 3, j1_mdeg=60000, j2_mdeg=40000, j3_mdeg=20000,
                                         j4_mdeg=70000, duration_ms=0, speed_pct=80, flags=0)),
        lambda: run(333),
        lambda: a.uart.host_write(_frame("GET_STATUS", 4)),
        lambda: run(25, per_ms=True),
        lambda: run(2500),  # armed with no host heartbeat: the host-lost deadline fires
        lambda: a.press_estop(True),
        lambda: run(57),
        lambda: a.press_estop(False),
        lambda: a.uart.host_write(_frame("RESET_FAULT", 5)),
        lambda: run(90),
        lambda: a.cpu.hang_ms(30),
        lambda: run(120),
        lambda: b.power_cut(),
        lambda: run(111),
        lambda: b.power_on(),
        lambda: run(401),
    ]
    seen = []
    for step in steps:
        step()
        seen.append((a.firmware.state, a.firmware.fault_flags))
    return out, states, world.skipped_ms, seen


def test_tickless_leaves_the_state_ticking_each_millisecond_leaves():
    out_ticked, state_ticked, skipped_ticked, seen_ticked = _scenario(tickless=False)
    out_tickless, state_tickless, skipped, seen = _scenario(tickless=True)
    assert skipped_ticked == 0 and skipped > 3000  # most of the 3.7 s was idle
    assert sum(len(o) for o in out_ticked) > 2000  # telemetry, replies, CAN heartbeats
    assert out_tickless == out_ticked
    assert seen == seen_ticked and state_tickless == state_ticked


def test_the_scenario_reaches_what_it_means_to_cover():
    _out, states, _skipped, seen = _scenario(tickless=True)
    world_state = states[-1]
    states = [state for state, _flags in seen]
    assert P.STATE_MOVING in states and P.STATE_ESTOP in states
    after_the_long_wait = seen[9]
    assert after_the_long_wait == (P.STATE_HOLD, after_the_long_wait[1])
    assert after_the_long_wait[1] & (1 << P.FAULT_BIT_HOST_LOST)  # the deadline fired while idle
    board_1 = world_state["World"]["boards"][0]["Board"]
    assert board_1["firmware"]["Firmware"]["missed_ticks"] == 30  # the hang
    assert world_state["World"]["boards"][1]["Board"]["power_losses"] == 1


def test_quiet_ms_stops_at_the_next_frame_and_run_ms_with_plant_every_ms_equals_1ms_calls():
    world = World(seed=1)
    board = world.add_board(telemetry_hz=0)
    world.run_ms(25)  # booted, idle; frames every 20 ms
    assert world.quiet_ms(100) == (board.next_frame_us - STEP_US - world.now_us) // STEP_US
    assert world.quiet_ms(3) == 3 and world.quiet_ms(0) == 0
    board.uart.host_write(_frame("GET_STATUS", 1))
    assert world.quiet_ms(100) == 0  # a byte waits for the MCU
    world.tickless = False
    assert World.quiet_ms(world, 5) == 0

    def moving(chunked: bool) -> Any:
        w = World(seed=3)
        b = w.add_board(servo="MG996R")
        w.run_ms(2)
        b.uart.host_write(_frame("ARM", 1))
        w.run_ms(30)
        b.uart.host_write(_frame("MOVE_JOINTS", 2, j1_mdeg=10000, j2_mdeg=50000, j3_mdeg=30000, j4_mdeg=60000,
                                 duration_ms=0, speed_pct=100, flags=0))
        for _ in range(900 if not chunked else 1):
            w.run_ms(1 if not chunked else 900, plant_every_ms=chunked)
        return _state(b.plant), b.uart.host_read()

    assert moving(chunked=True) == moving(chunked=False)
