"""A received frame, transport independent (serial and CAN links both produce it)."""


class Frame:
    """One decoded message as the link layer hands it to the application.

    ``payload`` is raw (decode with codec.unpack). For a signed frame, ``signed_bytes`` is
    what the HMAC covers (msg_id, seq, node, flags | payload | link_id | timestamp) and
    ``signature`` the 6 received bytes; for an unsigned frame both are b"".
    """

    __slots__ = (
        "msg_id", "seq", "node", "flags", "payload",
        "link_id", "timestamp", "signature", "signed_bytes",
    )

    def __init__(
        self,
        msg_id: int,
        seq: int,
        node: int,
        flags: int,
        payload: bytes,
        link_id: int = 0,
        timestamp: int = 0,
        signature: bytes = b"",
        signed_bytes: bytes = b"",
    ) -> None:
        self.msg_id = msg_id
        self.seq = seq
        self.node = node
        self.flags = flags
        self.payload = payload
        self.link_id = link_id
        self.timestamp = timestamp
        self.signature = signature
        self.signed_bytes = signed_bytes

    @property
    def signed(self) -> bool:
        return (self.flags & 0x01) != 0

    def __repr__(self) -> str:
        return (
            f"Frame(msg_id={self.msg_id}, seq={self.seq}, node={self.node}, "
            f"flags={self.flags}, payload={self.payload.hex()}, link_id={self.link_id}, "
            f"timestamp={self.timestamp})"
        )
