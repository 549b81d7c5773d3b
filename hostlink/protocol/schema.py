"""The protocol schema: hostlink's reading of messages.toml (the one declarative definition).

Host-side codecs are derived from it with ``struct``; the firmware reads the integer tables
that ``gen_firmware`` generates from the same file. ``Schema.layout_hash`` is the u32 that
INFO reports, so a host can refuse a firmware with a different wire layout (MAVLink's
``crc_extra`` idea, over the whole message set).
"""

from __future__ import annotations

import functools
import re
import struct
import tomllib
import zlib
from dataclasses import dataclass, field
from pathlib import Path

SCHEMA_PATH = Path(__file__).with_name("messages.toml")

# Serial frame header: msg_id, seq, node, flags.
HEADER_SIZE = 4
CRC_SIZE = 2
SIG_BLOCK_SIZE = 13  # link_id u8 + timestamp u48 + signature 6 bytes
SIG_LEN = 6
FRAME_FLAG_SIGNED = 0x01
MAX_MSG_ID = 31  # 5 bits: the CAN id is (node << 5) | msg_id
MAX_NODE_ID = 63  # 6 bits, so the CAN id fits in 11 bits
N_JOINTS = 4

_INT_TYPES: dict[str, tuple[str, int, int]] = {
    # type: (struct code, min, max)
    "u8": ("B", 0, 0xFF),
    "i8": ("b", -0x80, 0x7F),
    "u16": ("H", 0, 0xFFFF),
    "i16": ("h", -0x8000, 0x7FFF),
    "u32": ("I", 0, 0xFFFF_FFFF),
    "i32": ("i", -0x8000_0000, 0x7FFF_FFFF),
    "u64": ("Q", 0, 0xFFFF_FFFF_FFFF_FFFF),
}
_BYTES_RE = re.compile(r"^bytes([1-9][0-9]*)$")


class ProtocolError(ValueError):
    """A message that does not fit the schema (bad length, unknown name, value out of range)."""


def struct_code(ftype: str) -> str:
    """The ``struct`` code of a schema field type (``u16`` -> ``H``, ``bytes8`` -> ``8s``)."""
    if ftype in _INT_TYPES:
        return _INT_TYPES[ftype][0]
    m = _BYTES_RE.match(ftype)
    if m:
        return f"{int(m.group(1))}s"
    raise ProtocolError(f"unknown field type {ftype!r}")


def type_size(ftype: str) -> int:
    return struct.calcsize("<" + struct_code(ftype))


def type_range(ftype: str) -> tuple[int, int] | None:
    """(min, max) of an integer type; None for a bytes type."""
    t = _INT_TYPES.get(ftype)
    return (t[1], t[2]) if t else None


@dataclass(frozen=True)
class MessageSpec:
    id: int
    name: str
    fields: tuple[tuple[str, str], ...]
    state_changing: bool
    dir: str  # "host" (host -> firmware), "fw" (firmware -> host) or "both"
    payload_size: int
    _struct: struct.Struct = field(repr=False, compare=False)
    doc: str = field(default="", repr=False, compare=False)

    @functools.cached_property
    def field_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.fields)

    def pack(self, fields: dict) -> bytes:
        """Pack a dict of field values (ints; bytes for bytesN, zero-padded) into the payload."""
        unknown = set(fields) - set(self.field_names)
        if unknown:
            raise ProtocolError(f"{self.name}: unknown field(s) {', '.join(sorted(unknown))}")
        values = []
        for fname, ftype in self.fields:
            if fname not in fields:
                raise ProtocolError(f"{self.name}: missing field {fname!r}")
            values.append(_check_value(self.name, fname, ftype, fields[fname]))
        return self._struct.pack(*values)

    def unpack(self, payload: bytes) -> dict:
        if len(payload) != self.payload_size:
            raise ProtocolError(
                f"{self.name}: payload is {len(payload)} bytes, expected {self.payload_size}"
            )
        return dict(zip(self.field_names, self._struct.unpack(payload), strict=True))


def _check_value(msg: str, fname: str, ftype: str, value: object) -> int | bytes:
    rng = type_range(ftype)
    if rng is None:
        n = type_size(ftype)
        if not isinstance(value, bytes | bytearray):
            raise ProtocolError(f"{msg}.{fname}: expected bytes, got {type(value).__name__}")
        if len(value) > n:
            raise ProtocolError(f"{msg}.{fname}: {len(value)} bytes is longer than {n}")
        return bytes(value).ljust(n, b"\0")
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError(f"{msg}.{fname}: expected an integer, got {value!r}")
    if not rng[0] <= value <= rng[1]:
        raise ProtocolError(f"{msg}.{fname}: {value} is outside {ftype} [{rng[0]}, {rng[1]}]")
    return value


@dataclass(frozen=True)
class ParamSpec:
    name: str
    id: int  # base id; per-joint params use id + joint
    min: int
    max: int
    per_joint: bool

    @property
    def count(self) -> int:
        return N_JOINTS if self.per_joint else 1


