"""``python -m zfwarp.pictures``: every picture of a tiny synthetic run exists and is not blank."""

import json

import matplotlib.image
import numpy as np
import pytest

import zfwarp.output.pictures as pictures
from zfwarp.analysis.cycle import cycle_metrics
from zfwarp.fluid.grid import Grid
from zfwarp.output.pictures import PICTURES_3D, make_pictures
from zfwarp.output.timeseries import write_timeseries
from zfwarp.output.vtk import VTKSeries, fluid_image, structure_polydata
from zfwarp.valve.build import build_valve
from zfwarp.valve.config import ValveConfig

T, R = 0.32, 181.5e-4


def series():
    """Two cycles: forward flow while P_V > P_Ao, then backflow (the valve closes at T/2)."""
    t = np.arange(1, 641) * (2 * T / 640)
    q = 5e-3 * np.sin(2 * np.pi * t / T)
    p_ao = 1.2 + 0.5 * np.sin(2 * np.pi * t / T)
    return {"t_s": t, "p_v_mmhg": p_ao + 0.5 * np.sin(2 * np.pi * (t - 0.005) / T), "p_ao_mmhg": p_ao,
            "q_valve_ml_s": q, "q_outlet_ml_s": 0.9 * q}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    built = build_valve(ValveConfig(n_circumferential=12), None)
    data = series()
    write_timeseries(out / "timeseries.h5", data, {"cycle_s": T, "tube_radius_cm": R, "density_g_cm3": 1.0,
                                                   "viscosity_poise": 0.04, "scene": "tiny"})
    metrics = cycle_metrics(data, T, R, 1.0, 0.04)
    (out / "summary.json").write_text(json.dumps({"cycle": metrics["cycle"], "format_version": 2}))
    grid = Grid((8, 8, 16), 60e-4, (-0.024, -0.024, -0.03))
    x, y, _ = grid.face_coordinates(2)
    jet = np.clip(1.0 - (x[:, None] ** 2 + y[None, :] ** 2) / R ** 2, 0.0, None)[:, :, None]
    fluid, structure = VTKSeries(out / "vtk", "fluid"), VTKSeries(out / "vtk", "structure")
    for time_s, w_max in ((metrics["peak_systole_s"], 10.0), (metrics["diastole_s"], -0.5)):
        w = w_max * np.broadcast_to(jet, grid.face_shape(2))
        fluid.add(time_s, fluid_image(grid, np.zeros(grid.face_shape(0)), np.zeros(grid.face_shape(1)), w,
                                      np.zeros(grid.shape)))
        structure.add(time_s, structure_polydata(built.model, built.model.points_cm))
    return out


@pytest.fixture(autouse=True)
def small_pictures(monkeypatch):
    monkeypatch.setattr(pictures, "PANEL_PX", 200)
    monkeypatch.setattr(pictures, "DPI", 40)


def not_blank(path):
    image = matplotlib.image.imread(path)
    return image.ndim == 3 and image[..., :3].var() > 0


def test_every_picture_is_made_and_not_blank(run_dir, tmp_path):
    report = make_pictures(run_dir, tmp_path)
    assert report["metrics_error"] is None and not report["skipped"]
    assert set(report["written"]) == {"waveforms", *PICTURES_3D}
    for name in report["written"]:
        assert not_blank(tmp_path / f"{name}.png"), name


def test_matplotlib_draws_where_pyvista_cannot(run_dir, tmp_path, monkeypatch):
    def fail(*args):
        raise RuntimeError("no OpenGL context")
    monkeypatch.setattr(pictures, "_render_pyvista", fail)
    report = make_pictures(run_dir, tmp_path)
    assert all(report["written"][name] == "matplotlib" for name in PICTURES_3D)
    for name in PICTURES_3D:
        assert not_blank(tmp_path / f"{name}.png"), name


def test_without_snapshots_only_the_waveforms(run_dir, tmp_path, run_module):
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "timeseries.h5").write_bytes((run_dir / "timeseries.h5").read_bytes())
    result = run_module("zfwarp.pictures", str(bare))
    assert result.returncode == 0, result.stderr
    assert "wrote waveforms.png" in result.stdout
    assert all(f"skipped {name}.png" in result.stdout for name in PICTURES_3D)
    assert not_blank(bare / "pictures" / "waveforms.png")
    missing = run_module("zfwarp.pictures", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1 and "no timeseries.h5" in missing.stderr


def test_a_summary_of_format_1_counted_its_cycles_from_0():
    from zfwarp.output.pictures import _summary_cycle

    assert _summary_cycle({"cycle": 1}) == 2 and _summary_cycle({"cycle": 2, "format_version": 2}) == 2
    assert _summary_cycle({}) == -1 and _summary_cycle({"cycle": -1, "format_version": 1}) == -1
