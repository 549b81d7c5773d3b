"""Transport rules (framing, timeouts, counters, capture logs, simulated time), each backend."""

from __future__ import annotations

import time

import pytest
from fake_sitl import FakeSitl

from hostlink.client import ArmClient
from hostlink.errors import ArmLinkError, ArmNack, ArmTimeoutError
from hostlink.protocol.framing import encode_serial
from hostlink.protocol.packet import Packet
from hostlink.transports import open_transport, read_capture, split_url
from hostlink.transports.sim import SimCanTransport, SimSerialTransport, parse_sim_options

PING = Packet("PING", 9, 1, {"nonce": 0xDEADBEEF})


def test_url_factory_picks_backend_by_scheme() -> None:
    assert split_url("serial:/dev/ttyUSB0") == ("serial", "/dev/ttyUSB0")
    assert split_url("/dev/pts/3") == ("serial", "/dev/pts/3")
    assert split_url("socket://127.0.0.1:5760") == ("serial", "socket://127.0.0.1:5760")
    assert split_url("can:slcan:socket://127.0.0.1:1") == ("can", "slcan:socket://127.0.0.1:1")
    with pytest.raises(ValueError, match="unknown link URL"):
        split_url("usb:thing")
    with pytest.raises(ValueError, match="CAN:INTERFACE:CHANNEL|can:INTERFACE:CHANNEL"):
        open_transport("can:virtual")
    with pytest.raises(ArmLinkError, match="cannot open serial port"):
        open_transport("serial:/dev/does-not-exist-42")


def test_sim_options_are_typed_and_checked() -> None:
    opts = parse_sim_options({"plant": "physics", "seed": "3", "nodes": "1,2", "dry_run": "1"})
    assert opts == {"plant": "physics", "seed": 3, "nodes": (1, 2), "dry_run": True}
    with pytest.raises(ValueError, match="unknown sim option"):
        parse_sim_options({"plnat": "physics"})
    with pytest.raises(ValueError, match="integer"):
        parse_sim_options({"seed": "x"})


def test_loop_serial_round_trips_packets_and_counts_garbage(tmp_path) -> None:
    log = tmp_path / "cap.txt"
    with open_transport("serial:loop://", log=log) as t:
        t.send(PING)
        got = t.recv(0.5)
        assert got == PING
        frame = encode_serial(PING)
        bad = bytearray(frame)
        bad[3] ^= 0x40  # a flipped bit inside the COBS body: CRC fails
        t.write_raw(bytes(bad) + b"\x11\x22\x00" + frame)  # garbage, then a good frame
        assert t.recv(0.5) == PING  # resynchronised on the delimiter
        assert t.stats.decode_errors == 2
        assert t.stats.tx_packets == 1 and t.stats.rx_packets == 2
    rows = read_capture(log)
    tx = b"".join(d for _, direction, d in rows if direction == "TX")
    rx = b"".join(d for _, direction, d in rows if direction == "RX")
    assert tx == rx == frame + bytes(bad) + b"\x11\x22\x00" + frame
    assert all(t2 >= t1 for (t1, _, _), (t2, _, _) in zip(rows, rows[1:], strict=False))


def test_real_serial_timeout_is_wall_time() -> None:
    with open_transport("serial:loop://") as t:
        t0 = time.monotonic()
        assert t.recv(0.15) is None
        waited = time.monotonic() - t0
    assert 0.14 <= waited < 0.4


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_virtual_can_segments_and_reassembles(tmp_path, suffix) -> None:
    log = tmp_path / f"traffic{suffix}"
    a = open_transport(f"can:virtual:tt_seg{suffix}", log=log)
    b = open_transport(f"can:virtual:tt_seg{suffix}")
    try:
        move = Packet("MOVE_TO", 7, 2, dict(x_um=-1, y_um=2, z_um=3, pitch_mdeg=4, duration_ms=5, speed_pct=6, flags=1))
        a.send(move)
        assert b.recv(0.5) == move
        assert a.stats.tx_frames == b.stats.rx_frames > 1  # 26 payload bytes need segments
        a.send_frame(0x7FF, b"\x00")  # msg id 31 of node 63 with a bad length: counted, dropped
        assert b.recv(0.05) is None
        assert b.stats.decode_errors >= 1
    finally:
        a.close()
        b.close()
    import can

    logged = list(can.LogReader(str(log)))
    assert len(logged) == a.stats.tx_frames


def test_sim_read_advances_simulated_time_not_wall_time() -> None:
    fake = FakeSitl()
    t = SimSerialTransport(fake)
    t0 = time.monotonic()
    assert t.recv(5.0) is None  # five simulated seconds of silence
    assert time.monotonic() - t0 < 2.0
    assert fake.now_us == 5_000_000
    t.send(PING)
    pong = t.recv(1.0)
    assert pong.name == "PONG" and pong.fields["nonce"] == 0xDEADBEEF
    assert fake.now_us == 5_001_000  # answered on the next tick, and no later


def test_sim_can_link_with_fake_bus() -> None:
    fake = FakeSitl(node_id=3, link="can")
    t = SimCanTransport(fake)
    t.send(Packet("PING", 1, 3, {"nonce": 5}))
    pong = t.recv(0.1)
    assert pong.name == "PONG" and pong.node == 3


def test_client_retry_reuses_seq_and_executes_once() -> None:
    fake = FakeSitl()
    fake.drop_next = 2  # the first two answers are lost
    with ArmClient(transport=SimSerialTransport(fake), timeout_s=0.05, retries=2) as c:
        ack = c.arm()
        assert ack.attempts == 3
        assert fake.executed.count(("ARM", ack.seq)) == 1
        assert [n for n, _ in fake.executed] == ["ARM"]
        fake.drop_next = 3
        with pytest.raises(ArmTimeoutError, match="after 3 attempt"):
            c.disarm()
        assert c.retried == 4


def test_client_heartbeat_runs_in_simulated_time() -> None:
    fake = FakeSitl()
    with ArmClient(transport=SimSerialTransport(fake), heartbeat_s=0.1) as c:
        c.sleep(1.0)
    assert 9 <= fake.heartbeats <= 11


def test_client_heartbeat_thread_on_a_real_link() -> None:
    # a real (loop://) link: the background thread sends; the loop brings them back to us
    with ArmClient("serial:loop://", heartbeat_s=0.02, timeout_s=0.05, retries=0) as c:
        time.sleep(0.3)
        sent = c.transport.stats.tx_packets
    assert sent >= 8


def test_client_nack_and_telemetry_over_fake() -> None:
    fake = FakeSitl(telemetry_hz=50)
    with ArmClient(transport=SimSerialTransport(fake)) as c:
        with pytest.raises(ArmNack) as exc:
            c.move_to((0.5, 0.0, 0.1))
        assert exc.value.error_name == "UNREACHABLE" and exc.value.detail == 7
        seen = []
        c.on_telemetry(seen.append)
        got = list(c.telemetry(count=5))
        assert len(got) == 5 and len(seen) >= 5
        assert [round(t.time_s - got[0].time_s, 3) for t in got] == [0.0, 0.02, 0.04, 0.06, 0.08]
        assert got[0].tip_m == (0.2, 0.0, 0.1)
