"""Study files: accuracy against cost, or the largest stable time step (docs/studies.md).

An accuracy study (``kind = "accuracy"``, the default)::

    scene = "../../configs/zebrafish_small.toml"   # the base scene, relative to this file
    reference = "reference"                        # the variant the others are measured against
    baseline = "default"                           # optional: also each run's difference from this one
    window_s = [0.12, 0.17]                        # in the cycle's time (run time + [inlet] phase_offset_s)
    device = "cpu"                                 # of the runs this study makes
    [set]                                          # on every variant, as a sweep's [set]
    "inlet.phase_offset_s" = 0.12
    [variants.default]                             # the base scene (with [set]) as it is
    [variants.ib5]
    "ib.delta" = "IB_5"
    [[runs]]                                       # runs made elsewhere (a GPU machine), joined as they are
    label = "coarse_h100"
    dir = "runs/coarse"                            # relative to this file; or --add-run [LABEL=]DIR

A stability study (``kind = "stability"``): for each point, the largest dt that completes the
window without an instability (exit code 3), by bisection in log(dt)::

    kind = "stability"
    scene = "..."
    window_s = [0.12, 0.16]
    axis = "leaflet stiffness scale"                # the swept quantity (the chart's x axis)
    also = ["../stability_cpu"]                     # other studies' results, drawn in the map too
    [dt]
    low_s = 4e-6                                   # taken as stable (not run unless check_low)
    high_s = 3.2e-5                                # taken as unstable (not run unless check_high)
    ratio = 1.3                                    # stop when high / low <= this
    max_runs = 4                                   # runs a point at most
    [[points]]
    value = 2.0
    scale = { "valve.alpha_dyn" = 2.0 }            # multiplies the base scene's value
    set = { "grid.h_cm" = 0.001 }                  # puts a value in

Every variant and point is the base scene with its values put in, parsed and checked like a scene
file before anything runs. Each run's [time] end_time_s is set from the window, and its [output]
writes no fluid snapshots, checkpoints or pictures (the study reads summary.json and timeseries.h5).
"""

from __future__ import annotations

import copy
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from zfwarp.config.parse import ConfigError, read_toml
from zfwarp.config.scene import load_scene, scene_table
from zfwarp.studies.sweep_spec import Point, flatten, key_type, make_point, put

KINDS = ("accuracy", "stability")
RESULTS_FILE = "study.json"  # what a study writes into its output directory (zfwarp/study.py)
_TOP = {"accuracy": {"kind", "scene", "description", "reference", "window_s", "device", "set", "variants", "runs",
                     "time_margin", "error_margin", "baseline"},
        "stability": {"kind", "scene", "description", "window_s", "device", "set", "axis", "dt", "points", "also"}}
_DT_KEYS = {"low_s", "high_s", "ratio", "max_runs", "check_low", "check_high"}
_POINT_KEYS = {"value", "label", "scale", "set"}
LABEL = re.compile(r"^[A-Za-z0-9_.+-]+$")
# What a study's runs need not write: the fluid and its snapshots are big and the study reads none.
QUIET_OUTPUT = {"output.pictures": False, "output.fields_every_s": 1.0, "output.checkpoint_every_steps": 1000000}


@dataclass(frozen=True)
class Variant:
    label: str
    values: dict                      # dotted key -> value, the variant's own overrides
    point: Point | None = None        # the scene to run; None for a run made elsewhere
    run_dir: Path | None = None       # a run made elsewhere


@dataclass(frozen=True)
class DtSearch:
    low_s: float
    high_s: float
    ratio: float = 1.3
    max_runs: int = 4
    check_low: bool = False
    check_high: bool = False


@dataclass(frozen=True)
class StabilityPoint:
    label: str
    value: float
    table: dict                       # the point's scene table without [time] dt_s


