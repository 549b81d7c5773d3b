"""A received frame, transport independent (serial and CAN links both produce it)."""


class Frame:
    """One decoded message as the link layer hands it to the application.

    ``payload`` is raw (decode with codec.unpack). For a signed frame, ``signed_bytes`` is
    what the HMAC covers (msg_id, seq, node, flags | payload | link_id | timestamp) and
    ``signature`` the 6 received bytes; for an unsigned frame both are b"".

    ``reject`` is 0 for a frame the link accepted. A frame the link rejected although its
    header is intact and addressed to this node (an unknown id, a wrong length, reserved
    flag bits) is still handed up with ``reject`` set to the NACK error code the
    application answers with (P.ERR_UNKNOWN_MESSAGE / P.ERR_BAD_LENGTH) and ``detail`` to
    the NACK detail (the reserved flags, or the received payload length); its payload is
    empty. The link has already counted it by reason; the application only answers it.
    """

    __slots__ = (
        "msg_id", "seq", "node", "flags", "payload",
        "link_id", "timestamp", "signature", "signed_bytes", "reject", "detail",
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
        reject: int = 0,
        detail: int = 0,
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
        self.reject = reject
        self.detail = detail

    @property
    def signed(self) -> bool:
        return (self.flags & 0x01) != 0

    def __repr__(self) -> str:
        return (
            f"Frame(msg_id={self.msg_id}, seq={self.seq}, node={self.node}, "
            f"flags={self.flags}, payload={self.payload.hex()}, link_id={self.link_id}, "
            f"timestamp={self.timestamp}, reject={self.reject})"
        )
