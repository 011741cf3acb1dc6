"""The files of one short valve run open in other tools and in ``zfwarp.open_run``: field snapshots by
default also in a run far shorter than a cycle; xarray opens timeseries.h5, structure.h5 and
fields.h5 with named dimensions, coordinates and units; pyvista and VTK's XDMF reader open
fields.xdmf with the leaflets as quads; ``open_run`` gives the summary, the series, the fields and
pyvista meshes of a snapshot.

The run: a 12 x 12 x 16 box with a 24-point valve (tests/test_resume.py's scene) and the cycle of
the default scene, 0.32 s, so 30 steps are a small part of it (about 3 s on the CPU).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

import zfwarp
from zfwarp.config.errors import ConfigError
from zfwarp.output.config import OutputConfig
from zfwarp.output.writers import COLUMNS, MIN_FIELD_SNAPSHOTS, MIN_STRUCTURE_SNAPSHOTS, scene_cadences
from zfwarp.simulate import main as simulate_main
from zfwarp.structure.model import leaflet_quads, load_h5

xr = pytest.importorskip("xarray")  # in the [test] extra, with its HDF5 engine h5netcdf

ROOT = Path(__file__).resolve().parent.parent
DT_S, STEPS = 2.0e-5, 30
SCENE = f"""
name = "open_run_valve"
precision = "float64"
[grid]
cells = [12, 12, 16]
h_cm = 4.0e-3
origin_cm = [-0.024, -0.024, -0.02]
[fluid]
viscosity_poise = 0.04
[time]
dt_s = {DT_S}
end_time_s = 0.32
[pressure_solver]
rtol = 1e-10
[boundary.inlet]
shape = "disc"
radius_cm = 0.01815
[boundary.outlet]
shape = "disc"
radius_cm = 0.01815
[damping]
outside_radius_cm = 0.01815
[inlet]
waveform_file = "{ROOT / 'configs' / 'ventricular_pressure_reconstruction.csv'}"
cycle_s = 0.32
[outlet]
parameters = "derived"
[ib]
delta = "IB_4"
[valve]
n_circumferential = 24
n_layers = 1
[output]
pictures = false
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """30 steps of the default cadence: 16 field snapshots a cycle would be one every 1000 steps."""
    scene = tmp_path_factory.mktemp("scene") / "scene.toml"
    scene.write_text(SCENE)
    out = tmp_path_factory.mktemp("open_run") / "run"
    assert simulate_main(["--config", str(scene), "--out", str(out), "--steps", str(STEPS), "--no-progress",
                          "--no-pictures"]) == 0
    return out


def _cadence(steps: int, writer: str = "fields", cycle_s: float | None = 0.32, **output) -> int:
    scene, model = SimpleNamespace(output=OutputConfig(**output)), SimpleNamespace(dt_s=DT_S, cycle_s=cycle_s)
    return scene_cadences(scene, model, steps)[writer]


def test_field_snapshots_by_default_at_least_four_a_run_and_its_last_step(run):
    # 30 // 4 = 7 steps apart, and the last step
    with h5py.File(run / "fields.h5") as f:
        np.testing.assert_allclose(f["t_s"][()], DT_S * np.array([7, 14, 21, 28, 30]), rtol=1e-12)
        assert f["w_cm_s"].shape[0] == f["points_cm"].shape[0] == 5
        assert (f.attrs["snapshot_every_steps"], f.attrs["snapshot_at_step"]) == (7, STEPS)
    # a cycle (16000 steps) keeps 16 a cycle; fields_from_s counts from its step; an explicit interval
    # is kept as it is, however long
    assert _cadence(16000) == 1000 and _cadence(200) == 200 // MIN_FIELD_SNAPSHOTS
    assert _cadence(16000, fields_from_s=0.3) == (16000 - 15000) // MIN_FIELD_SNAPSHOTS
    assert _cadence(200, fields_every_s=0.02) == 1000 and _cadence(640, cycle_s=None) == 40
    # leaflet snapshots: 64 a cycle, at least MIN_STRUCTURE_SNAPSHOTS a run, an explicit interval as it is
    assert _cadence(16000, "structure") == 250 and _cadence(800, "structure") == 800 // MIN_STRUCTURE_SNAPSHOTS
    assert _cadence(800, "structure", structure_every_s=0.02) == 1000


def _open(path):
    return xr.open_dataset(path, engine="h5netcdf", phony_dims="access")


