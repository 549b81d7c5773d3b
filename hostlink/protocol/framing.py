"""Serial framing, host side: header | payload | [signature block] | CRC-16, COBS, 0x00.

Frame body (before COBS), all little-endian:
``msg_id u8 | seq u8 | node u8 | flags u8 | payload | [block 13 if flags bit0] | crc u16``.
The CRC is CRC-16/CCITT-FALSE over every preceding body byte. The body is COBS-encoded and
followed by one 0x00 delimiter; a receiver resynchronises at the next 0x00 after garbage.
"""

from __future__ import annotations

import binascii
import struct

from hostlink.protocol.packet import Packet
from hostlink.protocol.schema import (
    CRC_SIZE,
    FRAME_FLAG_SIGNED,
    HEADER_SIZE,
    MAX_NODE_ID,
    SIG_BLOCK_SIZE,
    ProtocolError,
    load_schema,
)
from hostlink.protocol.signing import Signer

MAX_FRAME = load_schema().max_frame
# COBS adds one byte per started 254-byte block; plus nothing for the delimiter itself.
MAX_ENCODED = MAX_FRAME + (MAX_FRAME + 253) // 254

ERROR_REASONS = (
    "bad_cobs",
    "bad_crc",
    "bad_length",
    "bad_flags",
    "oversize",
    "unknown_id",
    "wrong_node",
)


def crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0; '123456789' -> 0x29B1.
    ``binascii.crc_hqx`` is exactly this CRC (the XMODEM one, here with init 0xFFFF), in C."""
    return binascii.crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    """COBS without the delimiter: each run between zeros becomes blocks of at most 254
    bytes led by their length + 1; a full 254-byte block implies no zero after it, so a
    run of a multiple of 254 bytes is followed by an empty block (code 1) unless it ends
    the data."""
    out = bytearray()
    runs = bytes(data).split(b"\x00")
    last = len(runs) - 1
    for index, run in enumerate(runs):
        start, n = 0, len(run)
        while n - start >= 254:
            out.append(0xFF)
            out += run[start : start + 254]
            start += 254
        if start < n or not n or index < last:
            out.append(n - start + 1)
            out += run[start:]
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of ``cobs_encode`` (no delimiter); ProtocolError on a malformed block."""
    if 0 in data:
        raise ProtocolError("zero byte inside a COBS block")
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if i + code > n:
            raise ProtocolError("bad COBS block")
        out += data[i + 1 : i + code]
        i += code
        if code < 0xFF and i < n:
            out.append(0)
    return bytes(out)


def encode_body(packet: Packet, signer: Signer | None = None) -> bytes:
    """The frame body with CRC, before COBS."""
    schema = load_schema()
    spec = schema.message(packet.name)
    if not 0 <= packet.seq <= 0xFF:
        raise ProtocolError(f"seq {packet.seq} is outside 0..255")
    if not 0 <= packet.node <= MAX_NODE_ID:
        raise ProtocolError(f"node {packet.node} is outside 0..{MAX_NODE_ID}")
    payload = spec.pack(packet.fields)
    flags = FRAME_FLAG_SIGNED if signer is not None else 0
    head = bytes([spec.id, packet.seq, packet.node, flags]) + payload
    if signer is not None:
        head += signer.sign(head)
    return head + struct.pack("<H", crc16_ccitt_false(head))


def encode_serial(packet: Packet, signer: Signer | None = None) -> bytes:
    """One wire frame: COBS(body) + 0x00."""
    return cobs_encode(encode_body(packet, signer)) + b"\x00"


class SerialDecoder:
    """Stream decoder: feed any chunks of bytes, get whole Packets back.

    ``node``: accept only frames for/from this node (and broadcast 0); None accepts all.
    Every rejected frame is counted once in ``errors[reason]``; empty frames (two 0x00 in a
    row, used to flush a line) are not errors.
    """

    def __init__(self, node: int | None = None) -> None:
        self.node = node
        self.errors: dict[str, int] = dict.fromkeys(ERROR_REASONS, 0)
        self.frames_ok = 0
        self._buf = bytearray()
        self._discarding = False  # an oversize run: drop bytes until the next delimiter

    @property
    def error_total(self) -> int:
        return sum(self.errors.values())

    def feed(self, data: bytes) -> list[Packet]:
        out: list[Packet] = []
        start = 0
        while True:
            end = data.find(b"\x00", start)
            if end < 0:
                self._append(data[start:])
                return out
            self._append(data[start:end])
            if self._discarding:
                self._discarding = False
            elif self._buf:
                pkt = self._decode(bytes(self._buf))
                if pkt is not None:
                    out.append(pkt)
            self._buf.clear()
            start = end + 1

    def _append(self, chunk: bytes) -> None:
        if self._discarding or not chunk:
            return
        if len(self._buf) + len(chunk) > MAX_ENCODED:
            self.errors["oversize"] += 1
            self._discarding = True
            self._buf.clear()
            return
        self._buf += chunk

    def _decode(self, encoded: bytes) -> Packet | None:
        try:
            body = cobs_decode(encoded)
        except ProtocolError:
            self.errors["bad_cobs"] += 1
            return None
        reason, pkt = decode_body(body, self.node)
        if reason:
            self.errors[reason] += 1
            return None
        self.frames_ok += 1
        return pkt


def decode_body(body: bytes, node: int | None = None) -> tuple[str, Packet | None]:
    """(reason, None) for a rejected body, ("", Packet) for a good one."""
    if len(body) > MAX_FRAME:
        return "oversize", None
    if len(body) < HEADER_SIZE + CRC_SIZE:
        return "bad_length", None
    if crc16_ccitt_false(body[:-CRC_SIZE]) != int.from_bytes(body[-CRC_SIZE:], "little"):
        return "bad_crc", None
    msg_id, seq, frame_node, flags = body[0], body[1], body[2], body[3]
    schema = load_schema()
    if not schema.has_message(msg_id):
        return "unknown_id", None
    if flags & ~FRAME_FLAG_SIGNED:
        return "bad_flags", None
    if node is not None and frame_node not in (node, 0):
        return "wrong_node", None
    spec = schema.message(msg_id)
    signed = bool(flags & FRAME_FLAG_SIGNED)
    expected = HEADER_SIZE + spec.payload_size + (SIG_BLOCK_SIZE if signed else 0) + CRC_SIZE
    if len(body) != expected:
        return "bad_length", None
    payload = body[HEADER_SIZE : HEADER_SIZE + spec.payload_size]
    link_id = timestamp = 0
    if signed:
        block = body[HEADER_SIZE + spec.payload_size : -CRC_SIZE]
        link_id = block[0]
        timestamp = int.from_bytes(block[1:7], "little")
    return "", Packet(
        name=spec.name,
        seq=seq,
        node=frame_node,
        fields=spec.unpack(payload),
        signed=signed,
        link_id=link_id,
        timestamp=timestamp,
    )