@dataclass(frozen=True)
class Study:
    source: str
    kind: str
    description: str
    window_s: tuple[float, float]
    device: str
    phase_offset_s: float
    reference: str = ""
    baseline: str = ""                # a second run to measure against: each variant's own effect
    variants: tuple[Variant, ...] = ()
    time_margin: float = 0.10         # dominance: wall times within this (relative) count as equal
    error_margin: float = 0.05        # ... and errors within this
    axis: str = ""
    dt: DtSearch | None = None
    points: tuple[StabilityPoint, ...] = ()
    also: tuple[Path, ...] = ()       # other stability studies' result directories, drawn beside this one's
    base_table: dict = field(default_factory=dict)


def _unknown(table: dict, known: set, where: str) -> None:
    for key in table:
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (expected one of: {', '.join(sorted(known))})")


def _window(value, where: str) -> tuple[float, float]:
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value) and value[0] < value[1])
    if not ok:
        raise ConfigError(f"{where} window_s = {value!r}: expected [start, end] in s of the cycle, start < end")
    return float(value[0]), float(value[1])


def _string(table: dict, key: str, where: str, default=None) -> str:
    value = table.get(key, default)
    if not isinstance(value, str):
        raise ConfigError(f"{where} {key} = {value!r}: expected a string")
    return value


def _label(label, where: str) -> str:
    if not isinstance(label, str) or not LABEL.match(label):
        raise ConfigError(f"{where}: label {label!r}: expected letters, digits and _ . + - only")
    return label


def _run_table(base: dict, window_s: tuple[float, float], where: str) -> tuple[dict, float]:
    """The base table with the window's end time and the quiet output; returns (table, phase offset)."""
    table = copy.deepcopy(base)
    offset = float(table.get("inlet", {}).get("phase_offset_s", 0.0))
    if window_s[0] < offset - 1e-12:
        raise ConfigError(f"{where} window_s = {list(window_s)}: starts before the runs do "
                          f"([inlet] phase_offset_s = {offset:g} s)")
    table.setdefault("time", {}).pop("cycles", None)
    put(table, "time.end_time_s", round(window_s[1] - offset, 12))  # 0.17 - 0.12 is not 0.05 in binary
    for key, value in QUIET_OUTPUT.items():
        put(table, key, value)
    return table, offset


def parse_run_arg(text: str, where: str = "--add-run") -> tuple[str, Path]:
    """``LABEL=DIR`` or ``DIR`` (the label is then the directory's name)."""
    label, sep, path = text.partition("=")
    if not sep:
        label, path = Path(text).name, text
    return _label(label, f"{where} {text}"), Path(path)


def load_study(path: str | Path, add_runs: tuple[str, ...] = ()) -> Study:
    """Parse a study file and every variant's scene; any problem is a one-line ConfigError."""
    path = Path(path)
    table = read_toml(path)
    where = str(path)
    kind = _string(table, "kind", where, "accuracy")
    if kind not in KINDS:
        raise ConfigError(f"{where} kind = {kind!r}: expected one of {', '.join(KINDS)}")
    _unknown(table, _TOP[kind], where)
    if "scene" not in table:
        raise ConfigError(f"{where}: no scene: expected scene = \"BASE.toml\" (relative to the study file)")
    base_path = path.parent / _string(table, "scene", where)
    if not base_path.is_file():
        raise ConfigError(f"{where} scene = {table['scene']!r}: no such scene file ({base_path})")
    load_scene(base_path)  # the base scene's own problems are named in its own file
    base = scene_table(base_path)
    if "window_s" not in table:
        raise ConfigError(f"{where}: no window_s: expected window_s = [start, end] in s of the cycle")
    window = _window(table["window_s"], where)
    device = _string(table, "device", where, "cpu")
    if not (device == "cpu" or device.startswith("cuda")):
        raise ConfigError(f"{where} device = {device!r}: expected cpu, cuda or cuda:N")
    fixed = table.get("set", {})
    if not isinstance(fixed, dict):
        raise ConfigError(f"{where} set = {fixed!r}: expected a table [set]")
    for key, value in flatten(fixed, lambda v: False).items():
        key_type(key, f"{where} [set]")
        put(base, key, value)
    base, offset = _run_table(base, window, where)
    common = {"source": where, "kind": kind, "description": _string(table, "description", where, ""),
              "window_s": window, "device": device, "phase_offset_s": offset, "base_table": base}
    if kind == "stability":
        return Study(**common, axis=_string(table, "axis", where, "point"), dt=_dt(table.get("dt"), where),
                     points=_stability_points(table.get("points"), base, where),
                     also=_also(table.get("also", []), path))
    return _accuracy(table, base, path, add_runs, common)


