"""``python -m zfwarp.scene_docs [--write]``: the scene file reference (docs/scenes.md) and its JSON
Schema (docs/scene.schema.json), generated from the scene's dataclasses, so neither can drift from
what the parser accepts. Without ``--write`` it prints the reference; a test checks that the
committed files are what this generates. Editors with TOML schema support (Taplo, Even Better
TOML) complete and check a scene file that starts with ``#:schema ./scene.schema.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import types
import typing
from pathlib import Path

from zfwarp.cli import run
from zfwarp.config.parse import type_name
from zfwarp.config.scene import Scene

DOCS = Path(__file__).resolve().parent.parent / "docs"
_MISSING = dataclasses.MISSING


def _block(tp):
    """The dataclass of an annotation (``GridConfig | None`` -> GridConfig), or None."""
    if dataclasses.is_dataclass(tp):
        return tp
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        return inner[0] if inner else None
    return None


def _fields(cls):
    hints = typing.get_type_hints(cls)
    return [(f, hints[f.name]) for f in dataclasses.fields(cls) if f.name != "source"]


def _default(field) -> str:
    if field.default is not _MISSING:
        value = field.default
        return "required" if value is _MISSING else ("none" if value is None else json.dumps(
            list(value) if isinstance(value, tuple) else value))
    return "required" if field.default_factory is _MISSING else "(table)"


def _range(meta: dict) -> str:
    parts = [f"{word} {meta[key]:g}" for key, word in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
             if meta.get(key) is not None]
    if meta.get("choices") is not None:
        parts.append("one of " + ", ".join(f"`{c}`" for c in meta["choices"]))
    if meta.get("length") is not None:
        parts.append(f"{meta['length']} values")
    return "; ".join(parts)


def reference() -> str:
    """docs/scenes.md: every block and key, its type, default, range and meaning."""
    lines = ["# Scene files", "", "A scene is one TOML file; every block is optional in the grammar, and each command asks",
             "for the blocks it needs. Keys carry their unit in the name (CGS: `h_cm`, `dt_s`; pressures in",
             "mmHg at the edges). A relative file path is looked for beside the scene file, then among the",
             "shipped files. Generated from the scene's dataclasses by `python -m zfwarp.scene_docs --write`;",
             "the same source gives `docs/scene.schema.json`.", ""]

    def table(cls, section: str) -> None:
        title = f"[{section}]" if section else "top level"
        doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ and section else ""
        doc = re.sub(r"^Scene block ``\[[a-z_.]+\]``[:.]?\s*", "", doc)
        doc = doc[:1].upper() + doc[1:]
        lines.extend([f"## {title}", ""] + ([doc, ""] if doc else []))
        lines.extend(["| key | type | default | range | meaning |", "|---|---|---|---|---|"])
        nested = []
        for field, tp in _fields(cls):
            block = _block(tp)
            if block is not None:
                nested.append((block, f"{section}.{field.name}" if section else field.name))
                continue
            meta = field.metadata
            lines.append(f"| `{field.name}` | {type_name(tp)} | {_default(field)} | {_range(meta)} | "
                         f"{meta.get('doc', '').replace('|', '/')} |")
        lines.append("")
        for block, name in nested:
            table(block, name)

    table(Scene, "")
    return "\n".join(lines)


def _schema_type(tp) -> dict:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [_schema_type(a) for a in typing.get_args(tp) if a is not type(None)]
        return options[0] if len(options) == 1 else {"anyOf": options}
    if origin is tuple:
        return {"type": "array", "items": _schema_type(typing.get_args(tp)[0])}
    if dataclasses.is_dataclass(tp):
        return schema_of(tp)
    return {"type": {float: "number", int: "integer", bool: "boolean", str: "string"}[tp]}


def schema_of(cls) -> dict:
    """The JSON Schema of a block: its keys, types, bounds and choices; no other keys."""
    properties, required = {}, []
    for field, tp in _fields(cls):
        item = _schema_type(tp)
        meta = field.metadata
        if meta.get("doc"):
            item["description"] = meta["doc"]
        target = item["items"] if item.get("type") == "array" else item
        for key, word in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"),
                          ("le", "maximum")):
            if meta.get(key) is not None:
                target[word] = meta[key]
        if meta.get("choices") is not None:
            target["enum"] = list(meta["choices"])
        if meta.get("length") is not None:
            item["minItems"] = item["maxItems"] = meta["length"]
        properties[field.name] = item
        if field.default is _MISSING and field.default_factory is _MISSING:
            required.append(field.name)
    schema = {"type": "object", "properties": properties, "additionalProperties": False}
    if required:
        schema["required"] = required
    return schema


def schema() -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "zfwarp scene",
            **schema_of(Scene)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m zfwarp.scene_docs", description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="write docs/scenes.md and docs/scene.schema.json")
    args = parser.parse_args(argv)
    if not args.write:
        print(reference())
        return 0
    (DOCS / "scenes.md").write_text(reference() + "\n")
    (DOCS / "scene.schema.json").write_text(json.dumps(schema(), indent=1) + "\n")
    print(f"wrote {DOCS / 'scenes.md'} and {DOCS / 'scene.schema.json'}")
    return 0


if __name__ == "__main__":
    run(main, "python -m zfwarp.scene_docs")
