"""Firmware link layer: CRC-16, COBS, the message codec, serial and CAN links, signing.

Integer/byte-level code only; it reads firmware_sim/generated/protocol_defs.py and nothing
from hostlink. Wire format: docs/PROTOCOL.md.
"""
