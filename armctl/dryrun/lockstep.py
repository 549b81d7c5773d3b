"""Lock-step serving: the simulator behind a real pty / TCP / CAN endpoint, with simulated time
driven by the dry run instead of the wall clock.

``armctl sim`` paces simulated time to the wall clock, so WHEN a command lands (in simulated
milliseconds) depends on the OS scheduler and a run over a pty is not bit-identical to one
in process. In lock-step, simulated time moves only (a) while the firmware answers a host
packet: it ticks 1 ms at a time until the answer leaves the MCU, exactly as the in-process
``sim:`` transport waits for an answer, and (b) when the dry run calls ``advance(seconds)``.
So the firmware sees every command at the same simulated tick over ``sim:``, a pty, TCP,
python-can ``virtual`` or SLCAN, and the runs agree bit for bit.

Rules that keep it exact: the host client sends no wall-clock heartbeats (``heartbeat_s=None``;
the server sends host heartbeats itself in simulated time, as ``sim:`` does); only the
server thread touches the Sitl while the runner waits for an answer; the runner reads the
plant only between its own calls (the server is then idle).
"""

from __future__ import annotations

import queue
import threading
from typing import Any

from armctl.simserve.base import SimServer

LOCKSTEP_TX_WAIT_S = 10.0  # wall seconds a served write may wait for the client to read
ANSWER_TIMEOUT_MS = 200  # ticks to wait for the firmware's answer to one host packet
_UNSOLICITED = ("TELEMETRY", "HEARTBEAT")


class SimTap:
    """Stands in for the Sitl in front of a server: forwards every call, and decodes the
    traffic both ways to count whole host packets in and firmware answers out."""

    def __init__(self, sim: Any, can: bool) -> None:
        self._sim = sim
        self._can = can
        self.host_packets = 0
        self.answers = 0
        if can:
            from hostlink.protocol.can_mapping import CanDecoder

            self._dec_in, self._dec_out = CanDecoder(timeout_s=1e9), CanDecoder(timeout_s=1e9)
        else:
            from hostlink.protocol.framing import SerialDecoder

            self._dec_in, self._dec_out = SerialDecoder(), SerialDecoder()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sim, name)

    def uart_host_write(self, data: bytes) -> None:
        self._sim.uart_host_write(data)
        self.host_packets += len(self._dec_in.feed(bytes(data)))

    def uart_host_read(self) -> bytes:
        data = self._sim.uart_host_read()
        if data:
            self.answers += sum(p.name not in _UNSOLICITED for p in self._dec_out.feed(bytes(data)))
        return data

    def can_host_send(self, arbitration_id: int, data: bytes) -> None:
        self._sim.can_host_send(arbitration_id, data)
        if self._dec_in.feed(arbitration_id, bytes(data), now=0.0) is not None:
            self.host_packets += 1

    def can_host_recv(self) -> list:
        frames = self._sim.can_host_recv()
        for arbitration_id, data in frames:
            p = self._dec_out.feed(arbitration_id, bytes(data), now=0.0)
            if p is not None and p.name not in _UNSOLICITED:
                self.answers += 1
        return frames


class Lockstep:
    """Runs one of armctl.simserve's servers in lock-step. ``server_cls(tap, **kw)``; the
    server class says whether it carries CAN frames or the host UART's bytes."""

    def __init__(self, sim: Any, server_cls: type[SimServer], realtime: bool = False,
                 heartbeat_s: float | None = 0.2, node: int = 1, **server_kwargs: Any) -> None:
        self.sim = sim
        self.can = server_cls.can
        self.tap = SimTap(sim, self.can)
        self.server = server_cls(self.tap, **server_kwargs)
        # simulated time waits for the host anyway: never drop bytes a slow reader has not
        # taken yet, or a loaded machine would change the run
        self.server.tx_wait_s = LOCKSTEP_TX_WAIT_S
        self.realtime = realtime
        self.heartbeat_s = heartbeat_s
        self.node = node
        self._requests: queue.Queue[tuple[float, threading.Event]] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._hb_seq = 0
        self._t0_us = sim.now_us
        self._next_hb_us = sim.now_us
        self.error: BaseException | None = None

    # -- the runner's side ---------------------------------------------------------------------
    def now(self) -> float:
        return self.sim.now_us / 1e6

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass (done by the server thread)."""
        if self.error is not None:
            raise RuntimeError(f"lock-step server failed: {self.error}") from self.error
        done = threading.Event()
        self._requests.put((seconds, done))
        while not done.wait(1.0):
            if self._thread is None or not self._thread.is_alive():
                raise RuntimeError(f"lock-step server stopped: {self.error}")

    def start(self) -> Lockstep:
        self._thread = threading.Thread(target=self._serve, name="dryrun-lockstep", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    # -- the server thread ---------------------------------------------------------------------
    def _tick(self, ms: int = 1) -> None:
        """One firmware millisecond (or ``ms`` quiet ones, see _run_until), then what
        ``sim:`` does after each step: drain the MCU's output to the endpoint and send the
        host heartbeat when it is due."""
        self.sim.run_ms(ms, plant_every_ms=True)
        self.server._forward_output()
        if self.heartbeat_s and self.sim.now_us >= self._next_hb_us:
            self._next_hb_us = self.sim.now_us + int(round(self.heartbeat_s * 1e6))
            self._send_heartbeat()

    def _send_heartbeat(self) -> None:
        from hostlink.protocol.packet import Packet

        self._hb_seq = (self._hb_seq + 1) & 0xFF
        uptime_ms = ((self.sim.now_us - self._t0_us) // 1000) & 0xFFFF_FFFF
        # to node 0, as ArmClient does: on CAN the host's heartbeat id (0x000) stays apart from
        # the firmware's own (node << 5)
        packet = Packet("HEARTBEAT", self._hb_seq, 0, {"state": 0, "fault_flags": 0, "uptime_ms": uptime_ms})
        if self.can:
            from hostlink.protocol.can_mapping import encode_can

            for arbitration_id, data in encode_can(packet):
                self.sim.can_host_send(arbitration_id, data)
        else:
            from hostlink.protocol.framing import encode_serial

            self.sim.uart_host_write(encode_serial(packet))

    def _run_until(self, end_us: int) -> None:
        """Tick up to ``end_us``, stepping over the quiet milliseconds (no output, nothing
        but idle ticks: World.quiet_ms) up to the next host heartbeat in one step; the same
        as ticking each, since a quiet millisecond has nothing to forward."""
        sim = self.sim
        while sim.now_us < end_us:
            limit_us = min(end_us, self._next_hb_us) if self.heartbeat_s else end_us
            self._tick(sim.quiet_ms((limit_us - sim.now_us) // 1000) or 1)

    def _serve(self) -> None:
        import time

        try:
            while not self._stop.is_set():
                self.server._wait_input(0.0005)
                while self.tap.host_packets > 0:
                    self.tap.host_packets -= 1
                    answers = self.tap.answers
                    for _ in range(ANSWER_TIMEOUT_MS):
                        self._tick()
                        if self.tap.answers > answers:
                            break
                try:
                    seconds, done = self._requests.get_nowait()
                except queue.Empty:
                    continue
                end_us = self.sim.now_us + int(round(seconds * 1e6))
                wall_end = time.monotonic() + seconds
                self._run_until(end_us)
                if self.realtime:
                    time.sleep(max(0.0, wall_end - time.monotonic()))
                done.set()
        except BaseException as exc:  # noqa: BLE001 - reported to the runner by advance()
            self.error = exc
        finally:
            self.server._close()
