"""CAN 2.0A mapping, host side.

11-bit identifier = (node << 5) | msg_id (ODrive CAN Simple style); data byte 0 = seq.
- Single frame when 1 + payload <= 8: ``seq | payload`` (DLC = 1 + payload size exactly).
- Otherwise a segmented transfer: each frame is ``seq | seg_hdr | segment bytes`` with
  ``seg_hdr = index (bits 0..5) | last (bit 7)``, bit 6 reserved 0. The segment boundaries
  are fixed per message by ``segment_plan`` (whole fields per segment where a field fits in
  6 bytes) so the DBC can describe each segment as a multiplexed group of signals.
- A signed message is preceded by a SIGNATURE transfer on msg id 31 of the same node with the
  same seq: 3 segments ``signed_msg_id u8, link_id u8 | timestamp u48 | signature 6 bytes``.
  The HMAC covers the same canonical bytes as on serial (``msg_id, seq, node, 0x01 | payload |
  link_id | timestamp``), so one key and one verify routine serve both transports.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from hostlink.protocol.packet import Packet
from hostlink.protocol.schema import (
    FRAME_FLAG_SIGNED,
    MAX_MSG_ID,
    MAX_NODE_ID,
    MessageSpec,
    ProtocolError,
    load_schema,
    type_size,
)
from hostlink.protocol.signing import Signer

CAN_DLC_MAX = 8
SEG_DATA_MAX = CAN_DLC_MAX - 2  # seq + seg_hdr
SEG_LAST = 0x80
SEG_INDEX_MASK = 0x3F
SEG_RESERVED = 0x40
SIGNATURE_MSG_ID = load_schema().can_signature_msg_id
SIGNATURE_FIELDS = (("signed_msg_id", "u8"), ("link_id", "u8"), ("timestamp", "u48"),
                    ("signature", "bytes6"))

ERROR_REASONS = ("bad_length", "unknown_id", "wrong_node", "bad_segment", "timeout",
                 "orphan_signature")


def can_id(node: int, msg_id: int) -> int:
    if not 0 <= node <= MAX_NODE_ID or not 0 <= msg_id <= MAX_MSG_ID:
        raise ProtocolError(f"node {node} / msg id {msg_id} do not fit an 11-bit CAN id")
    return (node << 5) | msg_id


def split_can_id(arbitration_id: int) -> tuple[int, int]:
    """(node, msg_id) of an 11-bit identifier."""
    if not 0 <= arbitration_id <= 0x7FF:
        raise ProtocolError(f"CAN id {arbitration_id:#x} is not an 11-bit id")
    return arbitration_id >> 5, arbitration_id & 0x1F


@dataclass(frozen=True)
class SegmentItem:
    """One signal of a segment: a whole field, or one piece of a field longer than 6 bytes."""

    signal: str  # DBC signal name (field name, or field_pK for piece K)
    field: str
    ftype: str
    offset: int  # byte offset in the payload
    size: int
    piece: int | None  # None for a whole field


def _size(ftype: str) -> int:
    return 6 if ftype == "u48" else type_size(ftype)


def segment_plan(fields: tuple[tuple[str, str], ...]) -> list[list[SegmentItem]]:
    """Split a payload into CAN segments of <= 6 bytes, contiguous, whole fields where possible.

    A field of <= 6 bytes that does not fit in the current segment starts the next one; a
    longer field (bytesN, u64) is cut in pieces that fill segments. Segments are contiguous
    slices of the payload, so reassembly is concatenation.
    """
    segs: list[list[SegmentItem]] = []
    cur: list[SegmentItem] = []
    used = 0
    offset = 0
    for fname, ftype in fields:
        size = _size(ftype)
        if size <= SEG_DATA_MAX:
            if used + size > SEG_DATA_MAX:
                segs.append(cur)
                cur, used = [], 0
            cur.append(SegmentItem(fname, fname, ftype, offset, size, None))
            used += size
            offset += size
            continue
        left, piece = size, 0
        while left:
            if used == SEG_DATA_MAX:
                segs.append(cur)
                cur, used = [], 0
            n = min(left, SEG_DATA_MAX - used)
            cur.append(SegmentItem(f"{fname}_p{piece}", fname, ftype, offset, n, piece))
            used += n
            offset += n
            left -= n
            piece += 1
    if cur:
        segs.append(cur)
    return segs


def segment_lengths(spec: MessageSpec) -> tuple[int, ...]:
    """Bytes per segment of a segmented message; () when it travels in a single frame."""
    if 1 + spec.payload_size <= CAN_DLC_MAX:
        return ()
    return tuple(sum(i.size for i in seg) for seg in segment_plan(spec.fields))


SIGNATURE_SEGMENTS = tuple(sum(i.size for i in seg) for seg in segment_plan(SIGNATURE_FIELDS))


def _segment_frames(arb: int, seq: int, data: bytes, lengths: tuple[int, ...]) -> list:
    frames = []
    pos = 0
    for idx, n in enumerate(lengths):
        hdr = idx | (SEG_LAST if idx == len(lengths) - 1 else 0)
        frames.append((arb, bytes([seq, hdr]) + data[pos : pos + n]))
        pos += n
    return frames


def signed_bytes(msg_id: int, seq: int, node: int, payload: bytes, prefix: bytes) -> bytes:
    """What a signature covers, on every transport (prefix = link_id + timestamp)."""
    return bytes([msg_id, seq, node, FRAME_FLAG_SIGNED]) + payload + prefix


def encode_can(packet: Packet, signer: Signer | None = None) -> list[tuple[int, bytes]]:
    """The (arbitration_id, data) frames of one message, in send order."""
    spec = load_schema().message(packet.name)
    if not 0 <= packet.seq <= 0xFF:
        raise ProtocolError(f"seq {packet.seq} is outside 0..255")
    arb = can_id(packet.node, spec.id)
    payload = spec.pack(packet.fields)
    frames: list[tuple[int, bytes]] = []
    if signer is not None:
        head = bytes([spec.id, packet.seq, packet.node, FRAME_FLAG_SIGNED]) + payload
        block = signer.sign(head)
        sig_payload = bytes([spec.id]) + block
        frames += _segment_frames(
            can_id(packet.node, SIGNATURE_MSG_ID), packet.seq, sig_payload, SIGNATURE_SEGMENTS
        )
    lengths = segment_lengths(spec)
    if not lengths:
        frames.append((arb, bytes([packet.seq]) + payload))
    else:
        frames += _segment_frames(arb, packet.seq, payload, lengths)
    return frames


@dataclass
class _Partial:
    seq: int
    next_index: int
    data: bytearray
    started: float


class CanDecoder:
    """Reassembles CAN frames into Packets; one partial transfer per CAN id.

    ``node``: accept only this node (and 0); None accepts every node. ``timeout_s`` drops a
    segmented transfer that is not completed in time. Rejections are counted in ``errors``.
    """

    def __init__(self, node: int | None = None, timeout_s: float | None = None) -> None:
        schema = load_schema()
        self.node = node
        self.timeout_s = schema.can_segment_timeout_ms / 1000 if timeout_s is None else timeout_s
        self.errors: dict[str, int] = dict.fromkeys(ERROR_REASONS, 0)
        self.frames_ok = 0
        self._partials: dict[int, _Partial] = {}
        self._pending_sig: dict[int, tuple[int, bytes, float]] = {}  # node -> (seq, 14 B, t)

    @property
    def error_total(self) -> int:
        return sum(self.errors.values())

    def feed(self, arbitration_id: int, data: bytes, now: float | None = None) -> Packet | None:
        now = time.monotonic() if now is None else now
        self._expire(now)
        if not 0 <= arbitration_id <= 0x7FF:
            self.errors["unknown_id"] += 1
            return None
        node, msg_id = split_can_id(arbitration_id)
        if self.node is not None and node not in (self.node, 0):
            self.errors["wrong_node"] += 1
            return None
        data = bytes(data)
        if msg_id == SIGNATURE_MSG_ID:
            sig = self._segmented(arbitration_id, data, SIGNATURE_SEGMENTS, now)
            if sig is not None:
                if node in self._pending_sig:
                    self.errors["orphan_signature"] += 1
                self._pending_sig[node] = (data[0], sig, now)
            return None
        schema = load_schema()
        if not schema.has_message(msg_id):
            self.errors["unknown_id"] += 1
            return None
        spec = schema.message(msg_id)
        lengths = segment_lengths(spec)
        if not lengths:
            if len(data) != 1 + spec.payload_size:
                self.errors["bad_length"] += 1
                return None
            payload = data[1:]
        else:
            got = self._segmented(arbitration_id, data, lengths, now)
            if got is None:
                return None
            payload = got
        seq = data[0]
        signed, link_id, timestamp = False, 0, 0
        pending = self._pending_sig.pop(node, None)
        if pending is not None:
            pseq, sig, _ = pending
            if pseq == seq and sig[0] == msg_id:
                signed, link_id = True, sig[1]
                timestamp = int.from_bytes(sig[2:8], "little")
            else:
                self.errors["orphan_signature"] += 1
        self.frames_ok += 1
        return Packet(spec.name, seq, node, spec.unpack(payload), signed, link_id, timestamp)

    def _segmented(
        self, arb: int, data: bytes, lengths: tuple[int, ...], now: float
    ) -> bytes | None:
        """Feed one segment; the whole payload when this was the last one."""
        if len(data) < 2:
            self.errors["bad_length"] += 1
            return None
        seq, hdr = data[0], data[1]
        idx, last = hdr & SEG_INDEX_MASK, bool(hdr & SEG_LAST)
        if hdr & SEG_RESERVED or idx >= len(lengths) or last != (idx == len(lengths) - 1):
            self.errors["bad_segment"] += 1
            self._partials.pop(arb, None)
            return None
        if len(data) != 2 + lengths[idx]:
            self.errors["bad_length"] += 1
            self._partials.pop(arb, None)
            return None
        part = self._partials.get(arb)
        if idx == 0:
            if part is not None:
                self.errors["bad_segment"] += 1  # the previous transfer never finished
            part = _Partial(seq, 0, bytearray(), now)
            self._partials[arb] = part
        elif part is None or part.seq != seq or part.next_index != idx:
            self.errors["bad_segment"] += 1
            self._partials.pop(arb, None)
            return None
        part.data += data[2:]
        part.next_index += 1
        if last:
            del self._partials[arb]
            return bytes(part.data)
        return None

    def _expire(self, now: float) -> None:
        for arb in [a for a, p in self._partials.items() if now - p.started > self.timeout_s]:
            del self._partials[arb]
            self.errors["timeout"] += 1
        for node in [n for n, s in self._pending_sig.items() if now - s[2] > self.timeout_s]:
            del self._pending_sig[node]
            self.errors["orphan_signature"] += 1
