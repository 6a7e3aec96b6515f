"""Generate the C header and the Python module of the serial link protocol.

The one source is shared/link_protocol/protocol.toml (commands, NAK reasons,
reply status codes, table refusal reasons with their texts, table sources,
and the identify and status reply layouts). Both outputs are checked in, like
the table layout's (hopbot.table.layoutgen); ``--check`` fails when they are
stale.

    python -m hopbot.link.protogen --write     # regenerate both files
    python -m hopbot.link.protogen --check     # exit 1 if either is stale
    (from the checkout's root, or with --root DIR)
"""

from __future__ import annotations

import hashlib
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hopbot.codegen import generator_main

# Paths in the checkout, from its root, as for hopbot.table.layoutgen: the
# generator is a tool of the checkout (an installed hopbot carries only the
# generated module), run from the root as make does, or with --root.
SOURCE = Path("shared") / "link_protocol" / "protocol.toml"
C_HEADER = Path("firmware") / "link_proto.h"
PY_MODULE = Path("host") / "hopbot" / "link" / "protocol.py"

SIZES = {"u8": 1, "u16": 2, "u32": 4}
STRUCT = {"u8": "B", "u16": "H", "u32": "I"}
# Code lists: (TOML key, C prefix, Python prefix). Errors are LINK_E_*
# and E_* except "ok"; refusals are the firmware's enum table_status.
CODES = (("command", "LINK_CMD_", "CMD_"), ("nak", "LINK_NAK_", "NAK_"),
         ("error", "LINK_E_", "E_"), ("refusal", "TABLE_", "TABLE_"),
         ("source", "LINK_SRC_", "SRC_"))
TEXTS = ("nak", "error", "refusal", "source")
REPLIES = ("identify", "status")


class ProtocolError(ValueError):
    """protocol.toml is malformed."""


@dataclass(frozen=True)
class Code:
    name: str
    code: int
    text: str


@dataclass(frozen=True)
class Field:
    name: str
    type: str
    offset: int          # in the reply payload; the status byte is at 0


@dataclass(frozen=True)
class Protocol:
    constants: tuple[tuple[str, int], ...]
    codes: dict[str, tuple[Code, ...]]
    replies: dict[str, tuple[Field, ...]]

    def size(self, reply: str) -> int:
        last = self.replies[reply][-1]
        return last.offset + SIZES[last.type]


def _name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.isidentifier() or value != value.lower():
        raise ProtocolError(f"{where}: name {value!r} must be a lower-case identifier")
    return value


def parse(text: str) -> Protocol:
    data: dict[str, Any] = tomllib.loads(text)
    consts = data.get("constants")
    if not isinstance(consts, dict) or "version" not in consts:
        raise ProtocolError("protocol.toml needs a [constants] table with a version")
    for key, value in consts.items():
        _name(key, "constants")
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(f"constant {key} must be an integer")
    codes = {}
    for key, _, _ in CODES:
        entries = data.get(key)
        if not isinstance(entries, list) or not entries:
            raise ProtocolError(f"protocol.toml needs [[{key}]] entries")
        out = []
        for e in entries:
            name, code = _name(e.get("name"), f"[[{key}]]"), e.get("code")
            text = e.get("text", "")
            if isinstance(code, bool) or not isinstance(code, int) or not 0 <= code <= 255:
                raise ProtocolError(f"[[{key}]] {name}: code must be 0..255")
            if key in TEXTS and (not isinstance(text, str) or not text):
                raise ProtocolError(f"[[{key}]] {name} needs a text")
            out.append(Code(name, code, text))
        for attr in ("name", "code"):
            values = [getattr(c, attr) for c in out]
            if len(set(values)) != len(values):
                raise ProtocolError(f"[[{key}]]: {attr}s must be unique")
        codes[key] = tuple(out)
    replies = {}
    for key in REPLIES:
        entries = data.get(key)
        if not isinstance(entries, list) or not entries:
            raise ProtocolError(f"protocol.toml needs [[{key}]] fields")
        offset, fields = 1, []
        for e in entries:
            name, typ = _name(e.get("name"), f"[[{key}]]"), e.get("type")
            if typ not in SIZES:
                raise ProtocolError(f"[[{key}]] {name}: type must be one of {', '.join(SIZES)}")
            fields.append(Field(name, typ, offset))
            offset += SIZES[typ]
        replies[key] = tuple(fields)
    proto = Protocol(tuple(consts.items()), codes, replies)
    for key in REPLIES:
        if proto.size(key) > consts.get("max_payload", 0):
            raise ProtocolError(f"the {key} reply does not fit in max_payload")
    return proto


def canonical(p: Protocol) -> str:
    """Every name, number, type and offset; not the comments or texts."""
    lines = [f"{name}={value}" for name, value in p.constants]
    for key, _, _ in CODES:
        lines += [f"{key}.{c.name}={c.code}" for c in p.codes[key]]
    for key in REPLIES:
        lines += [f"{key}.{f.name}:{f.type}@{f.offset}" for f in p.replies[key]]
    return "\n".join(lines) + "\n"


