"""COBS (Consistent Overhead Byte Stuffing), byte by byte as firmware does it.

``encode`` never emits 0x00, so the link can use 0x00 as the frame delimiter; ``decode``
returns None for a malformed run instead of raising (the link counts it as bad_cobs).
"""


def encode(data: bytes) -> bytes:
    out = bytearray(1)
    code_at = 0
    code = 1
    n = len(data)
    i = 0
    while i < n:
        b = data[i]
        i += 1
        if b == 0:
            out[code_at] = code
            code_at = len(out)
            out.append(0)
            code = 1
            continue
        out.append(b)
        code += 1
        if code == 0xFF:
            out[code_at] = code
            code_at = len(out)
            code = 1
            if i < n:  # a full block at the very end needs no empty block after it
                out.append(0)
    if code_at < len(out):
        out[code_at] = code
    return bytes(out)


def decode_into(src: bytes | bytearray | memoryview, n: int, dst: bytearray) -> int:
    """Decode ``src[:n]`` into ``dst`` (cleared first); decoded length, or -1 if malformed."""
    dst.clear()
    i = 0
    while i < n:
        code = src[i]
        if code == 0 or i + code > n:
            return -1
        j = i + 1
        end = i + code
        while j < end:
            b = src[j]
            if b == 0:
                return -1
            dst.append(b)
            j += 1
        i = end
        if code < 0xFF and i < n:
            dst.append(0)
    return len(dst)


def decode(data: bytes) -> bytes | None:
    out = bytearray()
    if decode_into(data, len(data), out) < 0:
        return None
    return bytes(out)
