"""A deliberately tiny stand-in for ``firmware_sim.sitl.Sitl`` used by the transport unit
tests: it speaks the protocol with hostlink's own codecs and has the Sitl's host-side API
(now_us, run_ms, uart_host_*, can_host_*), so the transports' time and framing rules can be
tested without depending on the real firmware's behaviour. The contract tests use the real
Sitl."""

from __future__ import annotations

from hostlink.protocol.can_mapping import CanDecoder, encode_can
from hostlink.protocol.framing import SerialDecoder, encode_serial
from hostlink.protocol.packet import Packet


class FakeSitl:
    def __init__(self, node_id: int = 1, answer_delay_ms: int = 1, telemetry_hz: int = 0, link: str = "uart") -> None:
        self.link = link
        self.node_id = node_id
        self.now_us = 0
        self.answer_delay_ms = answer_delay_ms
        self.telemetry_hz = telemetry_hz
        self.executed: list[tuple[str, int]] = []  # (msg name, seq) actually executed
        self.heartbeats = 0
        self.drop_next = 0  # drop the next N answers (to test retries)
        self._serial_in = SerialDecoder()
        self._can_in = CanDecoder()
        self._uart_out = bytearray()
        self._can_out: list[tuple[int, bytes]] = []
        self._queue: list[tuple[int, Packet, str]] = []  # (due_us, packet, link)
        self._last: tuple[int, int] | None = None
        self._last_answer: Packet | None = None

    # -- host-side API of Sitl -------------------------------------------------------------
    def uart_host_write(self, data: bytes) -> None:
        for p in self._serial_in.feed(data):
            self._handle(p, "uart")

    def uart_host_read(self) -> bytes:
        out = bytes(self._uart_out)
        self._uart_out.clear()
        return out

    def can_host_send(self, arbitration_id: int, data: bytes) -> None:
        p = self._can_in.feed(arbitration_id, data, now=self.now_us / 1e6)
        if p is not None:
            self._handle(p, "can")

    def can_host_recv(self) -> list[tuple[int, bytes]]:
        out, self._can_out = self._can_out, []
        return out

    def quiet_ms(self, limit_ms: int) -> int:
        """Never quiet: replies are queued for later milliseconds, so every step is taken."""
        return 0

    def run_ms(self, ms: int, *, plant_every_ms: bool = False) -> None:
        for _ in range(ms):
            self.now_us += 1000
            due = [q for q in self._queue if q[0] <= self.now_us]
            self._queue = [q for q in self._queue if q[0] > self.now_us]
            for _, p, link in due:
                self._emit(p, link)
            if self.telemetry_hz and (self.now_us // 1000) % (1000 // self.telemetry_hz) == 0:
                self._emit(self._telemetry(), self.link)

    # -- behaviour -------------------------------------------------------------------------
    def _handle(self, p: Packet, link: str) -> None:
        if p.node not in (self.node_id, 0):
            return
        if p.name == "HEARTBEAT":
            self.heartbeats += 1
            return
        if (p.seq, _id(p.name)) == self._last and self._last_answer is not None:
            answer = self._last_answer  # a retry: answer again, do not execute again
        else:
            self.executed.append((p.name, p.seq))
            answer = self._answer(p)
            self._last, self._last_answer = (p.seq, _id(p.name)), answer
        if self.drop_next:
            self.drop_next -= 1
            return
        self._queue.append((self.now_us + self.answer_delay_ms * 1000, answer, link))

    def _answer(self, p: Packet) -> Packet:
        if p.name == "PING":
            return Packet("PONG", p.seq, self.node_id, {"nonce": p.fields["nonce"], "protocol_version": 1})
        if p.name == "MOVE_TO" and p.fields["x_um"] > 400_000:
            return Packet("NACK", p.seq, self.node_id, {"msg_id": _id(p.name), "seq": p.seq, "error": 5, "detail": 7})
        return Packet("ACK", p.seq, self.node_id, {"msg_id": _id(p.name), "seq": p.seq, "result": 0})

    def _telemetry(self) -> Packet:
        fields = {
            "tick_ms": self.now_us // 1000, "state": 1, "dry_run": 0, "fault_flags": 0,
            **{f"cmd{i}_mdeg": 1000 * i for i in range(1, 5)},
            **{f"meas{i}_mdeg": 1000 * i for i in range(1, 5)},
            **{f"pulse{i}_us": 1500 for i in range(1, 5)},
            "x_um": 200_000, "y_um": 0, "z_um": 100_000,
            "tick_overruns": 0, "cycles_per_tick": 0, "link_errors": 0,
            "uart_overrun_bytes": 0, "can_overrun_frames": 0, "tx_dropped_frames": 0,
        }
        return Packet("TELEMETRY", 0, self.node_id, fields)

    def _emit(self, p: Packet, link: str) -> None:
        if link == "uart":
            self._uart_out += encode_serial(p)
        else:
            self._can_out += encode_can(p)


def _id(name: str) -> int:
    from hostlink.protocol.schema import load_schema

    return load_schema().message(name).id
