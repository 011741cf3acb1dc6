"""Scene parsing: good files become frozen dataclasses; bad ones one-line ConfigErrors."""

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zfwarp.config import ConfigError, parse_section
from zfwarp.scene import Scene, load_scene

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


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["name", "precision", "grid", "fluid", "time", "boundary", "bogus"]),
                       st.one_of(st.integers(), st.floats(), st.text(max_size=5), st.booleans(),
                                 st.lists(st.integers(), max_size=4),
                                 st.dictionaries(st.sampled_from(["cells", "h_cm", "dt_s", "inlet", "x"]),
                                                 st.one_of(st.integers(), st.floats(), st.text(max_size=3),
                                                           st.lists(st.integers(-3, 9), max_size=4)),
                                                 max_size=3)),
                       max_size=5))
def test_parser_raises_only_config_errors(table):
    try:
        parse_section(Scene, table, "<fuzz>")
    except ConfigError as err:
        assert "\n" not in str(err)


def test_cli_bad_scene_is_one_line_and_exit_2(tmp_path, run_module):
    path = _write(tmp_path, GOOD.replace("h_cm = 1e-3", 'h_cm = "small"'))
    result = run_module("zfwarp.simulate", "--config", str(path), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1] == f"zfwarp.simulate: error: {path} [grid] h_cm = 'small': " \
                                                     "expected a number"


def test_numeric_choices_are_checked(tmp_path):
    path = _write(tmp_path, 'name = "v"\n[valve]\nn_leaflets = 3\n')
    with pytest.raises(ConfigError, match=r"\[valve\] n_leaflets = 3: expected one of 2"):
        load_scene(path)
