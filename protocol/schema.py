"""Loads and checks protocol/messages.toml; the model the generators and the hash work from."""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

SCHEMA_PATH = Path(__file__).with_name("messages.toml")

INT_TYPES: dict[str, tuple[str, int, bool]] = {
    # name: (struct code, size in bytes, signed)
    "u8": ("B", 1, False),
    "u16": ("H", 2, False),
    "u32": ("I", 4, False),
    "i8": ("b", 1, True),
    "i16": ("h", 2, True),
    "i32": ("i", 4, True),
}


class SchemaError(ValueError):
    """The schema file is inconsistent."""


@dataclass
class Field:
    name: str
    type: str | None = None  # int type
    struct: str | None = None  # embedded struct (fixed part)
    array: str | None = None  # trailing array of structs
    text: bool = False  # trailing text
    max: int | None = None
    min: int | None = None
    unit: str = ""
    scale: float = 1.0
    enum: str | None = None
    flags: bool = False
    doc: str = ""
    default: int | None = None

    @property
    def is_tail(self) -> bool:
        return self.array is not None or self.text


@dataclass
class Struct:
    name: str
    doc: str
    fields: list[Field]


@dataclass
class Message:
    name: str
    id: int
    direction: str
    doc: str
    fields: list[Field]
    kind: str = "command"
    reply: str | None = None  # "none": an unanswered command (HEARTBEAT)
    allowed: tuple[str, ...] = ()  # states beyond idle-after-HELLO a command is accepted in (GATE_STATES)


GATE_STATES: tuple[str, ...] = ("faulted", "busy", "before_hello")


@dataclass
class Limit:
    """One of the device's fixed limits or timings ([device] table)."""

    name: str
    value: int
    unit: str
    doc: str


@dataclass
class Schema:
    version: int
    max_payload: int
    header_bytes: int
    decode_errors: list[tuple[str, str]]
    nak_codes: list[tuple[str, int, str]]
    fault_codes: list[tuple[str, int, str]]
    fault_fixes: dict[int, str]  # what the operator does about each fault
    enums: dict[str, tuple[str, list[tuple[str, int]]]]
    flags: list[tuple[str, int]]
    structs: dict[str, Struct]
    messages: list[Message]
    hash32: int
    raw: dict = field(repr=False, default_factory=dict)
    device: list[Limit] = field(default_factory=list)

    def limit(self, name: str) -> int:
        """Value of a [device] limit."""
        for lim in self.device:
            if lim.name == name:
                return lim.value
        raise KeyError(name)

    @property
    def commands(self) -> list[Message]:
        """The host-to-device messages."""
        return [m for m in self.messages if m.direction == "host_to_device"]

    def fixed_size(self, fields: list[Field]) -> int:
        size = 0
        for f in fields:
            if f.type:
                size += INT_TYPES[f.type][1]
            elif f.struct:
                size += self.fixed_size(self.structs[f.struct].fields)
        return size

    def largest_payload(self, m: Message) -> int:
        """A message's largest payload: its fixed fields plus the longest tail it allows (a tail has a max)."""
        tail = m.fields[-1] if m.fields and m.fields[-1].is_tail else None
        size = self.fixed_size(m.fields)
        if tail is not None:
            size += tail.max * (self.fixed_size(self.structs[tail.array].fields) if tail.array else 1)
        return size

    def message(self, name: str) -> Message:
        for m in self.messages:
            if m.name == name:
                return m
        raise KeyError(name)


def _field(d: dict) -> Field:
    allowed = set(Field.__dataclass_fields__)
    unknown = set(d) - allowed
    if unknown:
        raise SchemaError(f"field {d.get('name')!r}: unknown keys {sorted(unknown)}")
    f = Field(**d)
    kinds = [f.type is not None, f.struct is not None, f.array is not None, f.text]
    if sum(kinds) != 1:
        raise SchemaError(f"field {f.name!r} needs exactly one of type/struct/array/text")
    if f.type is not None and f.type not in INT_TYPES:
        raise SchemaError(f"field {f.name!r}: unknown type {f.type!r}")
    return f


def schema_hash(raw_text: str) -> int:
    """First four bytes (little-endian) of SHA-256 over the canonical JSON of the schema."""
    canonical = json.dumps(tomllib.loads(raw_text), sort_keys=True, separators=(",", ":"))
    return int.from_bytes(hashlib.sha256(canonical.encode()).digest()[:4], "little")


