"""Property tests: garbage and mutated frames never raise, every rejected frame is counted
exactly once, and the links resynchronise on the next valid frame (firmware and host)."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_sim.firmware.link import codec
from firmware_sim.firmware.link.can_link import ERROR_KEYS as CAN_ERRORS
from firmware_sim.firmware.link.can_link import CanLink
from firmware_sim.firmware.link.serial_link import RX_BUF_SIZE, SerialLink
from firmware_sim.generated import protocol_defs as P
from hostlink.protocol.can_mapping import CanDecoder, encode_can
from hostlink.protocol.framing import SerialDecoder, encode_serial
from hostlink.protocol.packet import Packet

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
NODE = 3
MOVE = Packet("MOVE_TO", 42, NODE, dict(x_um=150000, y_um=-2000, z_um=90000, pitch_mdeg=0,
                                        duration_ms=1500, speed_pct=50, flags=0))
GOOD = encode_serial(MOVE)
PING = encode_serial(Packet("PING", 7, NODE, {"nonce": 0xDEADBEEF}))


class Uart:
    def __init__(self, data: bytes = b"") -> None:
        self.rx = bytearray(data)

    def read(self, n: int) -> bytes:
        d = bytes(self.rx[:n])
        del self.rx[:n]
        return d

    def write(self, d: bytes) -> int:
        return len(d)


def runs(stream: bytes) -> int:
    """How many frames a receiver must account for: non-empty runs between delimiters
    (a run too long for the buffer counts once). The trailing unterminated run is pending."""
    parts = stream.split(b"\x00")[:-1]
    return sum(1 for p in parts if p)


def drain(link: SerialLink) -> list:
    out = []
    while True:
        got = link.poll(max_frames=3)
        if not got and not link.uart.rx and not link._pending:
            return out
        out += got


@st.composite
def mutated(draw):
    frame = bytearray(draw(st.sampled_from([GOOD, PING]))[:-1])  # without its delimiter
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "trunc", "insert", "delete", "dup"]))
        if not frame:
            break
        i = draw(st.integers(0, len(frame) - 1))
        if kind == "flip":
            frame[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == "trunc":
            del frame[i:]
        elif kind == "insert":
            frame.insert(i, draw(st.integers(0, 255)))
        elif kind == "delete":
            del frame[i]
        else:
            frame[i:i] = frame[i : i + draw(st.integers(1, 40))]
    return bytes(frame)


streams = st.lists(
    st.one_of(st.binary(max_size=80), mutated(), st.just(GOOD), st.just(b"\x00"),
              st.binary(min_size=RX_BUF_SIZE, max_size=RX_BUF_SIZE + 40).map(
                  lambda b: b.replace(b"\x00", b"\x01"))),
    max_size=8,
).map(b"".join)


@FUZZ
@given(streams)
def test_firmware_serial_never_raises_counts_and_resyncs(stream):
    link = SerialLink(Uart(stream + b"\x00" + GOOD), NODE)
    frames = drain(link)
    c = link.counters
    assert c["rx_ok"] + link.error_total == runs(stream + b"\x00" + GOOD)
    assert frames and frames[-1].msg_id == P.MSG_MOVE_TO and frames[-1].seq == 42
    assert codec.unpack(P.MSG_MOVE_TO, frames[-1].payload)[0] == 150000
    for f in frames:  # whatever got through is well formed
        assert codec.unpack(f.msg_id, f.payload) is not None and f.node in (NODE, 0)


@FUZZ
@given(streams, st.integers(1, 97))
def test_host_serial_never_raises_counts_and_resyncs(stream, chunk):
    dec = SerialDecoder(node=NODE)
    data = stream + b"\x00" + GOOD
    out = []
    for i in range(0, len(data), chunk):
        out += dec.feed(data[i : i + chunk])
    assert out and out[-1] == MOVE
    assert dec.frames_ok == len(out)
    assert dec.frames_ok + dec.error_total == runs(data)


@FUZZ
@given(mutated())
def test_mutated_frame_is_rejected_or_decodes_exactly(frame):
    """A mutated frame is either rejected (and counted) or is a valid frame itself."""
    link = SerialLink(Uart(frame + b"\x00" + PING), NODE)
    frames = drain(link)
    assert frames[-1].seq == 7
    data = frame + b"\x00" + PING
    assert link.counters["rx_ok"] + link.error_total == runs(data)
    # anything that survived is an original frame, byte for byte (CRC-16 catches the rest)
    originals = sum(1 for r in frame.split(b"\x00") if r and r + b"\x00" in (GOOD, PING))
    assert len(frames) - 1 == originals


can_frames = st.lists(
    st.tuples(
        st.one_of(st.integers(0, 0x7FF), st.sampled_from([(NODE << 5) | P.MSG_MOVE_TO,
                                                         (NODE << 5) | 31, (NODE << 5) | 1,
                                                         P.MSG_MOVE_TO, 0x7FF, 0x800, -1])),
        st.binary(max_size=8),
    ),
    max_size=40,
)


@FUZZ
@given(can_frames)
def test_can_links_never_raise_and_recover(garbage):
    can_rx = list(garbage) + encode_can(MOVE)

    class Can:
        def receive(self):
            return can_rx.pop(0) if can_rx else None

        def transmit(self, a, d):
            return True

    link = CanLink(Can(), NODE)
    frames = []
    t = 0
    while can_rx:
        t += 1
        frames += link.poll(max_frames=2, now_ms=t)
    assert frames and frames[-1].msg_id == P.MSG_MOVE_TO and frames[-1].seq == 42
    assert codec.unpack(P.MSG_MOVE_TO, frames[-1].payload)[0] == 150000
    assert set(CAN_ERRORS) <= set(link.counters)
    dec = CanDecoder(node=NODE)
    pkts = [dec.feed(a, d, now=0.0) for a, d in list(garbage) + encode_can(MOVE)]
    assert pkts[-1] is not None and pkts[-1].fields == MOVE.fields


def test_flood_of_partial_can_transfers_does_not_starve_a_real_one():
    frames = []
    for mid in (P.MSG_MOVE_TO, P.MSG_MOVE_JOINTS, P.MSG_SET_KEY, P.MSG_MOVE_TO):
        for node in (NODE, 0):
            frames.append(((node << 5) | mid, bytes([1, 0]) + bytes(P.CAN_SEGMENTS[mid][0])))
    frames += encode_can(MOVE)
    it = iter(frames)

    class Can:
        def receive(self):
            return next(it, None)

        def transmit(self, a, d):
            return True

    link = CanLink(Can(), NODE)
    got = link.poll(max_frames=8, now_ms=1)
    assert [f.seq for f in got] == [42]
    assert link.counters["overflow"] >= 1
