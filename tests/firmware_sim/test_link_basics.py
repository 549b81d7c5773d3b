"""Firmware link layer with tiny fake UART/CAN peripherals: CRC table, COBS, codec, links."""

from __future__ import annotations

import hashlib
import hmac

from firmware_sim.firmware.link import cobs, codec
from firmware_sim.firmware.link.can_link import CanLink
from firmware_sim.firmware.link.crc16 import CRC16_CHECK, CRC16_TABLE, crc16_ccitt_false
from firmware_sim.firmware.link.serial_link import RX_BUF_SIZE, SerialLink
from firmware_sim.firmware.link.signing import ReplayGuard, equal_ct, verify
from firmware_sim.generated import protocol_defs as P

KEY = bytes(range(100, 132))


def hmac_sha256(key: bytes, data: bytes) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()


class FakeUart:
    def __init__(self, write_limit: int | None = None, free: int = 1 << 20) -> None:
        self.rx = bytearray()
        self.tx = bytearray()
        self.write_limit = write_limit  # a driver that takes less than it said it had room for
        self.free = free

    def tx_free(self) -> int:
        return self.free

    def read(self, max_bytes: int) -> bytes:
        d = bytes(self.rx[:max_bytes])
        del self.rx[:max_bytes]
        return d

    def write(self, data: bytes) -> int:
        n = len(data) if self.write_limit is None else min(len(data), self.write_limit)
        self.tx += data[:n]
        return n


class FakeCan:
    def __init__(self) -> None:
        self.rx: list[tuple[int, bytes]] = []
        self.tx: list[tuple[int, bytes]] = []
        self.accept = True

    def receive(self):
        return self.rx.pop(0) if self.rx else None

    def transmit(self, arbitration_id: int, data: bytes) -> bool:
        if self.accept:
            self.tx.append((arbitration_id, bytes(data)))
        return self.accept