def load(path: Path = SCHEMA_PATH) -> Schema:
    text = path.read_text()
    raw = tomllib.loads(text)
    proto = raw["protocol"]
    structs = {
        s["name"]: Struct(s["name"], s.get("doc", ""), [_field(f) for f in s["fields"]])
        for s in raw["struct"]
    }
    enums = {
        e["name"]: (e.get("doc", ""), [(v["name"], v["value"]) for v in e["values"]])
        for e in raw["enum"]
    }
    enums["nak_code"] = ("NAK error codes", [(c["name"], c["value"]) for c in raw["nak_code"]])
    enums["fault_code"] = ("fault codes", [(c["name"], c["value"]) for c in raw["fault_code"]])
    messages = []
    for m in raw["message"]:
        kind = m.get("kind", "command" if m["direction"] == "host_to_device" else "event")
        messages.append(
            Message(
                name=m["name"],
                id=m["id"],
                direction=m["direction"],
                doc=m.get("doc", ""),
                fields=[_field(f) for f in m["fields"]],
                kind=kind,
                reply=m.get("reply"),
                allowed=tuple(m.get("allowed", ())),
            )
        )
    schema = Schema(
        version=proto["version"],
        max_payload=proto["max_payload"],
        header_bytes=proto["header_bytes"],
        decode_errors=[(e["name"], e["doc"]) for e in raw["decode_error"]],
        nak_codes=[(c["name"], c["value"], c["doc"]) for c in raw["nak_code"]],
        fault_codes=[(c["name"], c["value"], c["doc"]) for c in raw["fault_code"]],
        fault_fixes={c["value"]: c.get("fix", "") for c in raw["fault_code"]},
        enums=enums,
        flags=[(f["name"], f["bit"]) for f in raw["flag"]],
        structs=structs,
        messages=messages,
        hash32=schema_hash(text),
        raw=raw,
        device=[Limit(k, v["value"], v.get("unit", "1"), v.get("doc", "")) for k, v in raw.get("device", {}).items()],
    )
    _check(schema)
    return schema


def _check(s: Schema) -> None:
    ids = [m.id for m in s.messages]
    if len(ids) != len(set(ids)):
        raise SchemaError("duplicate message ids")
    names = {m.name for m in s.messages}
    for m in s.messages:
        if m.direction not in ("host_to_device", "device_to_host"):
            raise SchemaError(f"{m.name}: bad direction {m.direction!r}")
        if (m.direction == "host_to_device") != (m.id < 0x80):
            raise SchemaError(f"{m.name}: commands use ids < 0x80, device messages >= 0x80")
        if m.reply is not None and m.reply != "none" and m.reply not in names:
            raise SchemaError(f"{m.name}: reply {m.reply!r} is not a message")
        if m.direction == "host_to_device" and m.reply is None:
            raise SchemaError(f"{m.name}: a command needs `reply` (a message name, or \"none\")")
        for i, f in enumerate(m.fields):
            if f.is_tail and i != len(m.fields) - 1:
                raise SchemaError(f"{m.name}.{f.name}: array/text must be the last field")
            if f.struct and f.struct not in s.structs:
                raise SchemaError(f"{m.name}.{f.name}: unknown struct {f.struct!r}")
            if f.array and f.array not in s.structs:
                raise SchemaError(f"{m.name}.{f.name}: unknown struct {f.array!r}")
            if f.enum and f.enum not in s.enums:
                raise SchemaError(f"{m.name}.{f.name}: unknown enum {f.enum!r}")
        tail = m.fields[-1] if m.fields and m.fields[-1].is_tail else None
        if tail is not None and tail.max is None:
            raise SchemaError(f"{m.name}.{tail.name}: needs max")
        size = s.largest_payload(m)
        if size > s.max_payload:
            raise SchemaError(f"{m.name}: largest payload {size} > max_payload {s.max_payload}")
        if m.direction == "host_to_device":
            if "allowed" not in s.raw["message"][[x["name"] for x in s.raw["message"]].index(m.name)]:
                raise SchemaError(f"{m.name}: a command needs `allowed` (the states it is accepted in)")
            bad = set(m.allowed) - set(GATE_STATES)
            if bad:
                raise SchemaError(f"{m.name}: allowed {sorted(bad)} not among {GATE_STATES}")
        elif m.allowed:
            raise SchemaError(f"{m.name}: only commands have `allowed`")
    for st in s.structs.values():
        for f in st.fields:
            if f.default is not None and f.min is not None and f.max is not None and not f.min <= f.default <= f.max:
                raise SchemaError(f"{st.name}.{f.name}: default {f.default} outside [{f.min}, {f.max}]")
    config = s.structs.get("DeviceConfig")
    if config is not None and any(f.default is None for f in config.fields):
        raise SchemaError("DeviceConfig: every field needs a default")
    samples = next((f for f in s.message("SAMPLES").fields if f.array), None) if "SAMPLES" in names else None
    if samples is not None and s.device and s.limit("samples_per_frame") != samples.max:
        raise SchemaError("[device] samples_per_frame differs from SAMPLES.samples max")
    if s.device and not 0 < s.limit("sample_ring") < 128:
        raise SchemaError("[device] sample_ring must be 1..127 (running counts compare modulo 256)")
