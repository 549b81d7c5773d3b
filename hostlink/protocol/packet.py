"""A decoded (or to-be-encoded) protocol message, transport independent."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Packet:
    name: str  # message name from messages.toml, e.g. "PING"
    seq: int  # u8 sequence number; a retry reuses it
    node: int  # firmware node the frame is to (host -> fw) or from (fw -> host); 0 = broadcast
    fields: dict = field(default_factory=dict)
    signed: bool = False
    link_id: int = 0
    timestamp: int = 0  # u48, signing timestamp (10 us units since 2015-01-01 by default)
