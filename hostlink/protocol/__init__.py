"""The arm link protocol: schema (messages.toml), serial framing, CAN mapping, signing.

Wire format: docs/PROTOCOL.md. Import the pieces from their modules, e.g.
``from hostlink.protocol.framing import encode_serial, SerialDecoder``.
"""
