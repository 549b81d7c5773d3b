"""COBS (Consistent Overhead Byte Stuffing), as firmware does it.

``encode`` never emits 0x00, so the link can use 0x00 as the frame delimiter; ``decode``
returns None for a malformed run instead of raising (the link counts it as bad_cobs).
"""


def encode(data: bytes | bytearray) -> bytes:
    """Run by run, as a C encoder with memchr and memcpy does it: each run between zeros
    goes out in blocks of at most 254 bytes led by their length + 1; a full 254-byte block
    implies no zero after it, so a run of a multiple of 254 bytes is followed by an empty
    block (code 1) unless it ends the data."""
    out = bytearray()
    n = len(data)
    start = 0
    while True:
        zero = data.find(0, start)  # memchr
        end = n if zero < 0 else zero
        run_start = start
        while end - start >= 254:
            out.append(0xFF)
            out += data[start : start + 254]  # memcpy
            start += 254
        if zero >= 0 or start < end or run_start == end:
            out.append(end - start + 1)
            out += data[start:end]
        if zero < 0:
            return bytes(out)
        start = zero + 1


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
