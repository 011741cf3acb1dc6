"""Sweep files: a base scene, values set on every point, and the parameters to vary (docs/sweeps.md).

    scene = "../zebrafish.toml"          # the base scene, relative to this file
    command = "build_valve"              # or "simulate"
    metrics = ["free_edge_length_um"]    # charted against each parameter (the table holds every number)
    [set]                                # on every point
    "valve.n_circumferential" = 96
    [grid]                               # every combination of these values
    "valve.alpha_dyn" = [3.6e5, 4.4e5]
    "valve.beta_dyn" = { start = 1.2e4, stop = 1.8e4, num = 4 }     # evenly spaced, ends included
    # or [latin_hypercube] samples = 16, seed = 0, "valve.alpha_dyn" = [3.6e5, 4.4e5] (low, high)

A key names a scene key by its dotted path ("valve.alpha_dyn", quoted or as TOML nested tables).
Every point is the base scene with its values put in, parsed and checked like any scene file before
anything runs; its ``Scene.hash`` names its results, so a point already computed is never run twice.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import types
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp.config.parse import ConfigError, option, parse_section, read_toml
from zfwarp.config.scene import Scene, load_scene, scene_table
from zfwarp.studies.cluster import device_resources

COMMANDS = ("build_valve", "simulate")
DEFAULT_METRICS = {"build_valve": ("free_edge_length_um", "leaflet_height_um", "mean_tangent_modulus_circ",
                                   "mean_tangent_modulus_radial"),
                   "simulate": ("q_outlet_ul_s",)}
_BLOCKS = ("set", "grid", "latin_hypercube", "resources")
_RANGE_KEYS = {"start", "stop", "num", "log"}


@dataclass(frozen=True)
class SweepOptions:
    """The top-level keys of a sweep file (its tables are read by ``load_sweep``)."""

    scene: str = option(doc="the base scene file, relative to the sweep file")
    command: str = option("build_valve", doc="what each point runs", choices=COMMANDS)
    metrics: tuple[str, ...] = option((), doc="summary numbers charted against each parameter "
                                      "(default: the command's main results)")
    device: str = option("cpu", doc="device of simulate points: cpu, or cuda (one GPU per task)",
                         choices=("cpu", "cuda"))
    description: str = option("", doc="what the sweep is for")


@dataclass(frozen=True)
class Point:
    index: int
    values: dict          # dotted key -> value, the varied parameters only
    scene: Scene
    table: dict           # the point's scene as a TOML table (what its scene.toml holds)

    @property
    def hash(self) -> str:
        return self.scene.hash


@dataclass(frozen=True)
class Sweep:
    source: str
    options: SweepOptions
    parameters: tuple[str, ...]
    points: tuple[Point, ...]
    resources: dict       # what each task asks of its worker, e.g. {"GPU": 1}

    @property
    def metrics(self) -> tuple[str, ...]:
        return self.options.metrics or DEFAULT_METRICS[self.options.command]


def _field_type(cls, name: str):
    """The annotation of ``cls.name`` with Optional[...] taken off."""
    tp = typing.get_type_hints(cls)[name]
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        tp = args[0] if len(args) == 1 else tp
    return tp


def key_type(dotted: str, where: str):
    """Check that ``dotted`` names a scene key (not a block); return its type."""
    cls, parts = Scene, dotted.split(".")
    for n, name in enumerate(parts):
        names = [f.name for f in dataclasses.fields(cls) if f.name != "source"]
        if name not in names:
            block = "the scene" if n == 0 else "[" + ".".join(parts[:n]) + "]"
            raise ConfigError(f"{where} {dotted!r}: unknown key '{name}' of {block} (expected one of: "
                              f"{', '.join(sorted(names))})")
        tp = _field_type(cls, name)
        if n < len(parts) - 1:
            if not dataclasses.is_dataclass(tp):
                raise ConfigError(f"{where} {dotted!r}: '{'.'.join(parts[:n + 1])}' is a value, not a block")
            cls = tp
    if dataclasses.is_dataclass(tp):
        raise ConfigError(f"{where} {dotted!r}: is a block; expected one of its keys, e.g. '{dotted}."
                          f"{dataclasses.fields(tp)[0].name}'")
    return tp


def flatten(table: dict, keep, prefix: str = "") -> dict:
    """Nested TOML tables as dotted keys; a table for which ``keep`` is true stays a value."""
    flat = {}
    for key, value in table.items():
        if isinstance(value, dict) and not keep(value):
            flat.update(flatten(value, keep, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where} = {value!r}: expected a number")
    return value


def _as_type(values, tp) -> list:
    """Generated values as the key's type: integers rounded for an int key, plain floats otherwise."""
    return [int(round(v)) for v in values] if tp is int else [float(v) for v in values]


def _range(spec: dict, tp, where: str) -> list:
    unknown = sorted(set(spec) - _RANGE_KEYS)
    missing = sorted({"start", "stop", "num"} - set(spec))
    if unknown or missing:
        raise ConfigError(f"{where} = {spec!r}: expected a list of values or a range "
                          "{ start = X, stop = Y, num = N } (log = true for geometric spacing)")
    start, stop = _number(spec["start"], f"{where}.start"), _number(spec["stop"], f"{where}.stop")
    num, log = spec["num"], spec.get("log", False)
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f"{where}.num = {num!r}: expected an integer >= 1")
    if not isinstance(log, bool):
        raise ConfigError(f"{where}.log = {log!r}: expected true or false")
    if log and (start <= 0 or stop <= 0):
        raise ConfigError(f"{where} = {spec!r}: log = true needs start and stop > 0")
    return _as_type((np.geomspace if log else np.linspace)(start, stop, num), tp)


