"""The run's wiring: fluxes, the inlet waveform and the RCR outlet inside the time loop, the tube's
damping mask, and the default scene from the command line."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from zfwarp.config.scene import load_scene
from zfwarp.timestepping import FSIModel
from zfwarp.timestepping.model import scene_end_time_s

ROOT = Path(__file__).resolve().parent.parent

TUBE_SCENE = """
name = "tube_box"
precision = "float64"
[grid]
cells = [12, 12, 16]
h_cm = 4.0e-3
origin_cm = [-0.024, -0.024, -0.02]
[fluid]
[time]
dt_s = 2.0e-5
end_time_s = 1.0e-3
[pressure_solver]
rtol = 1e-10
[boundary.inlet]
shape = "disc"
radius_cm = 0.018
pressure_mmhg = 1.0
[boundary.outlet]
shape = "disc"
radius_cm = 0.018
[damping]
outside_radius_cm = 0.018
"""

RCR = """
[outlet]
parameters = "given"
r_p_dyn_s_cm5 = 2.0e5
c_cm5_dyn = 1.0e-8
r_d_dyn_s_cm5 = 2.0e6
p_wk_initial_mmhg = 0.3
startup = false
"""

WAVEFORM = f"""
[inlet]
waveform_file = "{ROOT / 'configs' / 'ventricular_pressure_reconstruction.csv'}"
cycle_s = 0.004
"""


def _simulation(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return FSIModel.from_scene(load_scene(path), device="cpu")


def test_fluxes_are_the_masked_sums_of_w_over_their_planes(tmp_path):
    sim = _simulation(tmp_path, TUBE_SCENE)
    grid = sim.fluid.grid
    w = np.random.default_rng(3).standard_normal(grid.face_shape(2))
    sim.fluid.state.velocity[2].assign(wp.array(w, dtype=wp.float64))
    q_in, q_plane, q_out = sim.fluxes_ml_s()
    x, y = grid.cell_centres(0), grid.cell_centres(1)
    disc = (x[:, None] ** 2 + y[None, :] ** 2) <= 0.018 ** 2  # no structure's chamber: the outlet lumen's disc
    area = grid.h_cm ** 2
    assert sim.flux_plane == 5  # z = 0 is 0.02 cm / 4e-3 cm = 5 faces above the inlet
    np.testing.assert_allclose(q_in, area * w[:, :, 0][sim.fluid.boundary.lumen_lo].sum(), rtol=1e-13)
    np.testing.assert_allclose(q_plane, area * w[:, :, 5][disc].sum(), rtol=1e-13)
    np.testing.assert_allclose(q_out, area * w[:, :, 16][sim.fluid.boundary.lumen_hi].sum(), rtol=1e-13)


def test_the_loop_drives_the_outlet_by_backward_euler_rcr_with_the_outlet_flux(tmp_path):
    """Replaying the Windkessel recurrence from the recorded outlet fluxes gives, step by step, the
    outlet pressures the fluid was given: P_Ao at step n+1 = P_wk^n + R_p Q^n."""
    sim = _simulation(tmp_path, TUBE_SCENE + RCR)
    records = [sim.step() for _ in range(40)]
    r_p, c, r_d, dt = 2.0e5, 1.0e-8, 2.0e6, 2.0e-5
    p_wk, q = 0.3 * 1333.22, 0.0
    for record in records:
        np.testing.assert_allclose(record.p_ao_dyn_cm2, p_wk + r_p * q, rtol=1e-13)
        q = record.q_outlet_ml_s
        p_wk = (c / dt * p_wk + q) / (c / dt + 1.0 / r_d)
    # the inflow really is pushing: 1 mmHg in, the Windkessel pressure rising from 0.3 mmHg
    assert records[-1].q_outlet_ml_s > 0 and p_wk > 0.3 * 1333.22
    # incompressible: what enters leaves (CG tolerance 1e-10)
    np.testing.assert_allclose(records[-1].q_inlet_ml_s, records[-1].q_outlet_ml_s, rtol=1e-7)


def test_an_outlet_updated_every_k_steps_advances_with_the_block_mean_flux(tmp_path):
    """[outlet] update_every_steps = 4: the outlet pressure holds for 4 steps, then the Windkessel
    takes one backward-Euler step of 4 dt with the mean of the 4 steps' outlet fluxes (read here
    after each step by ``fluxes_ml_s``, which must not disturb the block's sums)."""
    sim = _simulation(tmp_path, TUBE_SCENE + RCR + "update_every_steps = 4\n")
    r_p, c, r_d, dt, k = 2.0e5, 1.0e-8, 2.0e6, 2.0e-5, 4
    p_wk, q_mean, block = 0.3 * 1333.22, 0.0, []
    for n in range(1, 25):
        record = sim.step()
        np.testing.assert_allclose(record.p_ao_dyn_cm2, p_wk + r_p * q_mean, rtol=1e-13)
        block.append(sim.fluxes_ml_s()[2])
        if n % k == 0:
            q_mean = float(np.mean(block))
            np.testing.assert_allclose(record.q_outlet_ml_s, q_mean, rtol=1e-12)
            p_wk = (c / (k * dt) * p_wk + q_mean) / (c / (k * dt) + 1.0 / r_d)
            block = []
    assert q_mean > 0.0


