"""``python -m zfwarp.build_valve``: outputs, bad input, solver failure, existing results."""

import json

import pytest

SMALL = """
name = "small"
[valve]
n_circumferential = 48
{extra}
[tube]
"""


def scene(tmp_path, extra=""):
    path = tmp_path / "scene.toml"
    path.write_text(SMALL.format(extra=extra))
    return str(path)


def one_line_error(result, code, *words):
    assert result.returncode == code, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_build_writes_the_model_and_its_summary(tmp_path, run_module):
    out = tmp_path / "out"
    result = run_module("zfwarp.build_valve", "--config", scene(tmp_path), "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in ("model.h5", "leaflets_loaded.vtp", "leaflets_open.vtp", "tube.vtp", "leaflets_loaded.png",
                 "leaflets_open.png", "model_summary.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "model_summary.json").read_text())
    assert summary["residual_loaded"] < 1e-3 and summary["residual_open"] < 1e-3
    assert "paper" in result.stdout and "authors" in result.stdout
    # a second build into the same directory needs --overwrite
    again = run_module("zfwarp.build_valve", "--config", scene(tmp_path), "--out", str(out))
    one_line_error(again, 2, "--overwrite")
    assert run_module("zfwarp.build_valve", "--config", scene(tmp_path), "--out", str(out), "--overwrite",
                      "--no-pictures").returncode == 0


def test_without_pyvista_the_build_writes_the_model_and_says_what_it_left_out(tmp_path, monkeypatch, capsys):
    """A GPU machine without pyvista: model.h5 and the summary, no VTK files, one line saying so."""
    import importlib.util

    from zfwarp.build_valve import main

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyvista" else find_spec(name, *a))
    out = tmp_path / "out"
    assert main(["--config", scene(tmp_path), "--out", str(out), "--no-pictures"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["model.h5", "model_summary.json"]
    assert "skipped the VTK files and pictures: pyvista is not installed" in capsys.readouterr().out


@pytest.mark.parametrize("extra, key", [
    ("radius_um = -10.0", "radius_um"),
    ("commissure_height_um = 10.0", "commissure_height_um"),
    ("n_radial = 2", "n_radial"),
    ("n_circumferential = 50", "n_circumferential"),
    ("n_leaflets = 3", "n_leaflets"),
])
def test_bad_valve_parameters_are_one_line_errors_naming_the_key(tmp_path, run_module, extra, key):
    text = SMALL.format(extra="").replace("n_circumferential = 48", "n_circumferential = 48\n" + extra) \
        if key != "n_circumferential" else SMALL.format(extra="").replace("48", "50")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    result = run_module("zfwarp.build_valve", "--config", str(path), "--out", str(tmp_path / "out"))
    one_line_error(result, 2, key)
    assert not (tmp_path / "out").exists()


def test_a_failed_solve_names_the_stage_and_writes_nothing(tmp_path, run_module):
    out = tmp_path / "out"
    result = run_module("zfwarp.build_valve", "--config", scene(tmp_path, "max_newton_iterations = 1"),
                        "--out", str(out))
    one_line_error(result, 1, "loaded solve", "||F||_2", "try")
    assert not out.exists()
    assert not list(tmp_path.glob(".out-*"))


def test_parameters_without_an_open_configuration_are_a_one_line_error(tmp_path, run_module):
    """alpha = 100 dyn is valid input the construction cannot open: the error names the stage."""
    out = tmp_path / "out"
    result = run_module("zfwarp.build_valve", "--config", scene(tmp_path, "alpha_dyn = 100.0"), "--out", str(out))
    one_line_error(result, 1, "open configuration", "free edge", "alpha")
    assert not out.exists()
