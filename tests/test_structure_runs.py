"""Structures other than the valve, run: a pressurised spherical membrane at rest against the Laplace
law (examples/laplace_sphere.py), IBAMR's files of two shapes (examples/ibamr_shapes.py) run by
``zfwarp simulate`` as they are, a flap with beams in a channel (examples/flap_in_channel.py), and
the builder docs/architecture.md adds as one module and a scene."""

from __future__ import annotations

import json
import re
import runpy
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from zfwarp.config.scene import load_scene
from zfwarp.config.units import mmhg_to_dyn_cm2
from zfwarp.simulate import main as simulate
from zfwarp.structure.ibamr import read_ibamr
from zfwarp.structure.leaflets import is_valve
from zfwarp.structure.model import LAW_SPRING, load_h5
from zfwarp.timestepping import scene_structure

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def _newest_checkpoint(run: Path) -> dict[str, np.ndarray]:
    with h5py.File(sorted(run.glob("checkpoint_*.h5"))[-1]) as f:
        return {name: f["arrays"][name][...] for name in f["arrays"]}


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


def _simulate(scene: Path, out: Path, steps: int, capsys, pictures: bool = False) -> str:
    args = ["--scene", str(scene), "--device", "cpu", "--steps", str(steps), "--out", str(out), "-q"]
    assert simulate(args + ([] if pictures else ["--no-pictures"])) == 0
    return capsys.readouterr().out


def test_zfwarp_simulate_runs_ibamr_ex1s_files_and_the_shell_rounds_up(shapes, tmp_path, capsys):
    """IBAMR ex1's files, 3 steps: the run names what it read, and the shell, an ellipsoid of
    zero-rest-length springs, moves toward a sphere: its longest axis shortens, its shortest
    lengthens."""
    _, scenes = shapes
    out = tmp_path / "run"
    printed = _simulate(scenes["ibamr_ex1"], out, 3, capsys)
    model = load_h5(out / "model.h5")
    assert model.metadata["builder"] == "ibamr" and not is_valve(model)
    assert f"structure: {model.n_points} points, {model.n_links} links, 0 targets (read from " in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 3 and summary["structure_points"] == model.n_points
    extent = np.ptp(_newest_checkpoint(out)["ib_positions"], axis=0) / np.ptp(model.points_cm, axis=0) - 1.0
    assert extent[0] < extent[1] < extent[2] and extent[0] < 0 < extent[2], extent  # measured -1.8, -0.2, +1.8 %


def test_the_sphere_read_from_ibamrs_files_runs_as_the_sphere_builders_to_the_bit(shapes, tmp_path, capsys):
    """examples/sphere_membrane.toml and the scene that reads its IBAMR files, 3 steps each: every
    checkpoint array and time-series column the same bits; the files' run draws the links as VTK
    and says why the leaflet pictures are not there."""
    _, scenes = shapes
    printed = _simulate(scenes["ibamr_sphere"], tmp_path / "files", 3, capsys, pictures=True)
    _simulate(EXAMPLES / "sphere_membrane.toml", tmp_path / "builder", 3, capsys)
    files, built = (_newest_checkpoint(tmp_path / run) for run in ("files", "builder"))
    assert set(files) == set(built) and "ib_positions" in files
    for name in files:
        assert files[name].tobytes() == built[name].tobytes(), name
    with h5py.File(tmp_path / "files" / "timeseries.h5") as f, h5py.File(tmp_path / "builder" / "timeseries.h5") as g:
        assert set(f) == set(g)
        for name in f:
            assert f[name][...].tobytes() == g[name][...].tobytes(), name
    assert (tmp_path / "files" / "vtk" / "structure.pvd").is_file()
    assert (tmp_path / "files" / "pictures" / "waveforms.png").is_file()
    assert "skipped mechanics.png: the leaflet pictures: for a valve only" in printed