@dataclass(frozen=True)
class Schema:
    protocol_version: int
    max_payload_bytes: int
    max_frame: int
    can_segment_timeout_ms: int
    can_signature_msg_id: int
    messages: tuple[MessageSpec, ...]
    states: dict[str, int]
    errors: dict[str, int]
    fault_bits: dict[str, int]
    move_flags: dict[str, int]
    params: dict[str, ParamSpec]
    layout_hash: int

    @functools.cached_property
    def _message_index(self) -> dict[str | int, MessageSpec]:
        """Every message by id and by name (the first of a clash, as a scan would find)."""
        index: dict[str | int, MessageSpec] = {}
        for m in self.messages:
            index.setdefault(m.id, m)
            index.setdefault(m.name, m)
        return index

    def message(self, name_or_id: str | int) -> MessageSpec:
        try:
            return self._message_index[name_or_id]
        except (KeyError, TypeError):
            raise ProtocolError(f"unknown message {name_or_id!r}") from None

    def has_message(self, name_or_id: str | int) -> bool:
        try:
            return name_or_id in self._message_index
        except TypeError:
            return False

    def param_id(self, name: str, joint: int | None = None) -> int:
        """Wire id of a parameter. Per-joint ones need ``joint`` 0..3 (or ``name[j]``)."""
        m = re.match(r"^(\w+)\[(\d+)\]$", name)
        if m:
            if joint is not None:
                raise ProtocolError(f"param {name!r}: joint given twice")
            name, joint = m.group(1), int(m.group(2))
        spec = self.params.get(name)
        if spec is None:
            raise ProtocolError(f"unknown param {name!r} (known: {', '.join(self.params)})")
        if not spec.per_joint:
            if joint is not None:
                raise ProtocolError(f"param {name!r} is not per joint")
            return spec.id
        if joint is None or not 0 <= joint < N_JOINTS:
            raise ProtocolError(f"param {name!r} needs a joint index 0..{N_JOINTS - 1}")
        return spec.id + joint

    def param_name(self, param_id: int) -> str:
        """Inverse of ``param_id``: ``node_id`` or ``lower_mdeg[2]``."""
        spec, joint = self.param_spec(param_id)
        return f"{spec.name}[{joint}]" if spec.per_joint else spec.name

    def param_spec(self, param_id: int) -> tuple[ParamSpec, int]:
        """(spec, joint index) of a wire param id (joint 0 for a scalar param)."""
        for spec in self.params.values():
            if spec.id <= param_id < spec.id + spec.count:
                return spec, param_id - spec.id
        raise ProtocolError(f"unknown param id {param_id:#x}")


def compute_layout_hash(messages: tuple[MessageSpec, ...], protocol_version: int) -> int:
    """CRC-32 (zlib / ISO-HDLC) of the canonical layout text; docs/PROTOCOL.md spells it out."""
    lines = [f"armlink {protocol_version}"]
    for m in sorted(messages, key=lambda m: m.id):
        lines.append(" ".join([str(m.id), m.name] + [f"{n}:{t}" for n, t in m.fields]))
    return zlib.crc32(("\n".join(lines) + "\n").encode("ascii")) & 0xFFFF_FFFF


def _parse(doc: dict) -> Schema:
    version = int(doc["protocol_version"])
    max_payload = int(doc["max_payload_bytes"])
    max_frame = int(doc["serial"]["max_frame"])
    if max_payload > max_frame - HEADER_SIZE - SIG_BLOCK_SIZE - CRC_SIZE:
        raise ProtocolError("max_payload_bytes does not fit a signed serial frame")
    can = doc["can"]
    messages = []
    seen_ids: set[int] = set()
    for raw in doc["message"]:
        mid, name = int(raw["id"]), str(raw["name"])
        if not 0 <= mid <= MAX_MSG_ID or mid in seen_ids or mid == int(can["signature_msg_id"]):
            raise ProtocolError(f"message {name}: id {mid} is out of range or taken")
        seen_ids.add(mid)
        fields = tuple((str(f[0]), str(f[1])) for f in raw["fields"])
        fmt = "<" + "".join(struct_code(t) for _, t in fields)
        st = struct.Struct(fmt)
        if st.size > max_payload:
            raise ProtocolError(f"message {name}: payload {st.size} > {max_payload}")
        if raw["dir"] not in ("host", "fw", "both"):
            raise ProtocolError(f"message {name}: bad dir {raw['dir']!r}")
        messages.append(
            MessageSpec(
                id=mid,
                name=name,
                fields=fields,
                state_changing=bool(raw.get("state_changing", False)),
                dir=str(raw["dir"]),
                payload_size=st.size,
                _struct=st,
                doc=str(raw.get("doc", "")),
            )
        )
    msgs = tuple(sorted(messages, key=lambda m: m.id))
    params = {
        str(p["name"]): ParamSpec(
            name=str(p["name"]),
            id=int(p["id"]),
            min=int(p["min"]),
            max=int(p["max"]),
            per_joint=bool(p.get("per_joint", False)),
        )
        for p in doc["param"]
    }
    return Schema(
        protocol_version=version,
        max_payload_bytes=max_payload,
        max_frame=max_frame,
        can_segment_timeout_ms=int(can["segment_timeout_ms"]),
        can_signature_msg_id=int(can["signature_msg_id"]),
        messages=msgs,
        states={k: int(v) for k, v in doc["states"].items()},
        errors={k: int(v) for k, v in doc["errors"].items()},
        fault_bits={k: int(v) for k, v in doc["fault_bits"].items()},
        move_flags={k: int(v) for k, v in doc["move_flags"].items()},
        params=params,
        layout_hash=compute_layout_hash(msgs, version),
    )


def load_schema_file(path: str | Path) -> Schema:
    with open(path, "rb") as f:
        return _parse(tomllib.load(f))


@functools.cache
def load_schema() -> Schema:
    """The shipped schema (parsed once)."""
    return load_schema_file(SCHEMA_PATH)


def param_id(name: str, joint: int | None = None) -> int:
    return load_schema().param_id(name, joint)


def param_name(pid: int) -> str:
    return load_schema().param_name(pid)
