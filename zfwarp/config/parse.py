"""Scene files: TOML parsed into typed, frozen dataclasses.

Each block of a scene (``[grid]``, ``[fluid]``, ...) is a frozen dataclass that lives beside the
code that reads it. Its fields carry their unit in the name (``h_cm``, ``dt_s``) and metadata made
with :func:`option`: a one-line doc and the permitted range or choices. :func:`parse_section` checks
a TOML table against such a class and raises :class:`ConfigError` with one line that names the
file, the key, the value and what was expected.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import types
import typing
from pathlib import Path

from zfwarp.config.errors import ConfigError


def shipped_dir() -> Path:
    """The folder of the scenes and waveforms zfwarp ships: ``zfwarp/configs`` in an installed copy,
    the checkout's ``configs/`` in an editable one."""
    package = Path(__file__).resolve().parents[1]
    installed = package / "configs"
    return installed if installed.is_dir() else package.parent / "configs"


def input_path(value: str | Path, scene_file: str | Path | None) -> Path:
    """A file a scene names: an absolute path as it is; a relative one beside the scene file, else
    among the shipped files (so any scene may name a shipped waveform by its file name)."""
    path = Path(value)
    if path.is_absolute():
        return path
    candidates = ([Path(scene_file).resolve().parent / path] if scene_file else []) + [shipped_dir() / path]
    return next((c for c in candidates if c.exists()), candidates[0])


def option(default=dataclasses.MISSING, doc: str = "", *, gt=None, ge=None, lt=None, le=None,
           choices=None, length=None, default_factory=dataclasses.MISSING):
    """A dataclass field with its documentation and the checks applied on parsing."""
    meta = {"doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices, "length": length}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        return "a list of " + type_name(typing.get_args(tp)[0])
    if dataclasses.is_dataclass(tp):
        return "a table"
    if tp is type(None):
        return "nothing"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(tp, str(tp))


def _convert(value, tp, where: str, file: str, section: str):
    """Check ``value`` against the annotation ``tp``; return it converted (lists become tuples)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [arg for arg in typing.get_args(tp) if arg is not type(None)]
        if len(options) == 1:  # Optional[X]: X's own message is the useful one
            return _convert(value, options[0], where, file, section)
        for arg in options:
            try:
                return _convert(value, arg, where, file, section)
            except ConfigError:
                pass
        raise ConfigError(f"{where} = {value!r}: expected {type_name(tp)}")
    if origin is tuple:
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {value!r}: expected {type_name(tp)}")
        item = typing.get_args(tp)[0]
        return tuple(_convert(v, item, f"{where}[{n}]", file, section) for n, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where} = {value!r}: expected a table")
        return parse_section(tp, value, file, section)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} = {value!r}: expected a number")
        if not math.isfinite(value):
            raise ConfigError(f"{where} = {value!r}: expected a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} = {value!r}: expected an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: expected true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r}: expected a string")
        return value
    raise TypeError(f"unsupported option type {tp!r}")


_BOUNDS = (("gt", lambda a, b: a > b, ">"), ("ge", lambda a, b: a >= b, ">="),
           ("lt", lambda a, b: a < b, "<"), ("le", lambda a, b: a <= b, "<="))


def _check_range(value, meta: dict, where: str) -> None:
    items = value if isinstance(value, tuple) else (value,)
    if meta.get("length") is not None and isinstance(value, tuple) and len(value) != meta["length"]:
        raise ConfigError(f"{where} = {list(value)!r}: expected {meta['length']} values")
    for v in items:
        if meta.get("choices") is not None and v not in meta["choices"]:
            choices = ", ".join(repr(c) for c in meta["choices"])
            raise ConfigError(f"{where} = {v!r}: expected one of {choices}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        for key, ok, word in _BOUNDS:
            bound = meta.get(key)
            if bound is not None and not ok(v, bound):
                raise ConfigError(f"{where} = {v!r}: expected a value {word} {bound}")


def _where(file: str, section: str, key: str | None = None) -> str:
    place = f"{file} [{section}]" if section else str(file)
    return place if key is None else (f"{place} {key}" if section else f"{place}: {key}")


def parse_section(cls, table: dict, file: str, section: str = ""):
    """Build the frozen dataclass ``cls`` from a TOML table.

    ``file`` and the dotted ``section`` name ("" for the top level) name the place in messages.
    """
    where = _where(file, section)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        known = ", ".join(sorted(fields))
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (expected one of: {known})")
    values = {}
    for name, field in fields.items():
        key_where = _where(file, section, name)
        if name not in table:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{where}: missing key '{name}' ({field.metadata.get('doc', '')})")
            continue
        sub = f"{section}.{name}" if section else name
        value = _convert(table[name], hints[name], key_where, file, sub)
        _check_range(value, field.metadata, key_where)
        values[name] = value
    try:
        return cls(**values)
    except ValueError as err:  # a __post_init__ cross-check
        raise ConfigError(f"{where}: {err}") from None


def read_toml(path: str | Path) -> dict:
    """Read a TOML file; a missing or malformed file is a ConfigError."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such scene file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, expected a scene file (.toml)") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file, expected a scene file (.toml)") from None
    except RecursionError:
        raise ConfigError(f"{path}: arrays or tables nested too deeply, expected a scene file (.toml)") from None


def as_dict(obj) -> dict:
    """A dataclass as plain data (tuples become lists), for JSON, HDF5 attributes and hashing."""
    return json.loads(json.dumps(dataclasses.asdict(obj)))


def config_hash(obj) -> str:
    """A short, stable hash of a parsed configuration (defaults filled in), or of its ``as_dict``."""
    text = json.dumps(obj if isinstance(obj, dict) else as_dict(obj), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