def _accuracy(table: dict, base: dict, path: Path, add_runs, common: dict) -> Study:
    where = common["source"]
    variants_table = table.get("variants", {})
    if not isinstance(variants_table, dict) or not variants_table:
        raise ConfigError(f"{where}: no [variants.NAME] tables: expected at least the reference variant")
    variants, seen = [], {}
    for n, (label, overrides) in enumerate(variants_table.items()):
        at = f"{where} [variants.{label}]"
        _label(label, at)
        if not isinstance(overrides, dict):
            raise ConfigError(f"{at} = {overrides!r}: expected a table of scene keys")
        values = flatten(overrides, lambda v: False)
        for key in values:
            key_type(key, at)
        point = make_point(base, values, n, at)
        if point.hash in seen:
            raise ConfigError(f"{where}: variants {seen[point.hash]!r} and {label!r} are the same scene")
        seen[point.hash] = label
        variants.append(Variant(label, values, point))
    runs = table.get("runs", [])
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        raise ConfigError(f"{where} runs = {runs!r}: expected [[runs]] tables with label and dir")
    for r in runs:
        _unknown(r, {"label", "dir"}, f"{where} [[runs]]")
        if "dir" not in r:
            raise ConfigError(f"{where} [[runs]] {r!r}: expected dir = \"RUN_DIR\"")
        label = _label(r.get("label", Path(str(r["dir"])).name), f"{where} [[runs]]")
        variants.append(Variant(label, {}, None, (path.parent / _string(r, "dir", where)).resolve()))
    for text in add_runs:
        label, run_dir = parse_run_arg(text)
        variants.append(Variant(label, {}, None, run_dir.resolve()))
    labels = [v.label for v in variants]
    for label in labels:
        if labels.count(label) > 1:
            raise ConfigError(f"{where}: two runs are labelled {label!r}: expected each label once")
    for v in variants:
        if v.run_dir is not None and not (v.run_dir / "timeseries.h5").is_file():
            raise ConfigError(f"run {v.label!r}: {v.run_dir} has no timeseries.h5 (expected a run directory "
                              "of python -m zfwarp.simulate)")
    reference = _string(table, "reference", where, "")
    if reference not in labels:
        raise ConfigError(f"{where} reference = {reference!r}: expected one of the variants ({', '.join(labels)})")
    baseline = _string(table, "baseline", where, "")
    if baseline and baseline not in labels:
        raise ConfigError(f"{where} baseline = {baseline!r}: expected one of the variants ({', '.join(labels)})")
    margins = {"baseline": baseline}
    for key, default in (("time_margin", 0.10), ("error_margin", 0.05)):
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise ConfigError(f"{where} {key} = {value!r}: expected a number >= 0 (a relative margin)")
        margins[key] = float(value)
    return Study(**common, reference=reference, variants=tuple(variants), **margins)