def test_xarray_opens_every_file_with_named_dimensions_and_units(run):
    model = load_h5(run / "model.h5")
    n = model.n_points
    with h5py.File(run / "fields.h5") as f, _open(run / "fields.h5") as ds:
        nx, ny, nz = (int(c) for c in f.attrs["cells"])
        assert dict(ds.sizes) == {"t_s": 5, "x_cm": nx, "y_cm": ny, "z_cm": nz, "x_face_cm": nx + 1,
                                  "y_face_cm": ny + 1, "z_face_cm": nz + 1, "point_index": n, "component": 3}
        assert ds["u_cm_s"].dims == ("t_s", "x_face_cm", "y_cm", "z_cm")
        assert ds["w_cm_s"].dims == ("t_s", "x_cm", "y_cm", "z_face_cm")
        assert ds["p_dyn_cm2"].dims == ("t_s", "x_cm", "y_cm", "z_cm")
        assert ds["points_cm"].dims == ("t_s", "point_index", "component")
        assert {name: ds[name].attrs["units"] for name in ("u_cm_s", "p_dyn_cm2", "points_cm", "t_s", "x_face_cm")} \
            == {"u_cm_s": "cm/s", "p_dyn_cm2": "dyn/cm^2", "points_cm": "cm", "t_s": "s", "x_face_cm": "cm"}
        h, origin = float(f.attrs["h_cm"]), f.attrs["origin_cm"]
        np.testing.assert_allclose(ds["x_cm"], origin[0] + h * (np.arange(nx) + 0.5), rtol=1e-12)
        np.testing.assert_allclose(ds["z_face_cm"], origin[2] + h * np.arange(nz + 1), rtol=1e-12)
        assert ds["component"].values.tolist() == ["x", "y", "z"]
        np.testing.assert_array_equal(ds["point_index"], np.arange(n))
        np.testing.assert_array_equal(ds["w_cm_s"].isel(t_s=-1), f["w_cm_s"][-1])
        # the velocity at a face picked by its coordinates is the array's at that face's indices
        picked = ds["w_cm_s"].sel(x_cm=origin[0] + 5.5 * h, y_cm=origin[1] + 6.5 * h, z_face_cm=origin[2] + 8 * h,
                                  method="nearest")
        np.testing.assert_array_equal(picked, f["w_cm_s"][:, 5, 6, 8])
        assert np.abs(picked).max() > 0
        # every dataset at the top level: what it is and, but for the component letters, its unit
        for name, dataset in f.items():
            if isinstance(dataset, h5py.Dataset):
                assert dataset.attrs["long_name"], name
                assert ("units" in dataset.attrs) == (name != "component"), name
    with h5py.File(run / "structure.h5") as f, _open(run / "structure.h5") as ds:
        # 30 // MIN_STRUCTURE_SNAPSHOTS = 1: every step (the default 64 a cycle is 250 steps apart)
        np.testing.assert_allclose(f["t_s"][()], DT_S * np.arange(1, STEPS + 1), rtol=1e-12)
        leaflets = f["point_index"][()]
        assert dict(ds.sizes) == {"t_s": f["t_s"].shape[0], "point_index": len(leaflets), "component": 3}
        assert ds["positions_cm"].dims == ("t_s", "point_index", "component")
        assert ds["positions_cm"].attrs["units"] == "cm" and ds["point_index"].attrs["units"] == "1"
        np.testing.assert_array_equal(ds["point_index"], leaflets)
        np.testing.assert_array_equal(ds["positions_cm"].sel(point_index=leaflets[-1]), f["positions_cm"][:, -1])
    with _open(run / "timeseries.h5") as ds:  # a row every 0.32 s / 2000 = 8 steps
        assert dict(ds.sizes) == {"t_s": 3} and set(ds.data_vars) == set(COLUMNS) - {"t_s"}
        assert ds["q_valve_ml_s"].attrs == {"units": "ml/s", "long_name": COLUMNS["q_valve_ml_s"]}
        assert ds["step"].values.tolist() == [8, 16, 24]
        np.testing.assert_allclose(ds["t_s"], DT_S * ds["step"], rtol=1e-12)
    for name in ("fields.h5", "structure.h5", "timeseries.h5"):
        with _open(run / name) as ds:
            assert not [d for d in ds.sizes if str(d).startswith("phony_dim")], name