def test_a_state_saved_inside_an_outlet_block_resumes_bit_for_bit(tmp_path):
    text = TUBE_SCENE + RCR + "update_every_steps = 4\n"
    first = _simulation(tmp_path, text)
    for _ in range(6):  # two steps into the second block
        first.step()
    second = _simulation(tmp_path, text)
    second.load_state_dict(first.state_dict())
    a = [first.step() for _ in range(7)]
    b = [second.step() for _ in range(7)]
    assert a == b
    np.testing.assert_array_equal(first.fluid.state.velocity[2].numpy(), second.fluid.state.velocity[2].numpy())


def test_the_inlet_pressure_is_the_waveform_at_the_end_of_each_step(tmp_path):
    sim = _simulation(tmp_path, TUBE_SCENE + WAVEFORM)
    for n in range(1, 11):
        record = sim.step()
        np.testing.assert_allclose(record.p_v_dyn_cm2, sim.inlet.pressure_dyn_cm2(n * 2.0e-5), rtol=1e-12)
    assert scene_end_time_s(load_scene(tmp_path / "scene.toml"), cycles=2.5) == 2.5 * 0.004


def test_damping_that_follows_the_tube_leaves_the_inlet_extender_open():
    """With follow_tube, a face 30 um outside the tube's radius is free in the extender (radius +50 um
    at the inlet) and damped at the annulus."""
    from zfwarp.fluid.boundary import FluidBoundary
    from zfwarp.fluid.config import BoundaryConfig, DampingConfig
    from zfwarp.fluid.grid import Grid
    from zfwarp.structure.builders import scene_chamber

    scene = load_scene(ROOT / "configs" / "zebrafish.toml")
    grid = Grid((40, 40, 64), 2.0e-3, (-0.04, -0.04, -0.03))
    boundary = FluidBoundary.from_config(grid, BoundaryConfig(), DampingConfig(follow_tube=True), 1.0, 1e-6,
                                         scene_chamber(scene).radius_cm)
    kappa_w = boundary.damping[2]
    x, y, z = grid.face_coordinates(2)
    i = int(np.argmin(np.abs(x - (scene.valve.radius_cm + 0.003))))
    j = int(np.argmin(np.abs(y)))
    r = np.hypot(x[i], y[j])
    assert scene.valve.radius_cm + 0.002 < r < scene.valve.radius_cm + 0.004
    assert kappa_w[i, j, 0] == 0.0                                   # z = -0.03: extender, radius + 50 um
    assert kappa_w[i, j, int(np.argmin(np.abs(z)))] == 0.25 / 1e-6   # z = 0: radius 181.5 um


def test_the_default_scene_runs_from_the_command_line(tmp_path, run_module):
    out = tmp_path / "run"
    result = run_module("zfwarp.simulate", "--device", "cpu", "--steps", "40", "--out", str(out), "--no-progress",
                        "--no-pictures")
    assert result.returncode == 0, result.stderr
    assert "R_p = 1.377e+05" in result.stdout and "C = 1.0029e-07" in result.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "zebrafish_small" and summary["steps"] == 40
    assert summary["structure_points"] > 1000
    scene = load_scene(ROOT / "configs" / "zebrafish_small.toml")
    waveform = scene.inlet.build()
    with h5py.File(out / "timeseries.h5") as f:
        t, p_v = f["t_s"][:], f["p_v_mmhg"][:]
        assert all(np.isfinite(f[name][:]).all() for name in f)
        assert f.attrs["cycle_s"] == 0.32
    np.testing.assert_allclose(p_v, waveform.pressure_mmhg(t), rtol=1e-12)
    with h5py.File(out / "structure.h5") as f:
        assert f["positions_cm"].shape[1:] == (len(f["point_index"]), 3)
    assert (out / "model.h5").is_file() and (out / "inlet_waveform_coefficients.txt").is_file()


