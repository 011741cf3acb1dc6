"""Structures other than the valve, run: a pressurised spherical membrane at rest against the Laplace
law (examples/laplace_sphere.py), IBAMR's files of two shapes (examples/ibamr_shapes.py) run by
``zfwarp simulate`` as they are, and a flap with beams in a channel (examples/flap_in_channel.py)."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from zfwarp.config.scene import load_scene
from zfwarp.simulate import main as simulate
from zfwarp.structure.ibamr import read_ibamr
from zfwarp.structure.leaflets import is_valve
from zfwarp.structure.model import LAW_SPRING, load_h5
from zfwarp.timestepping import scene_structure

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_a_pressurised_sphere_at_rest_holds_the_laplace_jump():
    """16^3 cells, 1692 points, 100 steps: the jump is 2 sigma / R to 0.5 % (measured -0.14 %)."""
    result = runpy.run_path(str(EXAMPLES / "laplace_sphere.py"))["pressure_jump"]()
    assert result["steps"] == 100 and result["laplace_dyn_cm2"] == pytest.approx(2 * 10.0 / 0.003)
    assert abs(result["relative_error"]) < 5e-3, result


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    out = tmp_path_factory.mktemp("shapes")
    return out, runpy.run_path(str(EXAMPLES / "ibamr_shapes.py"))["write_shapes"](out)


def test_the_sphere_read_from_ibamrs_files_is_the_sphere_builders(shapes):
    out, _ = shapes
    built, _ = scene_structure(load_scene(EXAMPLES / "sphere_membrane.toml"))
    read = read_ibamr(out, "sphere_membrane")
    for name in ("points_cm", "link_ends", "link_law", "link_rest_length_cm", "link_kappa_dyn"):
        np.testing.assert_array_equal(getattr(read, name), getattr(built, name))
    assert read.n_targets == 0 and not (out / "sphere_membrane.target").exists()  # IBAMR refuses an empty file


def test_ibamr_ex1s_shell_has_the_counts_and_constants_its_files_state(shapes):
    out, _ = shapes
    shell = read_ibamr(out, "ibamr_ex1")
    assert (shell.n_points, shell.n_links) == (362, 1080)
    assert np.all(shell.link_law == LAW_SPRING) and np.all(shell.link_kappa_dyn == 0.25)
    assert np.all(shell.link_rest_length_cm == 0.0)
    np.testing.assert_allclose(shell.points_cm.mean(axis=0), 0.5, atol=1e-15)
    np.testing.assert_allclose(shell.points_cm.max(axis=0) - 0.5, [0.25, 0.2, 0.15], rtol=1e-12)


@pytest.mark.parametrize("name, pictures", [("ibamr_ex1", False), ("ibamr_sphere", True)])
def test_zfwarp_simulate_runs_each_scene_of_ibamr_files(shapes, tmp_path, capsys, name, pictures):
    _, scenes = shapes
    out = tmp_path / "run"
    args = ["--scene", str(scenes[name]), "--device", "cpu", "--steps", "3", "--out", str(out), "-q"]
    assert simulate(args + ([] if pictures else ["--no-pictures"])) == 0
    printed = capsys.readouterr().out
    model = load_h5(out / "model.h5")
    assert model.metadata["builder"] == "ibamr" and not is_valve(model)
    assert f"structure: {model.n_points} points, {model.n_links} links, 0 targets (read from " in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 3 and summary["structure_points"] == model.n_points
    if pictures:  # the links as VTK, the waveforms; the leaflet pictures say why they are not there
        assert (out / "vtk" / "structure.pvd").is_file() and (out / "pictures" / "waveforms.png").is_file()
        assert "skipped mechanics.png: the leaflet pictures: for a valve only" in printed


def test_the_flap_in_the_channel_bends_downstream_from_its_clamped_base():
    """examples/flap_in_channel.py for 30 steps (3 ms): its top edge moves downstream, faster and
    faster as the flow starts, and hardly across the flow."""
    example = runpy.run_path(str(EXAMPLES / "flap_in_channel.py"))
    moved = example["run"](30, report=lambda line: None)
    downstream = moved[:, 2]
    assert len(moved) == 10 and downstream[0] > 0 and np.all(np.diff(downstream) > 0), downstream
    assert np.abs(moved[:, :2]).max() < 0.1 * downstream[-1]  # along the flow, not across it
