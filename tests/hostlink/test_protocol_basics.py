"""Schema, host codec, framing, CAN mapping and signing: direct checks with known bytes."""

from __future__ import annotations

import pytest

from hostlink.protocol import schema as sch
from hostlink.protocol.can_mapping import (
    CanDecoder,
    can_id,
    encode_can,
    segment_lengths,
    split_can_id,
)
from hostlink.protocol.framing import (
    MAX_FRAME,
    SerialDecoder,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    encode_body,
    encode_serial,
)
from hostlink.protocol.packet import Packet
from hostlink.protocol.schema import ProtocolError, load_schema, param_id, param_name
from hostlink.protocol.signing import KeyFileError, Signer, load_key_file

KEY = bytes(range(32))


def test_crc_check_value():
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc16_ccitt_false(b"") == 0xFFFF


@pytest.mark.parametrize(
    "raw, enc",
    [
        (b"", b"\x01"),
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    ],
)
def test_cobs_known_vectors(raw, enc):
    # Vectors from the COBS paper / Wikipedia examples.
    assert cobs_encode(raw) == enc
    assert cobs_decode(enc) == raw


def test_schema_basics():
    s = load_schema()
    assert s is load_schema()
    ping = s.message("PING")
    assert (ping.id, ping.payload_size, ping.dir, ping.state_changing) == (1, 4, "host", False)
    assert s.message(7).name == "MOVE_TO" and s.message(7).state_changing
    assert s.message("ESTOP").state_changing is False  # anyone may stop the arm
    assert s.message("TELEMETRY").payload_size == 80
    assert s.states["ESTOP"] == 6 and s.errors["NOT_AUTHORISED"] == 8
    assert all(m.id < 31 for m in s.messages)
    assert 0 <= s.layout_hash < 2**32
    with pytest.raises(ProtocolError):
        s.message("NOPE")


def test_layout_hash_changes_with_layout():
    s = load_schema()
    msgs = list(s.messages)
    ping = msgs[1]
    changed = sch.MessageSpec(
        ping.id, ping.name, (("nonce", "u16"),), False, "host", 2, ping._struct
    )
    msgs[1] = changed
    assert sch.compute_layout_hash(tuple(msgs), s.protocol_version) != s.layout_hash
    assert sch.compute_layout_hash(s.messages, s.protocol_version + 1) != s.layout_hash


def test_pack_checks_ranges_and_names():
    spec = load_schema().message("MOVE_TO")
    good = dict(x_um=-1, y_um=2, z_um=3, pitch_mdeg=0, duration_ms=0, speed_pct=255, flags=0)
    assert spec.unpack(spec.pack(good)) == good
    for bad in ({**good, "speed_pct": 256}, {**good, "x_um": 2**31}, {**good, "flags": -1},
                {**good, "extra": 1}, {k: v for k, v in good.items() if k != "z_um"},
                {**good, "x_um": 1.5}):
        with pytest.raises(ProtocolError):
            spec.pack(bad)
    with pytest.raises(ProtocolError):
        spec.unpack(b"\x00" * (spec.payload_size - 1))
    info = load_schema().message("INFO")
    assert isinstance(ProtocolError("x"), ValueError)
    f = {n: 0 for n, _ in info.fields} | {"arm_name": b"paper4dof", "arm_hash": b"\x01" * 8,
                                          "table_hash": b""}
    out = info.unpack(info.pack(f))
    assert out["arm_name"] == b"paper4dof".ljust(16, b"\0") and out["table_hash"] == bytes(8)


def test_params():
    assert param_id("node_id") == 1
    assert param_id("lower_mdeg", 2) == 0x102 and param_id("upper_mdeg[3]") == 0x113
    assert param_name(0x102) == "lower_mdeg[2]" and param_name(5) == "dry_run"
    for args in (("lower_mdeg",), ("lower_mdeg", 4), ("node_id", 0), ("nope",)):
        with pytest.raises(ProtocolError):
            param_id(*args)
    with pytest.raises(ProtocolError):
        param_name(0x999)