def _dt(table, where: str) -> DtSearch:
    at = f"{where} [dt]"
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: no [dt] table: expected [dt] low_s, high_s (the bracket of the bisection)")
    _unknown(table, _DT_KEYS, at)
    for key in ("low_s", "high_s"):
        value = table.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ConfigError(f"{at} {key} = {value!r}: expected a time step > 0 (s)")
    search = DtSearch(**{k: table[k] for k in table})
    if not search.high_s > search.low_s:
        raise ConfigError(f"{at}: high_s = {search.high_s} <= low_s = {search.low_s}: expected low_s < high_s")
    if isinstance(search.ratio, bool) or not isinstance(search.ratio, (int, float)) or not search.ratio > 1:
        raise ConfigError(f"{at} ratio = {search.ratio!r}: expected a number > 1")
    if isinstance(search.max_runs, bool) or not isinstance(search.max_runs, int) or search.max_runs < 1:
        raise ConfigError(f"{at} max_runs = {search.max_runs!r}: expected an integer >= 1")
    return search


def _stability_points(points, base: dict, where: str) -> tuple[StabilityPoint, ...]:
    if not isinstance(points, list) or not points or not all(isinstance(p, dict) for p in points):
        raise ConfigError(f"{where}: no [[points]]: expected [[points]] tables with value (and scale, set)")
    out = []
    base_scene = make_point(base, {}, 0, where).scene
    for n, spec in enumerate(points):
        at = f"{where} [[points]] {n}"
        _unknown(spec, _POINT_KEYS, at)
        value = spec.get("value")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{at} value = {value!r}: expected a number (the point's place on the axis)")
        values = {}
        scale = spec.get("scale", {})
        if not isinstance(scale, dict):
            raise ConfigError(f"{at} scale = {scale!r}: expected a table of scene keys and factors")
        for key, factor in flatten(scale, lambda v: False).items():
            tp = key_type(key, f"{at} scale")
            if tp is not float or isinstance(factor, bool) or not isinstance(factor, (int, float)):
                raise ConfigError(f"{at} scale {key!r} = {factor!r}: expected a number for a number key")
            current = base_scene
            for name in key.split("."):
                current = getattr(current, name) if current is not None else None
            if current is None:
                raise ConfigError(f"{at} scale {key!r}: the base scene has no such block, so there is nothing to "
                                  "scale (use set)")
            values[key] = float(current) * factor  # the scene's value, its default where the file sets none
        for key, v in flatten(spec.get("set", {}), lambda v: False).items():
            key_type(key, f"{at} set")
            values[key] = v
        if "time.dt_s" in values:
            raise ConfigError(f"{at}: time.dt_s is what the bisection finds: expected it not set")
        label = _label(spec.get("label", f"{value:g}"), at)
        point = make_point(base, values, n, at)  # checked now, with the base dt
        out.append(StabilityPoint(label, float(value), point.table))
    return tuple(out)


def stored_rows(directory: Path) -> list | None:
    """The result rows a study wrote into ``directory`` (its RESULTS_FILE), None where there are none."""
    found = directory / RESULTS_FILE
    try:
        rows = json.loads(found.read_text()).get("rows") if found.is_file() else None
    except (ValueError, AttributeError):
        rows = None
    return rows if isinstance(rows, list) else None


def _also(dirs, path: Path) -> tuple[Path, ...]:
    """``also = ["DIR", ...]``: result directories of other stability studies (relative to the study
    file), whose measured points the map shows beside this study's (their own search and scene)."""
    where = f"{path} also"
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise ConfigError(f"{where} = {dirs!r}: expected a list of result directories")
    for d in dirs:
        if stored_rows(path.parent / d) is None:
            raise ConfigError(f"{where}: {d!r} holds no stability study's results "
                              f"(no {path.parent / d / RESULTS_FILE} with rows)")
    return tuple(path.parent / d for d in dirs)


def with_dt(table: dict, dt_s: float, where: str) -> Point:
    """The point's scene at time step ``dt_s``."""
    return make_point(table, {"time.dt_s": float(dt_s)}, 0, where)


def steps_of(end_time_s: float, dt_s: float) -> int:
    return math.ceil(end_time_s / dt_s - 1e-9)