def _grid(table: dict, where: str) -> tuple[list[str], list[tuple]]:
    axes = {}
    for key, spec in flatten(table, lambda v: bool(set(v) & _RANGE_KEYS)).items():
        at = f"{where} {key}"
        tp = key_type(key, where)
        if isinstance(spec, dict):
            axes[key] = _range(spec, tp, at)
        elif isinstance(spec, list) and spec:
            axes[key] = spec
        else:
            raise ConfigError(f"{at} = {spec!r}: expected a non-empty list of values or a range "
                              "{ start = X, stop = Y, num = N }")
    return list(axes), list(itertools.product(*axes.values()))


def _latin_hypercube(table: dict, where: str) -> tuple[list[str], list[tuple]]:
    from scipy.stats import qmc
    table = dict(table)
    samples, seed = table.pop("samples", None), table.pop("seed", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"{where} samples = {samples!r}: expected the number of points, an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where} seed = {seed!r}: expected an integer >= 0")
    bounds = flatten(table, lambda v: False)
    if not bounds:
        raise ConfigError(f"{where}: no parameters (expected keys such as \"valve.alpha_dyn\" = [low, high])")
    types_ = {}
    for key, spec in bounds.items():
        types_[key] = key_type(key, where)
        ok = isinstance(spec, list) and len(spec) == 2 and all(
            not isinstance(v, bool) and isinstance(v, (int, float)) for v in spec) and spec[0] < spec[1]
        if not ok:
            raise ConfigError(f"{where} {key} = {spec!r}: expected [low, high], two numbers with low < high")
    unit = qmc.LatinHypercube(d=len(bounds), seed=seed).random(samples)
    lows, highs = zip(*bounds.values())
    columns = qmc.scale(unit, lows, highs).T
    values = [_as_type(column, types_[key]) for key, column in zip(bounds, columns)]
    return list(bounds), list(zip(*values))


def put(table: dict, dotted: str, value) -> None:
    """Set the value at a dotted key of a TOML table, making the blocks on the way."""
    *blocks, leaf = dotted.split(".")
    for name in blocks:
        table = table.setdefault(name, {})
    table[leaf] = value


def make_point(base: dict, values: dict, index: int, where: str) -> Point:
    """The base scene table with ``values`` put in, parsed and checked like a scene file."""
    table = copy.deepcopy(base)
    for key, value in values.items():
        put(table, key, value)
    label = ", ".join(f"{k} = {v!r}" for k, v in values.items())
    scene = parse_section(Scene, table, f"{where} (point {index}: {label})" if label else where)
    return Point(index, values, scene, table)


def load_sweep(path: str | Path) -> Sweep:
    """Parse a sweep file and every point's scene; any problem is a one-line ConfigError."""
    path = Path(path)
    table = read_toml(path)
    blocks = {name: table.pop(name, {}) for name in _BLOCKS}
    for name, block in blocks.items():
        if not isinstance(block, dict):
            raise ConfigError(f"{path}: '{name}' = {block!r}: expected a table [{name}]")
    options = parse_section(SweepOptions, table, str(path))
    base_path = path.parent / options.scene
    if not base_path.is_file():
        raise ConfigError(f"{path}: scene = {options.scene!r}: no such scene file ({base_path})")
    load_scene(base_path)  # the base scene's own problems are named in its own file
    base = scene_table(base_path)

    fixed = flatten(blocks["set"], lambda v: False)
    for key in fixed:
        key_type(key, f"{path} [set]")
        put(base, key, fixed[key])
    if blocks["grid"] and blocks["latin_hypercube"]:
        raise ConfigError(f"{path}: both [grid] and [latin_hypercube]: expected one way to choose the points")
    if blocks["latin_hypercube"]:
        names, rows = _latin_hypercube(blocks["latin_hypercube"], f"{path} [latin_hypercube]")
    else:
        names, rows = _grid(blocks["grid"], f"{path} [grid]")
    for key in set(names) & set(fixed):
        raise ConfigError(f"{path}: {key!r} is both set and varied: expected it in one of them")

    points = tuple(make_point(base, dict(zip(names, row)), n, str(path)) for n, row in enumerate(rows))
    seen = {}
    for point in points:
        if point.hash in seen:
            raise ConfigError(f"{path}: points {seen[point.hash]} and {point.index} are the same scene "
                              f"({point.values}): expected each value once")
        seen[point.hash] = point.index
    return Sweep(str(path), options, tuple(names), points, _resources(blocks["resources"], options, path))


def _resources(table: dict, options: SweepOptions, path: Path) -> dict:
    """What a task asks of its worker: the [resources] table, or one GPU for a simulate on cuda."""
    for name, amount in table.items():
        if isinstance(amount, bool) or not isinstance(amount, (int, float)) or amount <= 0:
            raise ConfigError(f"{path} [resources] {name} = {amount!r}: expected a number > 0")
    if not table and options.command == "simulate":
        return device_resources(options.device)
    return dict(table)