def proto_hash(p: Protocol) -> int:
    """32-bit fingerprint of the protocol: the first four bytes of the SHA-256 of
    :func:`canonical`, big-endian. The board sends it in the identify reply."""
    return int.from_bytes(hashlib.sha256(canonical(p).encode()).digest()[:4], "big")


def _c_code_name(key: str, prefix: str, c: Code) -> str:
    if key == "error" and c.name == "ok":
        return "LINK_OK"
    return prefix + c.name.upper()


def c_header(p: Protocol) -> str:
    out = ["/* Serial link protocol (generated by hopbot.link.protogen from",
           " * shared/link_protocol/protocol.toml: do not edit; docs/protocol.md).",
           " * Reply offsets count from the status byte (offset 0), every value",
           " * little-endian. */",
           "#ifndef HB_LINK_PROTO_H", "#define HB_LINK_PROTO_H", ""]
    for name, value in p.constants:
        suffix = "UL" if value > 0x7FFF else ""
        note = f"  /* {value:#x} */" if value > 9 else ""
        out.append(f"#define LINK_{name.upper()} {value}{suffix}{note}")
    out.append("/* SHA-256 of the canonical protocol, first 4 bytes: identify */")
    out.append(f"#define LINK_PROTO_HASH {proto_hash(p):#010x}UL")
    for key, prefix, _ in CODES:
        out.append("")
        if key == "refusal":
            out.append("/* Why a table is rejected (0 = valid); the validator's result. */")
            out.append("enum table_status {")
            out += [f"    {prefix}{c.name.upper()} = {c.code}," for c in p.codes[key]]
            out.append("};")
            continue
        out += [f"#define {_c_code_name(key, prefix, c)} {c.code:#04x}" if key == "command"
                else f"#define {_c_code_name(key, prefix, c)} {c.code}" for c in p.codes[key]]
    for key in REPLIES:
        out.append("")
        out += [f"#define LINK_{key.upper()}_{f.name.upper()} {f.offset}"
                for f in p.replies[key]]
        out.append(f"#define LINK_{key.upper()}_SIZE {p.size(key)}")
    out += ["", "#endif", ""]
    return "\n".join(out)


def _py_code_name(key: str, prefix: str, c: Code) -> str:
    if key == "error" and c.name == "ok":
        return "OK"
    return prefix + c.name.upper()


def py_module(p: Protocol) -> str:
    out = ['"""Serial link protocol (generated by hopbot.link.protogen from',
           'shared/link_protocol/protocol.toml: do not edit; docs/protocol.md)."""', "",
           "from __future__ import annotations", "", "import struct",
           "from dataclasses import dataclass", ""]
    for name, value in p.constants:
        out.append(f"{name.upper()} = {value}")
    out += ["# SHA-256 of the canonical protocol, first 4 bytes: identify",
            f"PROTO_HASH = {proto_hash(p):#010x}"]
    for key, _, prefix in CODES:
        out.append("")
        out += [f"{_py_code_name(key, prefix, c)} = {c.code:#04x}" if key == "command"
                else f"{_py_code_name(key, prefix, c)} = {c.code}" for c in p.codes[key]]
        if key in TEXTS:
            out.append(f"{key.upper()}_TEXT = {{")
            out += [f"    {c.code}: {c.text!r}," for c in p.codes[key]]
            out.append("}")
    for key in REPLIES:
        cls = key.capitalize() + "Fields"
        out += ["", "", "@dataclass(frozen=True)", f"class {cls}:",
                f'    """The {key} reply after its status byte: (field, type, offset) in '
                f'{key.upper()}_FIELDS."""', ""]
        out += [f"    {f.name}: int" for f in p.replies[key]]
        out += ["", "    @classmethod", "    def unpack(cls, payload: bytes):",
                f"        return cls(*_{key.upper()}.unpack_from(payload, 1))"]
    for key in REPLIES:
        fmt = "<" + "".join(STRUCT[f.type] for f in p.replies[key])
        out += ["", "", f"{key.upper()}_FIELDS = ("]
        out += [f"    ({f.name!r}, {f.type!r}, {f.offset})," for f in p.replies[key]]
        out += [")", f"{key.upper()}_SIZE = {p.size(key)}",
                f"_{key.upper()} = struct.Struct({fmt!r})"]
    out.append("")
    return "\n".join(out)


def generated(root: Path = Path(".")) -> dict[Path, str]:
    """The generated files' paths under the checkout ``root`` and their text."""
    source = root / SOURCE
    if not source.is_file():
        raise ProtocolError(f"no {SOURCE} under {root.resolve()}: run from the hopbot "
                            "checkout's root or pass --root DIR")
    proto = parse(source.read_text())
    return {root / C_HEADER: c_header(proto), root / PY_MODULE: py_module(proto)}


def main(argv: list[str] | None = None) -> int:
    return generator_main("hopbot.link.protogen", generated, ProtocolError, argv)


if __name__ == "__main__":
    sys.exit(main())
