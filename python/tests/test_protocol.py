"""The package's ctypes structures are docs/protocol.md's messages, field for field (the Rust
side is held to the same tables by tests/tests/protocol.rs)."""

import ctypes
import pathlib
import re

import pytest

from pendulum_hil import messages

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
CTYPE_NAMES = {ctypes.c_uint64: "u64", ctypes.c_uint32: "u32", ctypes.c_double: "f64"}


def documented() -> dict[str, dict]:
    """Each message of the document: type name, size, alignment and its field rows."""
    found: dict[str, dict] = {}
    current = None
    for line in DOC.read_text().splitlines():
        # A section heading ends the message tables (the Zenoh keys' table is not a message's).
        if line.startswith("## "):
            current = None
        heading = re.match(r"### `(\w+)`: `([^`]+)`, (\d+) bytes, alignment (\d+)", line)
        if heading:
            name, type_name, size, align = heading.groups()
            current = found[name] = {"type_name": type_name, "size": int(size), "align": int(align), "fields": []}
        elif current is not None and line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            current["fields"].append((cells[0].strip("`"), cells[1], int(cells[2]), int(cells[3])))
    return found


def type_of(ctype: type) -> str:
    if ctype in CTYPE_NAMES:
        return CTYPE_NAMES[ctype]
    if issubclass(ctype, ctypes.Array):
        return f"[{CTYPE_NAMES[ctype._type_]}; {ctype._length_}]"
    return ctype.__name__


@pytest.mark.parametrize("structure", [messages.StateMsg, messages.ForceMsg, messages.Command])
def test_each_structure_is_the_documented_message(structure: type) -> None:
    doc = documented()[structure.__name__]
    assert structure.type_name() == doc["type_name"]
    assert ctypes.sizeof(structure) == doc["size"]
    assert ctypes.alignment(structure) == doc["align"]
    fields = [
        (name, type_of(ctype), getattr(structure, name).offset, getattr(structure, name).size)
        for name, ctype in structure._fields_
    ]
    assert fields == doc["fields"]


def test_the_command_kinds_and_path_codes_are_the_documented_ones() -> None:
    text = DOC.read_text()
    assert (messages.START, messages.SAFE, messages.STOP) == (1, 2, 3)
    assert "`kind = 1`" in text and "(`kind = 2`)" in text and "(`kind = 3`)" in text
    assert f"`{messages.PATH_EXTERNAL}`\n(`external`)" in text or f"`{messages.PATH_EXTERNAL}` (`external`)" in text
    assert f"from `{messages.PATH_USER}` up" in text