def test_pyvista_and_vtk_read_fields_xdmf_with_the_leaflets_as_quads(run):
    pv = pytest.importorskip("pyvista")
    vtk = pytest.importorskip("vtkmodules.all")
    model = load_h5(run / "model.h5")
    quads = leaflet_quads(model)
    assert len(quads) > 0 and not (run / "fields.xmf").exists()
    with h5py.File(run / "fields.h5") as f:
        points, p = f["points_cm"][()], f["p_dyn_cm2"][()]
    reader = vtk.vtkXdmfReader() if hasattr(vtk, "vtkXdmfReader") else vtk.vtkXdmf3Reader()
    reader.SetFileName(str(run / "fields.xdmf"))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    np.testing.assert_allclose(times, DT_S * np.array([7, 14, 21, 28, 30]), rtol=1e-12)
    reader.UpdateTimeStep(times[-1])
    by_vtk = pv.wrap(reader.GetOutputDataObject(0))
    # pyvista.read gives the first instant
    for blocks, s in ((pv.read(run / "fields.xdmf"), 0), (by_vtk, -1)):
        assert list(blocks.keys()) == ["fluid", "structure"]
        structure, fluid = blocks["structure"], blocks["fluid"]
        assert structure.n_points == model.n_points and structure.n_cells == model.n_links + len(quads)
        np.testing.assert_array_equal(structure.points, points[s])
        lines = structure.celltypes == pv.CellType.POLY_LINE
        assert lines.sum() == model.n_links and (structure.celltypes[~lines] == pv.CellType.QUAD).all()
        # the cells in the .vtp's order: the links, then the quads of leaflet_quads
        cells = structure.cell_connectivity
        np.testing.assert_array_equal(cells[:2 * model.n_links].reshape(-1, 2), model.link_ends)
        np.testing.assert_array_equal(cells[2 * model.n_links:].reshape(-1, 4), quads)
        np.testing.assert_array_equal(structure.point_data["layer"], model.point_layer)
        np.testing.assert_array_equal(structure.point_data["kind"], model.point_kind)
        np.testing.assert_array_equal(structure.cell_data["direction"],
                                      np.concatenate([model.link_direction, np.full(len(quads), -1)]))
        assert fluid.n_cells == p[s].size
        np.testing.assert_array_equal(fluid.cell_data["pressure_dyn_cm2"], p[s].ravel(order="F"))


def test_open_run_gives_the_summary_the_series_the_fields_and_the_meshes_of_a_snapshot(run, monkeypatch):
    with zfwarp.open_run(run) as opened, h5py.File(run / "fields.h5") as f:
        assert opened.summary == json.loads((run / "summary.json").read_text())
        series = opened.timeseries
        assert series["q_valve_ml_s"].dims == ("t_s",) and series["q_valve_ml_s"].attrs["units"] == "ml/s"
        with h5py.File(run / "timeseries.h5") as g:
            np.testing.assert_array_equal(series["t_s"], g["t_s"][()])
            np.testing.assert_array_equal(series["q_valve_ml_s"], g["q_valve_ml_s"][()])
        np.testing.assert_array_equal(opened.times_s, f["t_s"][()])
        np.testing.assert_array_equal(opened.fields["p_dyn_cm2"].isel(t_s=2), f["p_dyn_cm2"][2])
        assert opened.structure["positions_cm"].dims == ("t_s", "point_index", "component")
        model = opened.structure_model
        assert model.n_points == f["points_cm"].shape[1]

        fluid, structure, time_s = opened.snapshot(-1)
        assert time_s == f["t_s"][-1]
        assert tuple(fluid.dimensions) == tuple(int(n) + 1 for n in f.attrs["cells"])
        np.testing.assert_array_equal(fluid.cell_data["pressure_dyn_cm2"], f["p_dyn_cm2"][-1].ravel(order="F"))
        np.testing.assert_allclose(structure.points, f["points_cm"][-1], rtol=1e-7)
        assert structure.n_cells == model.n_links + len(leaflet_quads(model))
        assert opened.snapshot(0).time_s == f["t_s"][0]
        with pytest.raises(IndexError, match="holds 5 snapshots"):
            opened.snapshot(5)
        text = repr(opened)
        assert "'open_run_valve'" in text and f"{STEPS} steps" in text and "5 field snapshots" in text

    with pytest.raises(ConfigError, match="no timeseries.h5, expected a run directory of zfwarp simulate"):
        zfwarp.open_run(run.parent)
    with pytest.raises(ConfigError, match="not a directory"):
        zfwarp.open_run(run / "summary.json")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "xarray" else real(name, *a))
    with pytest.raises(ModuleNotFoundError, match="^Run's timeseries.h5 needs xarray: pip install xarray$"):
        zfwarp.open_run(run).timeseries