def test_the_flap_in_the_channel_bends_downstream_from_its_clamped_base():
    """examples/flap_in_channel.py for 30 steps (3 ms): its top edge moves downstream, faster and
    faster as the flow starts, and hardly across the flow; while its springs hardly pull yet it
    moves with the fluid the pressure drop accelerates from rest, G t^2 / (2 rho), to 10 %
    (measured +1.7 % at 0.3 ms to +5.0 % at 3 ms: the tethered base and the walls speed up the
    flow over its edge); and as the stored run (tests/data/flap_in_channel_30_steps.json), to 1e-6
    of its largest displacement (float64)."""
    example = runpy.run_path(str(EXAMPLES / "flap_in_channel.py"))
    moved = example["run"](30, report=lambda line: None)
    downstream = moved[:, 2]
    assert len(moved) == 10 and downstream[0] > 0 and np.all(np.diff(downstream) > 0), downstream
    assert np.abs(moved[:, :2]).max() < 0.1 * downstream[-1]  # along the flow, not across it
    scene = example["SCENE"]
    inlet = scene["boundary"]["inlet"]["pressure_mmhg"] - scene["boundary"]["outlet"]["pressure_mmhg"]
    gradient_dyn_cm3 = mmhg_to_dyn_cm2(inlet) / (scene["grid"]["cells"][2] * scene["grid"]["h_cm"])
    t_s = scene["time"]["dt_s"] * 3 * np.arange(1, 11)
    plug_cm = gradient_dyn_cm3 * t_s ** 2 / (2 * scene["fluid"]["density_g_cm3"])
    assert np.all(np.abs(downstream / plug_cm - 1) < 0.1), downstream / plug_cm
    stored = np.array(json.loads((ROOT / "tests" / "data" / "flap_in_channel_30_steps.json").read_text())[
        "top_edge_displacement_cm"])
    np.testing.assert_allclose(moved, stored, rtol=0, atol=1e-6 * np.abs(stored).max())


# A process whose structure builders include the page's module, as if it were a file beside them
# (the registry is made when the package is imported: a fresh process, the package's folders
# extended before its import)
WITH_BUILDER = """
import importlib.util, sys
spec = importlib.util.find_spec("zfwarp.structure.builders")
spec.submodule_search_locations.append(sys.argv[1])
builders = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = builders
spec.loader.exec_module(builders)
from zfwarp.simulate import main
sys.exit(main(sys.argv[2:]))
"""


def test_the_architecture_pages_structure_is_one_module_and_a_scene(tmp_path):
    """docs/architecture.md's ring builder and its scene, as the page gives them: ``zfwarp
    simulate`` runs them with nothing else changed, 10 steps, and the ring of zero-rest-length
    springs shrinks about its centre in its plane."""
    page = (ROOT / "docs" / "architecture.md").read_text()
    section = page[page.index("## Adding a structure"):]
    module = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scene = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    (tmp_path / "ring.py").write_text(module)
    (tmp_path / "ring.toml").write_text(scene)
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-c", WITH_BUILDER, str(tmp_path), "--scene", str(tmp_path / "ring.toml"),
                             "--device", "cpu", "--steps", "10", "--out", str(out), "--no-pictures", "-q"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "built by the ring builder" in result.stdout
    built = load_h5(out / "model.h5").points_cm
    moved = _newest_checkpoint(out)["ib_positions"]
    centre = np.array([0.08, 0.08, 0.04])
    shrunk = 0.05 - np.linalg.norm((moved - centre)[:, :2], axis=1)  # measured 2.77e-5 to 2.81e-5 cm
    assert 0 < shrunk.min() and shrunk.max() < 1.1 * shrunk.min(), (shrunk.min(), shrunk.max())
    assert np.abs(moved.mean(axis=0) - centre).max() < 1e-3 * shrunk.min()  # measured 3e-5 of it
    np.testing.assert_allclose(moved[:, 2], built[:, 2], rtol=0, atol=1e-15)  # in its plane, the box's mid-plane


def test_a_second_builder_of_a_shipped_name_is_refused(tmp_path):
    """A module beside the builders whose ``Builder`` takes a shipped builder's name: the registry
    names it and the name, rather than one of the two hiding the other."""
    (tmp_path / "other_tube.py").write_text("from zfwarp.structure.builders import Builder\n\n"
                                            "BUILDER = Builder('tube', 'another tube', None, None)\n")
    result = subprocess.run([sys.executable, "-c", WITH_BUILDER, str(tmp_path), "--help"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode != 0
    assert ("two structure builders are named 'tube', in zfwarp.structure.builders.other_tube and zfwarp.structure."
            "builders.tube: expected one") in result.stderr, result.stderr
