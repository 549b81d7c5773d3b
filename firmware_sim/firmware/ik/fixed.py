"""Integer primitives with the semantics of C on a 32-bit MCU (int32_t / int64_t).

Every helper here has a line-for-line twin in the generated C (``ik_net/c_twin``), so the
Python firmware and the compiled C agree bit for bit:

- ``div_trunc``: C99 division truncates toward zero; Python's ``//`` floors. Only this
  helper divides, and only non-negative operands reach ``//``.
- ``round_shift``: round-to-nearest (half up) arithmetic right shift, ``(x + 2^(s-1)) >> s``.
  C99 leaves ``>>`` of a negative signed value implementation-defined; GCC, Clang and
  arm-none-eabi-gcc define it as arithmetic (sign-extending), which is what Python's ``>>``
  does on ints.
- ``sat16`` / ``sat32``: saturation to int16 / int32, as CMSIS ``__SSAT``.

Callers keep every intermediate inside int64 (the exporter and tests check the ranges).
"""

from __future__ import annotations

INT16_MIN = -32768
INT16_MAX = 32767
INT32_MIN = -2147483648
INT32_MAX = 2147483647
UINT32_MASK = 0xFFFFFFFF


def sat(x: int, lo: int, hi: int) -> int:
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def sat16(x: int) -> int:
    return sat(x, INT16_MIN, INT16_MAX)


def sat32(x: int) -> int:
    return sat(x, INT32_MIN, INT32_MAX)


def div_trunc(num: int, den: int) -> int:
    """C99 ``num / den`` on signed integers: the quotient truncated toward zero (den != 0)."""
    q = (num if num >= 0 else -num) // (den if den >= 0 else -den)
    return q if (num >= 0) == (den >= 0) else -q


def div_round(num: int, den: int) -> int:
    """``num / den`` rounded to nearest, ties away from zero (den != 0), via div_trunc."""
    if (num >= 0) == (den >= 0):
        return div_trunc(2 * num + den, 2 * den)
    return div_trunc(2 * num - den, 2 * den)


def round_shift(x: int, shift: int) -> int:
    """``x / 2^shift`` rounded to nearest, ties up (shift >= 0): ``(x + 2^(shift-1)) >> shift``."""
    if shift <= 0:
        return x
    return (x + (1 << (shift - 1))) >> shift


RECIP_BITS = 15  # divisor precision kept by recip_q30 (the step needs ~1e-4 relative)


def recip_q30(den: int) -> tuple[int, int]:
    """A reciprocal for ``x / den`` by multiply and shift, with one 32-bit divide (SDIV).

    den > 0 (up to 2^62). With ``s = max(0, bitlen(den) - 15)`` (CLZ in C), ``d = den >> s``
    keeps den's 15 leading bits and ``inv = 2^30 / d`` (truncated); then
    ``x / den ~= (x * inv) >> (30 + s)``, good to about 1e-4 relative. Returns (inv, s).
    """
    s = den.bit_length() - RECIP_BITS
    if s < 0:
        s = 0
    d = den >> s
    if d < 1:
        d = 1
    return div_trunc(1 << 30, d), s


def isqrt(n: int) -> int:
    """floor(sqrt(n)) for 0 <= n < 2^62, bit by bit (two bits of n per iteration)."""
    res = 0
    bit = 1 << 60
    while bit > n:
        bit >>= 2
    while bit:
        if n >= res + bit:
            n -= res + bit
            res = (res >> 1) + bit
        else:
            res >>= 1
        bit >>= 2
    return res