def test_serial_frame_exact_bytes():
    body = encode_body(Packet("PING", 0x10, 2, {"nonce": 0x01020304}))
    assert body[:8] == bytes([1, 0x10, 2, 0, 4, 3, 2, 1])
    assert int.from_bytes(body[8:], "little") == crc16_ccitt_false(body[:8])
    wire = encode_serial(Packet("PING", 0x10, 2, {"nonce": 0x01020304}))
    assert wire.endswith(b"\x00") and b"\x00" not in wire[:-1]


def test_serial_decoder_resync_and_counts():
    d = SerialDecoder(node=1)
    ping = encode_serial(Packet("PING", 1, 1, {"nonce": 9}))
    other = encode_serial(Packet("PING", 2, 5, {"nonce": 9}))
    bad_crc = bytearray(encode_body(Packet("PING", 3, 1, {"nonce": 9})))
    bad_crc[4] ^= 0x40
    stream = (b"\x13\x37garbage" + ping[3:] + ping + other + cobs_encode(bytes(bad_crc)) + b"\x00"
              + b"\x00\x00" + b"\x05" * (MAX_FRAME + 10) + b"\x00" + ping)
    got = []
    for i in range(0, len(stream), 7):  # arbitrary chunking
        got += d.feed(stream[i : i + 7])
    assert [p.seq for p in got] == [1, 1]
    assert d.frames_ok == 2
    assert d.errors["wrong_node"] == 1 and d.errors["bad_crc"] == 1
    assert d.errors["oversize"] == 1
    assert d.errors["bad_cobs"] + d.errors["bad_length"] + d.errors["bad_crc"] >= 2


def test_signed_serial_frame():
    sg = Signer(KEY, link_id=7, clock=lambda: 1000)
    wire = encode_serial(Packet("ARM", 4, 1, {}), signer=sg)
    pkt = SerialDecoder().feed(wire)[0]
    assert pkt.signed and pkt.link_id == 7 and pkt.timestamp == 1000
    pkt2 = SerialDecoder().feed(encode_serial(Packet("ARM", 5, 1, {}), signer=sg))[0]
    assert pkt2.timestamp == 1001  # same clock value: still strictly increasing
    body = encode_body(Packet("ARM", 4, 1, {}), signer=Signer(KEY, 7, clock=lambda: 1000))
    assert sg.verify(body[:4], body[4:17])
    assert not Signer(bytes(32)).verify(body[:4], body[4:17])


def test_pinned_signer_repeats_the_identical_frame():
    sg = Signer(KEY, link_id=1, clock=lambda: 500)
    pinned = sg.pinned()
    a = encode_serial(Packet("STOP", 9, 1, {}), signer=pinned)
    b = encode_serial(Packet("STOP", 9, 1, {}), signer=pinned)
    assert a == b  # a retry is byte-identical
    assert SerialDecoder().feed(a)[0].timestamp == 500
    c = encode_serial(Packet("STOP", 9, 1, {}), signer=sg)
    assert SerialDecoder().feed(c)[0].timestamp == 501  # the parent moved past it


def test_signer_hides_key_and_key_files(tmp_path):
    sg = Signer(KEY)
    assert KEY.hex() not in repr(sg) and "hidden" in repr(sg)
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex().upper() + "\n")
    assert load_key_file(raw) == KEY and load_key_file(hexf) == KEY
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    nothex = tmp_path / "nothex.key"
    nothex.write_text("zz" * 32)
    for p in (short, nothex, tmp_path / "missing.key"):
        with pytest.raises(KeyFileError) as e:
            load_key_file(p)
        assert KEY.hex() not in str(e.value)
    with pytest.raises(KeyFileError):
        Signer(b"short")


def test_can_ids_and_segments():
    assert can_id(3, 7) == 0x67 and split_can_id(0x67) == (3, 7)
    with pytest.raises(ProtocolError):
        can_id(64, 0)
    s = load_schema()
    assert segment_lengths(s.message("PING")) == ()
    assert segment_lengths(s.message("HEARTBEAT")) == ()  # one frame: seq + 7 bytes
    for m in s.messages:
        lengths = segment_lengths(m)
        assert sum(lengths) == (m.payload_size if lengths else 0)
        assert all(1 <= n <= 6 for n in lengths)
    frames = encode_can(Packet("MOVE_TO", 9, 2, dict(
        x_um=1, y_um=2, z_um=3, pitch_mdeg=4, duration_ms=5, speed_pct=6, flags=7)))
    assert [f[1][1] for f in frames] == [0, 1, 2, 3, 0x84]
    assert all(f[0] == 0x47 and f[1][0] == 9 for f in frames)


