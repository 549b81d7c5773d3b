"""Host <-> firmware round trips for every message, random values, serial and CAN, signed or not."""

from __future__ import annotations

import hashlib
import hmac

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_sim.firmware.link import codec
from firmware_sim.firmware.link.can_link import CanLink
from firmware_sim.firmware.link.serial_link import SerialLink
from firmware_sim.firmware.link.signing import ReplayGuard, verify
from hostlink.protocol.can_mapping import CanDecoder, encode_can
from hostlink.protocol.framing import SerialDecoder, encode_serial
from hostlink.protocol.packet import Packet
from hostlink.protocol.schema import load_schema, type_range, type_size
from hostlink.protocol.signing import Signer

SCHEMA = load_schema()
TO_FW = [m for m in SCHEMA.messages if m.dir in ("host", "both")]
KEY = hashlib.sha256(b"test key").digest()
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def hmac_sha256(key: bytes, data: bytes) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()


def field_values(spec):
    parts = {}
    for name, ftype in spec.fields:
        r = type_range(ftype)
        if r is None:
            parts[name] = st.binary(min_size=type_size(ftype), max_size=type_size(ftype))
        else:
            parts[name] = st.integers(r[0], r[1])
    return st.fixed_dictionaries(parts)


@st.composite
def packets(draw, specs=SCHEMA.messages):
    spec = draw(st.sampled_from(specs))
    return Packet(spec.name, draw(st.integers(0, 255)), draw(st.integers(0, 63)),
                  draw(field_values(spec)))


class Uart:
    def __init__(self) -> None:
        self.rx = bytearray()
        self.tx = bytearray()

    def read(self, n: int) -> bytes:
        d = bytes(self.rx[:n])
        del self.rx[:n]
        return d

    def write(self, d: bytes) -> int:
        self.tx += d
        return len(d)


class Can:
    def __init__(self) -> None:
        self.rx: list = []
        self.tx: list = []

    def receive(self):
        return self.rx.pop(0) if self.rx else None

    def transmit(self, a: int, d: bytes) -> bool:
        self.tx.append((a, bytes(d)))
        return True


def expected_values(pkt: Packet) -> tuple:
    spec = SCHEMA.message(pkt.name)
    return tuple(pkt.fields[n] for n, _ in spec.fields)


@FAST
@given(packets(TO_FW), st.booleans(), st.integers(0, 255), st.integers(1, 2**48 - 1))
def test_host_to_firmware_serial(pkt, signed, link_id, ts):
    signer = Signer(KEY, link_id, clock=lambda: ts) if signed else None
    uart = Uart()
    uart.rx += encode_serial(pkt, signer)
    link = SerialLink(uart, node_id=pkt.node if pkt.node else 1)
    frames = link.poll()
    assert len(frames) == 1 and link.error_total == 0
    f = frames[0]
    assert (f.msg_id, f.seq, f.node) == (SCHEMA.message(pkt.name).id, pkt.seq, pkt.node)
    assert codec.unpack(f.msg_id, f.payload) == expected_values(pkt)
    assert f.signed == signed
    if signed:
        assert (f.link_id, f.timestamp) == (link_id, ts)
        assert verify(f, KEY, ts - 1, hmac_sha256) and not verify(f, KEY, ts, hmac_sha256)
        assert not verify(f, bytes(32), 0, hmac_sha256)


@FAST
@given(packets(TO_FW), st.booleans(), st.integers(0, 255), st.integers(1, 2**48 - 1))
def test_host_to_firmware_can(pkt, signed, link_id, ts):
    signer = Signer(KEY, link_id, clock=lambda: ts) if signed else None
    can = Can()
    can.rx += encode_can(pkt, signer)
    link = CanLink(can, node_id=pkt.node if pkt.node else 1)
    frames = link.poll(max_frames=8)
    assert len(frames) == 1 and link.error_total == 0
    f = frames[0]
    assert (f.msg_id, f.seq, f.node) == (SCHEMA.message(pkt.name).id, pkt.seq, pkt.node)
    assert codec.unpack(f.msg_id, f.payload) == expected_values(pkt)
    assert f.signed == signed
    if signed:
        assert ReplayGuard().accept(f, KEY, hmac_sha256)
        # the signature covers the same bytes on both transports
        uart = Uart()
        uart.rx += encode_serial(pkt, Signer(KEY, link_id, clock=lambda: ts))
        fs = SerialLink(uart, node_id=link.node_id).poll()[0]
        assert fs.signed_bytes == f.signed_bytes and fs.signature == f.signature


@FAST
@given(packets(), st.integers(1, 63))
def test_firmware_to_host_serial_and_can(pkt, node):
    spec = SCHEMA.message(pkt.name)
    payload = codec.pack(spec.id, expected_values(pkt))
    assert payload == spec.pack(pkt.fields)
    uart = Uart()
    assert SerialLink(uart, node).send(spec.id, pkt.seq, payload)
    dec = SerialDecoder(node=node)
    got = dec.feed(bytes(uart.tx))
    want = Packet(pkt.name, pkt.seq, node, pkt.fields)
    assert got == [want] and dec.error_total == 0
    can = Can()
    assert CanLink(can, node).send(spec.id, pkt.seq, payload)
    cdec = CanDecoder(node=node)
    out = [cdec.feed(a, d, now=0.0) for a, d in can.tx]
    assert out[-1] == want and cdec.error_total == 0
    assert all(len(d) <= 8 for _, d in can.tx)


def test_every_message_round_trips_at_extremes():
    """Deterministic corner values (min and max of every field) for every message."""
    for spec in SCHEMA.messages:
        for pick in (0, 1):
            fields = {}
            for name, ftype in spec.fields:
                r = type_range(ftype)
                fields[name] = (bytes([0xFF * pick]) * type_size(ftype)) if r is None else r[pick]
            pkt = Packet(spec.name, 255 * pick, 63 * pick or 1, fields)
            uart = Uart()
            assert SerialLink(uart, pkt.node).send(spec.id, pkt.seq, spec.pack(fields))
            assert SerialDecoder().feed(bytes(uart.tx)) == [pkt]
            if spec.dir != "fw":
                u2 = Uart()
                u2.rx += encode_serial(pkt)
                f = SerialLink(u2, pkt.node).poll()[0]
                assert codec.unpack(f.msg_id, f.payload) == expected_values(pkt)