def test_fields_become_the_paraview_series_and_report_says_why_there_are_no_metrics(tmp_path, run_module):
    """fields.h5 -> vtk/ (what python -m zfwarp.pictures does where pyvista is): the series holds
    every snapshot, with the faces averaged to the cells and the points as they were; a run shorter
    than a cycle gets no metrics, and says so."""
    import pyvista as pv

    from zfwarp.output.export import export_vtk
    from zfwarp.output.vtk import read_pvd

    scene = tmp_path / "scene.toml"
    scene.write_text((ROOT / "configs" / "zebrafish_small.toml").read_text() + "\n[output]\nfields_every_s = 8e-5\n")
    out = tmp_path / "run"
    result = run_module("zfwarp.simulate", "--config", str(scene), "--steps", "20", "--out", str(out),
                        "--no-progress", "--no-pictures")
    assert result.returncode == 0, result.stderr
    assert export_vtk(out) == 2
    with h5py.File(out / "fields.h5") as f:
        t, w, points = f["t_s"][:], f["w_cm_s"][1].astype(float), f["points_cm"][1].astype(float)
    assert [entry[0] for entry in read_pvd(out / "vtk" / "fluid.pvd")] == pytest.approx(list(t))
    image = pv.read(out / "vtk" / read_pvd(out / "vtk" / "fluid.pvd")[1][1])
    velocity = image.cell_data["velocity_cm_s"].reshape(20, 20, 40, 3, order="F")
    np.testing.assert_allclose(velocity[..., 2], 0.5 * (w[..., 1:] + w[..., :-1]), rtol=1e-6, atol=1e-7)
    lines = pv.read(out / "vtk" / read_pvd(out / "vtk" / "structure.pvd")[1][1])
    np.testing.assert_allclose(lines.points, points, rtol=1e-6)

    report = run_module("zfwarp.report", str(out))
    assert report.returncode == 0, report.stderr
    assert "too few for a cycle" in json.loads((out / "summary.json").read_text())["metrics_error"]


def test_a_scene_finds_its_waveform_from_any_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = load_scene(ROOT / "configs" / "zebrafish_small.toml")
    waveform = scene.inlet.build(scene.source)
    assert Path(waveform.source) == ROOT / "configs" / "ventricular_pressure_calibrated.csv"
    # the file holds the reconstruction with the calibrated p_sys and t_relax (its header)
    import dataclasses

    from zfwarp.boundary import reconstruction

    calibrated = dataclasses.replace(reconstruction.SHIPPED, p_sys_mmhg=2.33446, t_relax_s=0.195517)
    expected = reconstruction.smoothed_waveform(calibrated).stats_mmhg()["max"]
    assert waveform.stats_mmhg()["max"] == pytest.approx(expected, abs=1e-3)


def test_leaflet_tissue_volume_is_the_area_of_layer_ones_grid_times_the_thickness():
    """A band of 8 x 5 points around a circle of radius 10 um, rows 3 um apart, j periodic as around
    the annulus (plus a second layer and a tube point that must not count): 8 x 4 rectangles of the
    chord 2 r sin(pi / 8) by 3 um."""
    from types import SimpleNamespace

    from zfwarp.structure.model import KIND_LEAFLET, KIND_TUBE, leaflet_tissue_volume_cm3

    j, k = np.meshgrid(np.arange(8), np.arange(5), indexing="ij")
    jk = np.stack([j.ravel(), k.ravel()], axis=1)
    theta = 2 * np.pi * jk[:, 0] / 8
    band = np.stack([1e-3 * np.cos(theta), 1e-3 * np.sin(theta), 3e-4 * jk[:, 1]], axis=1)
    model = SimpleNamespace(points_cm=np.concatenate([band, 1.5 * band, [[1.0, 1.0, 1.0]]]),
                            point_jk=np.concatenate([jk, jk, [[-1, -1]]]),
                            point_layer=np.concatenate([np.zeros(40, int), np.ones(40, int), [-1]]),
                            point_kind=np.concatenate([np.full(80, KIND_LEAFLET), [KIND_TUBE]]))
    area = 32 * 2e-3 * np.sin(np.pi / 8) * 3e-4
    assert leaflet_tissue_volume_cm3(model, 6.0e-4) == pytest.approx(area * 6.0e-4, rel=1e-12)