def bitwise_crc(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_crc_table_and_check_value():
    assert crc16_ccitt_false(b"123456789") == CRC16_CHECK == 0x29B1
    assert len(CRC16_TABLE) == 256
    for b in range(256):
        # table[b] is the CRC register after shifting b (as the high byte) through 8 steps
        crc = b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        assert CRC16_TABLE[b] == crc
    data = bytes(range(256)) * 3
    assert crc16_ccitt_false(data) == bitwise_crc(data)
    # continuing a running CRC over two halves gives the same result
    assert crc16_ccitt_false(data[300:], crc16_ccitt_false(data[:300])) == bitwise_crc(data)


def test_cobs_round_trip_and_malformed():
    for raw in (b"", b"\x00", bytes(300), bytes(range(1, 256)) * 2, b"\x01\x00\x02"):
        enc = cobs.encode(raw)
        assert 0 not in enc
        assert cobs.decode(enc) == raw
    assert cobs.decode(b"\x05\x01") is None  # block runs past the end
    assert cobs.decode(b"\x00") is None
    assert cobs.decode(b"\x03\x01\x00") is None  # zero inside a block


def test_codec():
    vals = (1, -5, 3, 4, 0xFFFFFFFF, 255, 7)
    pl = codec.pack(P.MSG_MOVE_TO, vals)
    assert len(pl) == P.SIZE_MOVE_TO == 22
    assert codec.unpack(P.MSG_MOVE_TO, pl) == vals
    assert codec.unpack(P.MSG_MOVE_TO, pl[:-1]) is None
    assert codec.unpack(30, b"") is None and codec.unpack(99, b"") is None
    # C-cast semantics: the low bits are stored
    assert codec.unpack(P.MSG_PING, codec.pack(P.MSG_PING, (2**32 + 5,))) == (5,)
    assert codec.field_index(P.MSG_TELEMETRY, "link_errors") == 21


def _frame(msg_id, seq, node, payload, flags=0, tail=b""):
    body = bytes([msg_id, seq, node, flags]) + payload + tail
    crc = crc16_ccitt_false(body)
    return cobs.encode(body + bytes([crc & 0xFF, crc >> 8])) + b"\x00"


def test_serial_link_filters_and_counts():
    u = FakeUart()
    link = SerialLink(u, node_id=3)
    ping = codec.pack(P.MSG_PING, (77,))
    u.rx += b"\xde\xad\xbe\xef"  # garbage: it spoils only the frame it runs into
    u.rx += _frame(P.MSG_PING, 0, 3, ping)
    u.rx += _frame(P.MSG_PING, 1, 3, ping)
    u.rx += _frame(P.MSG_PING, 2, 4, ping)  # other node
    u.rx += _frame(P.MSG_PING, 3, 0, ping)  # broadcast
    u.rx += _frame(P.MSG_PING, 4, 3, ping[:3])  # short payload
    u.rx += _frame(30, 5, 3, b"")  # unknown id
    u.rx += _frame(P.MSG_PONG, 6, 3, bytes(6))  # a firmware->host message
    u.rx += _frame(P.MSG_PING, 7, 3, ping, flags=0x80)  # reserved flag
    bad = bytearray(_frame(P.MSG_PING, 8, 3, ping))
    bad[2] ^= 0x01
    u.rx += bad
    u.rx += b"\x07" * (RX_BUF_SIZE + 5) + b"\x00"
    u.rx += _frame(P.MSG_PING, 9, 3, ping)
    frames = link.poll(max_frames=1) + link.poll() + link.poll()
    assert [f.seq for f in frames if not f.reject] == [1, 3, 9]
    # addressable rejects (intact CRC, for this node) come up for the app's NACK; the other
    # node's frame and the bad-CRC frame do not
    rejects = [(f.msg_id, f.seq, f.reject, f.detail, f.payload) for f in frames if f.reject]
    assert rejects == [
        (P.MSG_PING, 4, P.ERR_BAD_LENGTH, 3, b""),
        (30, 5, P.ERR_UNKNOWN_MESSAGE, 0, b""),
        (P.MSG_PONG, 6, P.ERR_UNKNOWN_MESSAGE, 0, b""),
        (P.MSG_PING, 7, P.ERR_UNKNOWN_MESSAGE, 0x80, b""),
    ]
    c = link.counters
    assert c["rx_ok"] == 3
    assert (c["wrong_node"], c["bad_length"], c["unknown_id"], c["bad_flags"]) == (1, 1, 2, 1)
    assert c["overflow"] == 1 and c["bad_crc"] + c["bad_cobs"] == 2
    assert link.error_total == 8


def test_serial_rejects_for_other_nodes_are_not_handed_up():
    u = FakeUart()
    link = SerialLink(u, node_id=3)
    u.rx += _frame(30, 1, 4, b"")  # unknown id, other node: counted as unknown_id only
    u.rx += _frame(P.MSG_PING, 2, 5, bytes(4), flags=0x02)  # reserved flag, other node
    u.rx += _frame(P.MSG_PING, 3, 9, bytes(2))  # wrong length, other node: wrong_node
    u.rx += _frame(P.MSG_PING, 4, 0, bytes(2))  # wrong length, broadcast: addressable
    frames = link.poll()
    assert [(f.seq, f.reject) for f in frames] == [(4, P.ERR_BAD_LENGTH)]
    c = link.counters
    assert (c["unknown_id"], c["bad_flags"], c["wrong_node"], c["bad_length"]) == (1, 1, 1, 1)


def test_serial_send():
    u = FakeUart()
    link = SerialLink(u, node_id=3)
    assert link.send(P.MSG_PONG, 9, codec.pack(P.MSG_PONG, (1, P.PROTOCOL_VERSION)))
    assert not link.send(P.MSG_PONG, 9, b"\x00")
    assert u.tx[-1] == 0 and 0 not in u.tx[:-1]
    body = cobs.decode(bytes(u.tx[:-1]))
    assert body[:4] == bytes([P.MSG_PONG, 9, 3, 0])
    assert crc16_ccitt_false(body[:-2]) == body[-2] | body[-1] << 8
    partial = SerialLink(FakeUart(write_limit=3), 3)
    assert not partial.send(P.MSG_PING, 0, bytes(4))
    assert partial.counters["tx_partial"] == 1 and partial.counters["tx_fail"] == 1
    # no room for the whole frame: nothing is written, the frame is counted as not sent
    full = FakeUart(free=len(link.encode(P.MSG_PING, 0, bytes(4))) - 1)
    small = SerialLink(full, 3)
    assert not small.send(P.MSG_PING, 0, bytes(4)) and full.tx == b""
    assert small.counters["tx_fail"] == 1 and small.counters["tx_partial"] == 0
    full.free += 1
    assert small.send(P.MSG_PING, 0, bytes(4)) and full.tx[-1] == 0


def _signed_tail(msg_id, seq, node, payload, link_id, ts, key=KEY):
    prefix = bytes([link_id]) + ts.to_bytes(6, "little")
    mac = hmac_sha256(key, bytes([msg_id, seq, node, 1]) + payload + prefix)[:6]
    return prefix + mac


def test_signed_serial_and_replay_guard():
    u = FakeUart()
    link = SerialLink(u, node_id=1)
    for ts in (10, 10, 9, 11):
        u.rx += _frame(P.MSG_ARM, 1, 1, b"", 1, _signed_tail(P.MSG_ARM, 1, 1, b"", 4, ts))
    u.rx += _frame(P.MSG_ARM, 1, 1, b"", 1, _signed_tail(P.MSG_ARM, 1, 1, b"", 4, 12, bytes(32)))
    u.rx += _frame(P.MSG_ARM, 2, 1, b"")
    frames = link.poll()
    assert len(frames) == 6 and frames[0].signed and not frames[5].signed
    guard = ReplayGuard()
    ok = [guard.accept(f, KEY, hmac_sha256) for f in frames]
    assert ok == [True, False, False, True, False, False]
    assert guard.last[4] == 11 and guard.rejected == 4
    assert verify(frames[0], KEY, 0, hmac_sha256)  # stateless: the guard did not change it
    assert not verify(frames[0], KEY, 10, hmac_sha256)
    assert equal_ct(b"abc", b"abc") and not equal_ct(b"abc", b"abd") and not equal_ct(b"a", b"ab")


def test_can_link_single_segmented_signed():
    can = FakeCan()
    link = CanLink(can, node_id=2)
    arb = lambda node, mid: (node << 5) | mid  # noqa: E731
    can.rx.append((arb(2, P.MSG_PING), bytes([5]) + codec.pack(P.MSG_PING, (1,))))
    can.rx.append((arb(3, P.MSG_PING), bytes([5]) + codec.pack(P.MSG_PING, (1,))))  # other node
    can.rx.append((arb(2, P.MSG_PING), bytes([5, 1, 2])))  # bad DLC
    pl = codec.pack(P.MSG_MOVE_TO, (1, 2, 3, 4, 5, 6, 7))
    segs = P.CAN_SEGMENTS[P.MSG_MOVE_TO]
    pos = 0
    for i, n in enumerate(segs):
        hdr = i | (0x80 if i == len(segs) - 1 else 0)
        can.rx.append((arb(2, P.MSG_MOVE_TO), bytes([6, hdr]) + pl[pos : pos + n]))
        pos += n
    frames = link.poll()
    assert [(f.msg_id, f.seq, f.reject) for f in frames] == [
        (P.MSG_PING, 5, 0), (P.MSG_PING, 5, P.ERR_BAD_LENGTH), (P.MSG_MOVE_TO, 6, 0)]
    assert frames[1].detail == 2 and frames[2].payload == pl
    assert link.counters["filtered"] == 1 and link.counters["bad_length"] == 1
    # a signed ARM: SIGNATURE transfer then the message
    tail = _signed_tail(P.MSG_ARM, 8, 2, b"", 9, 1234)
    sig = bytes([P.MSG_ARM]) + tail
    can.rx += [(arb(2, 31), bytes([8, 0]) + sig[:2]), (arb(2, 31), bytes([8, 1]) + sig[2:8]),
               (arb(2, 31), bytes([8, 0x82]) + sig[8:]), (arb(2, P.MSG_ARM), bytes([8]))]
    f = link.poll()[0]
    assert f.signed and f.timestamp == 1234 and f.link_id == 9
    assert ReplayGuard().accept(f, KEY, hmac_sha256)


def test_can_link_addressable_rejects():
    can = FakeCan()
    link = CanLink(can, node_id=2)
    can.rx.append(((2 << 5) | 25, bytes([7, 1, 2])))  # unknown id
    can.rx.append(((2 << 5) | P.MSG_PONG, bytes([8]) + bytes(6)))  # a firmware->host id
    can.rx.append(((3 << 5) | 25, bytes([9])))  # unknown id, other node: filtered
    can.rx.append(((2 << 5) | 25, b""))  # no seq to answer: counted only
    segs = P.CAN_SEGMENTS[P.MSG_MOVE_TO]
    can.rx.append(((2 << 5) | P.MSG_MOVE_TO, bytes([10, 0]) + bytes(segs[0] + 1)))  # segment DLC
    frames = link.poll()
    assert [(f.msg_id, f.seq, f.reject, f.detail) for f in frames] == [
        (25, 7, P.ERR_UNKNOWN_MESSAGE, 0), (P.MSG_PONG, 8, P.ERR_UNKNOWN_MESSAGE, 0),
        (P.MSG_MOVE_TO, 10, P.ERR_BAD_LENGTH, segs[0] + 1)]
    c = link.counters
    assert (c["unknown_id"], c["filtered"], c["bad_length"], c["rx_ok"]) == (3, 1, 1, 0)


def test_can_link_timeout_and_send():
    can = FakeCan()
    link = CanLink(can, node_id=2)
    pl = codec.pack(P.MSG_MOVE_TO, (1, 2, 3, 4, 5, 6, 7))
    can.rx.append(((2 << 5) | P.MSG_MOVE_TO, bytes([1, 0]) + pl[:4]))
    link.poll(now_ms=0)
    link.poll(now_ms=P.CAN_SEGMENT_TIMEOUT_MS + 1)
    assert link.counters["timeout"] == 1
    can.rx.append(((2 << 5) | P.MSG_MOVE_TO, bytes([1, 1]) + pl[4:8]))
    assert link.poll(now_ms=100) == [] and link.counters["bad_segment"] == 1
    assert link.send(P.MSG_TELEMETRY, 3, bytes(P.SIZE_TELEMETRY))
    assert len(can.tx) == len(P.CAN_SEGMENTS[P.MSG_TELEMETRY])
    assert all(a == (2 << 5) | P.MSG_TELEMETRY for a, _ in can.tx)
    assert link.send(P.MSG_HEARTBEAT, 4, bytes(P.SIZE_HEARTBEAT)) and len(can.tx[-1][1]) == 8
    can.accept = False
    assert not link.send(P.MSG_PING, 0, bytes(4)) and link.counters["tx_fail"] == 1
