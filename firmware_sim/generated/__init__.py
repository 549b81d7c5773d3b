"""GENERATED code only. Every module here is written by a generator named in its banner
(protocol_defs.py: hostlink/protocol/gen_firmware.py from hostlink/protocol/messages.toml).
DO NOT EDIT by hand; regenerate instead.
"""
