"""Scene parsing: good files become frozen dataclasses; bad ones one-line ConfigErrors."""

import dataclasses
import math
import types
import typing

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zfwarp.config.parse import ConfigError, parse_section
from zfwarp.config.scene import Scene, load_scene

GOOD = """
name = "t"
[grid]
cells = [4, 5, 6]
h_cm = 1e-3
[fluid]
viscosity_poise = 0.04
[time]
dt_s = 1e-6
end_time_s = 1e-5
[boundary.inlet]
shape = "disc"
radius_cm = 1e-3
pressure_mmhg = 0.5
"""


def _write(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return path


def test_good_scene_parses_with_defaults(tmp_path):
    scene = load_scene(_write(tmp_path, GOOD))
    assert scene.grid.cells == (4, 5, 6) and scene.fluid.density_g_cm3 == 1.0
    assert scene.boundary.inlet.shape == "disc" and scene.boundary.outlet.shape == "full"
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.name = "other"


def test_hash_ignores_the_path_but_not_the_physics(tmp_path):
    a = load_scene(_write(tmp_path, GOOD))
    (tmp_path / "copy.toml").write_text(GOOD)
    b = load_scene(tmp_path / "copy.toml")
    c = load_scene(_write(tmp_path, GOOD.replace("0.5", "0.6")))
    assert a.hash == b.hash != c.hash


@pytest.mark.parametrize("edit, words", [
    (("h_cm = 1e-3", "h_cm = -1e-3"), ["[grid] h_cm", "-0.001", "> 0"]),
    (("cells = [4, 5, 6]", "cells = [4, 5]"), ["[grid] cells", "3 values"]),
    (("cells = [4, 5, 6]", "cells = [4, 5, 6.5]"), ["[grid] cells[2]", "integer"]),
    (("viscosity_poise", "viscosity"), ["[fluid]", "unknown key 'viscosity'"]),
    (('shape = "disc"', 'shape = "square"'), ["[boundary.inlet] shape", "'full'"]),
    (("radius_cm = 1e-3", "radius_cm = 0.0"), ["[boundary.inlet]", "radius_cm must be > 0"]),
    (("dt_s = 1e-6", ""), ["[time]", "missing key 'dt_s'"]),
    (('name = "t"', 'name = "t"\nprecision = "float16"'), ["precision", "'float32'"]),
])
def test_bad_values_name_the_key_and_what_was_expected(tmp_path, edit, words):
    path = _write(tmp_path, GOOD.replace(*edit))
    with pytest.raises(ConfigError) as err:
        load_scene(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    for word in words:
        assert word in message


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="no such scene file"):
        load_scene(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scene(_write(tmp_path, "name = "))


# -- fuzzing: tables shaped like scenes, built from the Scene dataclass itself, so that every block
# (and every block added later) is covered. Most values are valid, so that parsing goes deep (into
# the blocks' cross-checks); the rest are at or just past a bound, or of any type at all.
ANY = st.one_of(st.integers(), st.floats(), st.text(max_size=4), st.booleans(), st.lists(st.integers(), max_size=4),
                st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


def _mostly(valid, *others):
    """``valid`` nine times in ten, else one of ``others`` (one_of alone would pick each half the time)."""
    return st.integers(0, 9).flatmap(lambda i: valid if i < 9 else st.one_of(others))


def _number(tp, meta):
    low = next((meta[k] for k in ("ge", "gt") if meta.get(k) is not None), -1e3)
    high = next((meta[k] for k in ("le", "lt") if meta.get(k) is not None), max(low, 0) + 1e3)
    edges = [v for b in (low, high) for v in (b, b - 1, b + 1, b * (1 - 1e-12), b * (1 + 1e-12))]
    if tp is int:
        return _mostly(st.integers(math.ceil(low), math.floor(high)), st.sampled_from(edges).map(int), ANY)
    valid = st.floats(low, high, exclude_min=meta.get("gt") is not None, exclude_max=meta.get("lt") is not None)
    return _mostly(valid, st.sampled_from(edges), st.floats(), ANY)


def _values(tp, meta):
    """Values for an option of annotation ``tp`` with the checks ``meta``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return st.one_of([_values(arg, meta) for arg in typing.get_args(tp) if arg is not type(None)])
    if origin is tuple:  # the bounds and choices apply to each item
        item = _values(typing.get_args(tp)[0], {k: v for k, v in meta.items() if k != "length"})
        length = meta.get("length")
        exact = st.lists(item, min_size=length or 0, max_size=length or 3)
        return _mostly(exact, st.lists(item, max_size=4), ANY)
    if meta.get("choices"):
        return _mostly(st.sampled_from(meta["choices"]), ANY)
    if dataclasses.is_dataclass(tp):
        return _mostly(_table(tp), ANY)
    if tp in (int, float):
        return _number(tp, meta)
    return _mostly({bool: st.booleans(), str: st.text(max_size=6)}[tp], ANY)


def _table(cls):
    """Tables for the block ``cls``: its required keys (almost always), some optional ones, rarely a bogus one."""
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.name != "source"]
    values = {f.name: _values(hints[f.name], f.metadata) for f in fields}
    required = [f.name for f in fields if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    optional = sorted(set(values) - set(required))
    keys = st.tuples(st.lists(st.sampled_from(optional), unique=True) if optional else st.just([]),
                     _mostly(st.just(required), st.just(required[1:])),
                     _mostly(st.just(False), st.just(True)))
    return keys.flatmap(lambda k: st.fixed_dictionaries({**{name: values[name] for name in k[0] + k[1]},
                                                         **({"bogus": ANY} if k[2] else {})}))


@settings(max_examples=400, deadline=None)
@given(_table(Scene))
def test_parser_raises_only_config_errors(table):
    try:
        scene = parse_section(Scene, table, "<fuzz>")
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith("<fuzz>")
        return
    assert len(scene.hash) == 16  # a parsed scene can always be hashed and written as JSON


def test_cli_bad_scene_is_one_line_and_exit_2(tmp_path, run_module):
    path = _write(tmp_path, GOOD.replace("h_cm = 1e-3", 'h_cm = "small"'))
    result = run_module("zfwarp.simulate", "--config", str(path), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1] == f"zfwarp simulate: error: {path} [grid] h_cm = 'small': " \
                                                     "expected a number"


def test_numeric_choices_are_checked(tmp_path):
    path = _write(tmp_path, 'name = "v"\n[valve]\nn_leaflets = 3\n')
    with pytest.raises(ConfigError, match=r"\[valve\] n_leaflets = 3: expected one of 2"):
        load_scene(path)
