"""In-process simulator backend (``sim:``): the transport owns a simulated MCU.

A read with a timeout ADVANCES SIMULATED TIME (the firmware ticks at 1 kHz) instead of
sleeping, so client timeouts, heartbeats and polling all run in simulated time and a dry run
goes faster than real time with the same behaviour as over a real link. No threads: the
caller's thread drives the clock. ``SimTransport`` is the stepped pump: packets reach the
listeners inside ``wait_until`` and ``sleep``, periodic tasks run on simulated ticks.

Two links to the same simulator code:
- ``SimSerialTransport``: COBS frames through the firmware's host UART (the default);
- ``SimCanTransport``: CAN frames on a simulated bus with one or more nodes (``nodes=1,2``
  or ``link=can``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl

from hostlink.transports.base import FrameTransport, StreamTransport, Transport
from hostlink.transports.canlog import CanTrafficLog

#: simulated time advanced per step while waiting: one firmware tick
STEP_MS = 1


class _Periodic:
    """A task run on the first simulated step at or after ``due_s``, which then moves to that
    step's time plus ``period_s``: a tick hook whose next firing step is known, so the clock
    may step over the quiet milliseconds before it."""

    def __init__(self, period_s: float, task: Callable[[], None], due_s: float) -> None:
        self.period_s = period_s
        self.task = task
        self.due_s = due_s
        self._due_step: tuple[float, int, int] = (math.nan, 0, 0)  # (due_s, grid, step_us)

    def __call__(self, now_s: float) -> None:
        if now_s >= self.due_s:
            self.due_s = now_s + self.period_s
            self.task()

    def first_step_us(self, now_us: int) -> int:
        """The first step after ``now_us`` (steps are whole ms) at which it runs; compared
        as ``__call__`` compares, ``now_us / 1e6 >= due_s``."""
        step_us = STEP_MS * 1000
        grid = now_us % step_us
        due_s, cached_grid, due_us = self._due_step
        if due_s != self.due_s or cached_grid != grid:  # once per period
            due_us = math.floor((self.due_s * 1e6 - grid) / step_us) * step_us + grid - step_us
            while due_us / 1e6 < self.due_s:
                due_us += step_us
            self._due_step = (self.due_s, grid, due_us)
        return max(now_us + step_us, due_us)


class _SimClock:
    """The stepping shared by both sim links: advance, collect output, call hooks.

    Tickless: when every hook is a ``_Periodic`` (the client's heartbeat), the milliseconds
    in which the simulator is quiet (``sim.quiet_ms``: nothing but idle ticks, nothing sent)
    up to the next hook's step go in one ``run_ms`` call, with the plant advanced at every
    millisecond; the MCU, the plant and the host then see exactly what 1 ms steps give."""

    def __init__(self, sim: Any, collect: Callable[[], None]) -> None:
        self.sim = sim
        self._collect = collect
        self.hooks: list[Callable[[float], None]] = []

    def now(self) -> float:
        return self.sim.now_us / 1e6

    def step(self, end_us: int | None = None) -> None:
        """One step: 1 ms, or the quiet milliseconds up to ``end_us`` and the next hook."""
        sim = self.sim
        ms = self._quiet_span_ms(end_us) if end_us is not None else 0
        if ms > STEP_MS:
            sim.run_ms(ms, plant_every_ms=True)
        else:
            sim.run_ms(STEP_MS)
        self._collect()  # drain the MCU's output at once, so a long wait never overflows it
        now = self.now()
        for hook in list(self.hooks):
            hook(now)

    def _quiet_span_ms(self, end_us: int) -> int:
        now_us = self.sim.now_us
        limit_us = end_us
        for hook in self.hooks:
            if not isinstance(hook, _Periodic):
                return 0  # an opaque hook (fault injection) sees every step
            limit_us = min(limit_us, hook.first_step_us(now_us))
        return self.sim.quiet_ms((limit_us - now_us) // 1000)

    def run_for(self, seconds: float) -> None:
        end_us = self.sim.now_us + int(round(seconds * 1e6))
        while self.sim.now_us < end_us:
            self.step(end_us)


class SimTransport(Transport):
    """What both sim links share: the simulated clock and the stepped pump. A subclass sets
    ``self._clock`` (a ``_SimClock``) before the base initialiser runs."""

    simulated = True
    _clock: _SimClock

    @classmethod
    def from_url(cls, rest: str, *, url: str, log: str | Path | None = None, **options: Any) -> Transport:
        """``sim:?plant=physics&seed=1``: options after '?', then keyword ``options``."""
        query = rest[1:] if rest.startswith("?") else rest
        if query and "=" not in query:
            raise ValueError(f"sim options go after '?': sim:?plant=physics&seed=1, not {url!r}")
        opts = parse_sim_options(dict(parse_qsl(query, strict_parsing=False)))
        if log is not None:
            opts["log"] = log
        opts.update(options)
        return open_sim(url=url, **opts)

    def add_tick_hook(self, hook: Callable[[float], None]) -> None:
        """Call ``hook(now_s)`` after every simulated step (fault injection in tests)."""
        self._clock.hooks.append(hook)

    def remove_tick_hook(self, hook: Callable[[float], None]) -> None:
        if hook in self._clock.hooks:
            self._clock.hooks.remove(hook)

    def now(self) -> float:
        return self._clock.now()

    def sleep(self, seconds: float) -> None:
        """Run the MCU for ``seconds``, then hand what it sent to the listeners (with none
        subscribed it stays for ``recv``)."""
        self._clock.run_for(seconds)
        if self._listeners:
            while (packet := self.recv(0.0)) is not None:
                self._deliver(packet)

    def simulated_time_s(self) -> float | None:
        return self.now()

    def session_number(self, bits: int) -> int:
        return 0  # reproducible runs

    def wait_until(self, ready: Callable[[], bool], timeout_s: float) -> bool:
        """Step the clock, delivering each packet, until ``ready()`` or the deadline (then
        one last look at what is already there, without advancing time)."""
        deadline = self.now() + timeout_s
        while not ready():
            packet = self.recv(max(0.0, deadline - self.now()))
            if packet is None:
                return ready()
            self._deliver(packet)
        return True

    def add_periodic(self, period_s: float, task: Callable[[], None]) -> Callable[[], None]:
        """Run ``task()`` on the first simulated step and then whenever ``period_s`` has
        passed; an error propagates to whoever advanced the clock."""
        if period_s <= 0:
            raise ValueError(f"period_s must be > 0, not {period_s}")
        hook = _Periodic(period_s, task, due_s=self.now())
        self.add_tick_hook(hook)

        def cancel() -> None:
            self.remove_tick_hook(hook)
            if cancel in self._periodic:
                self._periodic.remove(cancel)

        self._periodic.append(cancel)
        return cancel

    def _start_receiving(self) -> None:
        pass  # no receiver thread: packets are delivered in the caller's thread

    def _stop_receiving(self) -> None:
        pass


class SimSerialTransport(SimTransport, StreamTransport):
    """COBS frames to and from the simulated firmware's host UART."""

    def __init__(self, sitl: Any, capture_path: str | Path | None = None, url: str = "sim:") -> None:
        self.sitl = sitl
        self._backlog = bytearray()
        self._clock = _SimClock(sitl, self._collect)
        self.url = url
        super().__init__(capture_path)

    def _collect(self) -> None:
        self._backlog += self.sitl.uart_host_read()

    def _write_raw(self, data: bytes) -> None:
        self.sitl.uart_host_write(data)

    def _read_raw(self, timeout_s: float) -> bytes:
        self._collect()
        end_us = _deadline_us(self.sitl.now_us, timeout_s)
        while not self._backlog and self.sitl.now_us < end_us:
            self._clock.step(end_us)
        data = bytes(self._backlog)
        self._backlog.clear()
        return data


class SimCanTransport(SimTransport, FrameTransport):
    """CAN frames on a simulated bus shared by one or more simulated nodes."""

    def __init__(self, bus: Any, log_path: str | Path | None = None, url: str = "sim:") -> None:
        self.sitl = bus
        self._backlog: deque[tuple[int, bytes]] = deque()
        self._clock = _SimClock(bus, self._collect)
        self.url = url
        self._logger = CanTrafficLog(log_path) if log_path else None
        super().__init__()

    def _log(self, arbitration_id: int, data: bytes, rx: bool) -> None:
        if self._logger is not None:
            self._logger.log(arbitration_id, data, self.now(), rx=rx)

    def _collect(self) -> None:
        for arbitration_id, data in self.sitl.can_host_recv():
            self._backlog.append((arbitration_id, bytes(data)))
            self._log(arbitration_id, bytes(data), rx=True)

    def _send_frame(self, arbitration_id: int, data: bytes) -> None:
        self.sitl.can_host_send(arbitration_id, data)
        self._log(arbitration_id, data, rx=False)

    def _recv_frame(self, timeout_s: float) -> tuple[int, bytes] | None:
        self._collect()
        end_us = _deadline_us(self.sitl.now_us, timeout_s)
        while not self._backlog and self.sitl.now_us < end_us:
            self._clock.step(end_us)
        return self._backlog.popleft() if self._backlog else None

    def _close(self) -> None:
        if self._logger is not None:
            self._logger.stop()


def _deadline_us(now_us: int, timeout_s: float) -> int:
    """Any positive timeout waits at least one step: a float remainder such as 1e-7 s must
    not round to zero, or a caller looping until its deadline would spin without time ever
    advancing."""
    if timeout_s <= 0:
        return now_us
    return now_us + max(1, math.ceil(timeout_s * 1e6))


def parse_sim_options(query: dict[str, str]) -> dict[str, Any]:
    """Turn ``sim:?plant=physics&servo=SG90&seed=1&nodes=1,2`` options into typed values
    (``image=DIR`` boots that firmware image, ``arm_hash=H`` names the arm it must be for)."""
    known = {"arm", "arm_hash", "image", "plant", "servo", "seed", "node", "nodes", "dry_run", "link", "log"}
    unknown = set(query) - known
    if unknown:
        raise ValueError(
            f"unknown sim option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}"
        )
    opts: dict[str, Any] = {}
    for key in ("arm", "arm_hash", "image", "plant", "servo", "log"):
        if key in query:
            opts[key] = query[key]
    try:
        if "seed" in query:
            opts["seed"] = int(query["seed"])
        if "node" in query:
            opts["node"] = int(query["node"])
        if "nodes" in query:
            opts["nodes"] = tuple(int(n) for n in query["nodes"].split(",") if n)
    except ValueError as exc:
        raise ValueError(f"sim option must be an integer (list): {exc}") from exc
    if "dry_run" in query:
        if query["dry_run"].lower() not in ("0", "1", "true", "false", "yes", "no"):
            raise ValueError(f"sim option dry_run must be 0 or 1, not {query['dry_run']!r}")
        opts["dry_run"] = query["dry_run"].lower() in ("1", "true", "yes")
    if "link" in query:
        if query["link"] not in ("serial", "can"):
            raise ValueError(f"sim option link must be serial or can, not {query['link']!r}")
        opts["link"] = query["link"]
    return opts


def open_sim(
    *,
    arm: str = "paper4dof",
    plant: str = "kinematic",
    servo: str = "ideal",
    seed: int = 0,
    node: int | None = None,
    nodes: tuple[int, ...] | None = None,
    dry_run: bool = False,
    link: str | None = None,
    log: str | Path | None = None,
    url: str = "sim:",
    **sitl_kwargs: Any,
) -> SimSerialTransport | SimCanTransport:
    """Build a simulated MCU (or a bus of them) and the link to it."""
    common = dict(arm=arm, plant=plant, servo=servo, seed=seed, dry_run=dry_run, **sitl_kwargs)
    from firmware_sim.sitl import make_sim

    if nodes and len(nodes) > 1 or link == "can":
        node_ids = tuple(nodes) if nodes else (node or 1,)
        return SimCanTransport(make_sim(nodes=node_ids, can=True, **common), log_path=log, url=url)
    node_id = node or (nodes[0] if nodes else 1)
    return SimSerialTransport(make_sim(nodes=(node_id,), **common), capture_path=log, url=url)
