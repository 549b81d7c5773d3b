"""Generate hostlink/arm.dbc from messages.toml with cantools' Python API.

Byte 0 of every frame is the signal ``frame_seq``. Every message appears once at node 0 (frame id = msg id); the node sits in id bits 5..10, so
load the file with ``cantools.database.load_file("arm.dbc", frame_id_mask=0x1F)`` to decode
any node's frames, or write a per-node file with ``--node N`` for tools without id masks.
Segmented messages are multiplexed on ``seg_index`` (byte 1, bits 0..5), one mux value per
segment; ``seg_last`` is bit 7 of byte 1. Fields longer than 6 bytes appear as pieces
``name_pK`` (raw little-endian integers). Regenerate: ``python -m hostlink.protocol.dbc``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hostlink.protocol.can_mapping import (
    CAN_DLC_MAX,
    SIGNATURE_FIELDS,
    SIGNATURE_MSG_ID,
    can_id,
    segment_lengths,
    segment_plan,
)
from hostlink.protocol.schema import Schema, load_schema, type_size

REPO_ROOT = Path(__file__).resolve().parents[2]
OUTPUT = REPO_ROOT / "hostlink" / "arm.dbc"
HOST, ARM = "HOST", "ARM"
_SIGNED = {"i8", "i16", "i32"}
# signals whose values have names in the schema
_CHOICES = {"state": "states", "error": "errors"}


def _signal(name: str, byte_offset: int, size: int, ftype: str, schema: Schema, bits=None, **kw):
    from cantools.database.can import Signal
    from cantools.database.conversion import BaseConversion

    choices = None
    if name in _CHOICES:
        choices = {v: k for k, v in getattr(schema, _CHOICES[name]).items()}
    unit = None
    for suffix in ("_um", "_mdeg", "_us", "_ms", "_pct", "_mdeg_s", "_mdeg_s2"):
        if name.endswith(suffix):
            unit = suffix[1:]
    return Signal(
        name=name,
        start=8 * byte_offset,
        length=8 * size if bits is None else bits,
        byte_order="little_endian",
        is_signed=ftype in _SIGNED,
        conversion=BaseConversion.factory(scale=1, offset=0, choices=choices, is_float=False),
        unit=unit,
        **kw,
    )


def _segmented_signals(fields, schema: Schema) -> list:
    sigs = [
        _signal("frame_seq", 0, 1, "u8", schema),
        # byte 1: segment index in bits 0..5 (the multiplexer), last-segment flag in bit 7
        _signal("seg_index", 1, 1, "u8", schema, bits=6, is_multiplexer=True),
    ]
    last = _signal("seg_last", 1, 1, "u8", schema, bits=1)
    sigs.append(last)
    last.start = 15
    for idx, seg in enumerate(segment_plan(fields)):
        pos = 2
        for item in seg:
            sigs.append(
                _signal(item.signal, pos, item.size, item.ftype if item.piece is None else "u8",
                        schema, multiplexer_ids=[idx], multiplexer_signal="seg_index")
            )
            pos += item.size
    return sigs


def build_database(schema: Schema | None = None, node: int = 0):
    from cantools.database.can import Database, Message, Node

    s = schema or load_schema()
    messages = []
    for m in s.messages:
        sender = HOST if m.dir == "host" else ARM
        lengths = segment_lengths(m)
        if lengths:
            signals = _segmented_signals(m.fields, s)
            length = CAN_DLC_MAX
            note = f"segmented: {len(lengths)} frames, segment bytes {list(lengths)}"
        else:
            signals = [_signal("frame_seq", 0, 1, "u8", s)]
            pos = 1
            for fname, ftype in m.fields:
                size = type_size(ftype)
                signals.append(_signal(fname, pos, size, ftype, s))
                pos += size
            length = 1 + m.payload_size
            note = "single frame"
        messages.append(
            Message(
                frame_id=can_id(node, m.id),
                name=m.name,
                length=length,
                signals=signals,
                senders=[sender],
                comment=f"dir={m.dir}; {note}"
                + ("; state changing (signed once a key is set)" if m.state_changing else ""),
            )
        )
    messages.append(
        Message(
            frame_id=can_id(node, SIGNATURE_MSG_ID),
            name="SIGNATURE",
            length=CAN_DLC_MAX,
            signals=_segmented_signals(SIGNATURE_FIELDS, s),
            senders=[HOST],
            comment="precedes a signed message with the same node and seq",
        )
    )
    return Database(
        messages=messages,
        nodes=[Node(HOST, comment="host (armctl)"), Node(ARM, comment="arm firmware node")],
        version=f"armlink {s.protocol_version} layout 0x{s.layout_hash:08X}",
        frame_id_mask=None if node else 0x1F,
    )


def generate(node: int = 0) -> str:
    # cantools writes CRLF; store LF so the checked-in file diffs cleanly
    return build_database(node=node).as_dbc_string().replace("\r\n", "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="write hostlink/arm.dbc from messages.toml")
    ap.add_argument("--check", action="store_true", help="exit 1 if arm.dbc is stale")
    ap.add_argument("--node", type=int, default=0, help="frame ids for this node (default 0)")
    ap.add_argument("-o", "--output", type=Path, default=None)
    args = ap.parse_args(argv)
    text = generate(args.node)
    out = args.output or OUTPUT
    if args.check:
        fresh = out.exists() and out.read_text() == text
        print(f"{out}: {'fresh' if fresh else 'STALE'}")
        return 0 if fresh else 1
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