def test_can_decoder_errors_and_timeout():
    pkt = Packet("MOVE_TO", 9, 2, dict(
        x_um=1, y_um=2, z_um=3, pitch_mdeg=4, duration_ms=5, speed_pct=6, flags=7))
    frames = encode_can(pkt)
    d = CanDecoder()
    assert d.feed(*frames[0], now=0.0) is None
    assert d.feed(*frames[2], now=0.001) is None  # skipped segment 1
    assert d.errors["bad_segment"] == 1
    for a, data in frames[:-1]:
        d.feed(a, data, now=1.0)
    assert d.feed(*frames[-1], now=1.2) is None  # 200 ms later: dropped
    assert d.errors["timeout"] == 1
    got = [d.feed(a, data, now=2.0) for a, data in frames]
    assert got[-1] == pkt
    assert d.feed(can_id(2, 1), b"\x00\x01") is None and d.errors["bad_length"] == 1
    assert d.feed(can_id(2, 30), b"\x00") is None and d.errors["unknown_id"] == 1
    assert CanDecoder(node=1).feed(can_id(2, 1), b"\x00" * 5) is None


def test_signed_can():
    sg = Signer(KEY, link_id=2, clock=lambda: 55)
    frames = encode_can(Packet("ARM", 3, 1, {}), signer=sg)
    assert [f[0] for f in frames] == [0x3F, 0x3F, 0x3F, 0x25]
    d = CanDecoder()
    out = [d.feed(a, data, now=0.0) for a, data in frames]
    assert out[-1] == Packet("ARM", 3, 1, {}, True, 2, 55)


def _bitwise_cobs(raw: bytes) -> bytes:
    """COBS byte by byte, the reference for the run-by-run encoders."""
    out, code_at, code = bytearray([0]), 0, 1
    for i, b in enumerate(raw):
        if b == 0:
            out[code_at], code_at, code = code, len(out), 1
            out.append(0)
            continue
        out.append(b)
        code += 1
        if code == 0xFF:
            out[code_at], code_at, code = code, len(out), 1
            if i + 1 < len(raw):
                out.append(0)
    if code_at < len(out):
        out[code_at] = code
    return bytes(out)


def test_cobs_and_crc_agree_with_the_firmware_and_the_byte_by_byte_codec():
    import random

    from firmware_sim.firmware.link import cobs as fw_cobs
    from firmware_sim.firmware.link.crc16 import crc16_ccitt_false as fw_crc

    rng = random.Random(7)
    run = bytes(range(1, 255))  # 254 bytes: a full block
    cases = [run, run + b"\x00", run * 2, run * 2 + b"\x00", b"\x00" + run, run + b"\x00" + run, b"\x00" * 3]
    for _ in range(300):
        n = rng.choice([rng.randrange(0, 16), rng.randrange(240, 780)])
        zeros = rng.choice([0.0, 0.003, 0.3])
        cases.append(bytes(0 if rng.random() < zeros else rng.randrange(1, 256) for _ in range(n)))
    for raw in cases:
        enc = _bitwise_cobs(raw)
        assert cobs_encode(raw) == enc == fw_cobs.encode(bytearray(raw))
        assert cobs_decode(enc) == raw == fw_cobs.decode(enc)
        assert crc16_ccitt_false(raw) == fw_crc(raw)
    assert cobs_encode(run * 2) == b"\xff" + run + b"\xff" + run  # no empty block at the end
    assert cobs_encode(run + b"\x00") == b"\xff" + run + b"\x01\x01"


def test_schema_lookup_of_unknown_messages():
    s = load_schema()
    assert not s.has_message(250) and not s.has_message("NOPE") and not s.has_message(None)
    for bad in (250, "NOPE", None, [1]):
        with pytest.raises(ProtocolError, match="unknown message"):
            s.message(bad)
