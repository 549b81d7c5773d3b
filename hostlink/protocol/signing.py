"""Message signing, modelled on MAVLink 2 signing but with HMAC-SHA256.

Signature block (13 bytes, appended after the payload on serial; a SIGNATURE transfer on CAN):
``link_id u8 | timestamp u48 LE | first 6 bytes of HMAC-SHA256(key, signed_bytes)`` where
``signed_bytes = msg_id, seq, node, flags(bit0 set) | payload | link_id | timestamp``.
The firmware accepts a state-changing message only if the signature matches and its timestamp
is newer than the last one it accepted on that link id, so a recorded frame cannot be replayed.
"""

from __future__ import annotations

import hashlib
import hmac
import threading
import time
from collections.abc import Callable
from pathlib import Path

from hostlink.protocol.schema import SIG_LEN, ProtocolError

KEY_LEN = 32
TIMESTAMP_MAX = (1 << 48) - 1
# MAVLink's epoch: 2015-01-01T00:00:00Z; timestamps count 10 us units from it.
EPOCH_2015_S = 1420070400


class KeyFileError(ProtocolError):
    """A key file that cannot be used (missing, wrong size, not hex). Never shows the key."""


def wall_clock_timestamp() -> int:
    """Now, in MAVLink signing units: 10 us since 2015-01-01 UTC."""
    return int((time.time() - EPOCH_2015_S) * 100_000)


def signature(key: bytes, signed_bytes: bytes) -> bytes:
    return hmac.new(key, signed_bytes, hashlib.sha256).digest()[:SIG_LEN]


def block_prefix(link_id: int, timestamp: int) -> bytes:
    """The first 7 bytes of the block: link id and timestamp (both covered by the HMAC)."""
    return bytes([link_id]) + timestamp.to_bytes(6, "little")


class Signer:
    """Signs outgoing frames with a 32-byte key; timestamps strictly increase per Signer.

    ``clock`` returns the current time in 10 us units (default: since 2015-01-01, like
    MAVLink); a host without a trusted clock may pass any monotonic counter. Two frames
    signed in the same 10 us get consecutive timestamps. The key never shows in ``repr``.
    """

    def __init__(
        self, key: bytes, link_id: int = 0, clock: Callable[[], int] = wall_clock_timestamp
    ) -> None:
        if not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN:
            raise KeyFileError(f"a signing key is {KEY_LEN} bytes")
        if not 0 <= link_id <= 0xFF:
            raise ProtocolError(f"link_id {link_id} is outside 0..255")
        self._key = bytes(key)
        self.link_id = link_id
        self._clock = clock
        self._last = -1
        self._lock = threading.Lock()
        self._fixed: int | None = None  # set by pinned(): every frame gets this timestamp

    def __repr__(self) -> str:
        return f"Signer(key=<hidden>, link_id={self.link_id})"

    def next_timestamp(self) -> int:
        if self._fixed is not None:
            return self._fixed
        with self._lock:
            ts = max(int(self._clock()), self._last + 1)
            if ts > TIMESTAMP_MAX:
                raise ProtocolError("signing timestamp overflowed 48 bits")
            self._last = ts
            return ts

    def sign(self, head: bytes, timestamp: int | None = None) -> bytes:
        """The 13-byte block for ``head`` (msg_id, seq, node, flags | payload)."""
        ts = self.next_timestamp() if timestamp is None else timestamp
        prefix = block_prefix(self.link_id, ts)
        return prefix + signature(self._key, head + prefix)

    def pinned(self, timestamp: int | None = None) -> Signer:
        """A signer that always uses one timestamp (default: the next one): use it for every
        retransmission of one command, so a retry is the identical frame and the firmware's
        duplicate cache answers it instead of executing it again (docs/PROTOCOL.md 4.3)."""
        ts = self.next_timestamp() if timestamp is None else timestamp
        if not 0 <= ts <= TIMESTAMP_MAX:
            raise ProtocolError(f"timestamp {ts} does not fit 48 bits")
        fixed = Signer(self._key, self.link_id)
        fixed._fixed = ts
        return fixed

    def verify(self, head: bytes, block: bytes) -> bool:
        """Check a block made with this key (tests and tools; the firmware has its own)."""
        if len(block) != 13:
            return False
        return hmac.compare_digest(signature(self._key, head + block[:7]), block[7:])


def load_key_file(path: str | Path) -> bytes:
    """A 32-byte key from a file: 32 raw bytes, or 64 hex digits (whitespace ignored)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise KeyFileError(f"cannot read key file {p}: {e.strerror}") from None
    if len(data) == KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            raise KeyFileError(f"key file {p}: 64 characters but not hex digits") from None
    raise KeyFileError(
        f"key file {p}: {len(data)} bytes; expected {KEY_LEN} raw bytes or {2 * KEY_LEN} hex digits"
    )
