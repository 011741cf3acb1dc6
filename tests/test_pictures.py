"""``zfwarp pictures``: every picture and the movie of a tiny synthetic run exist and are not blank, the
flow figures' instants lie evenly in the analysed cycle, the mechanics pairs share a colour range; and
``zfwarp report`` on the same synthetic series marks each paper metric calibrated or predicted."""

import json

import imageio.v3 as iio
import numpy as np
import pytest

import zfwarp.output.render3d as render3d
from zfwarp.analysis.cycle import cycle_metrics, cycle_phase
from zfwarp.config.errors import ConfigError
from zfwarp.fluid.grid import Grid
from zfwarp.output.pictures import FIELD_NAMES, PICTURES_3D, make_pictures, mechanics_panels
from zfwarp.output.render3d import Snapshot, percentile_range
from zfwarp.output.timeseries import write_timeseries
from zfwarp.output.vtk import VTKSeries, fluid_image, read_pvd, structure_polydata
from zfwarp.pictures import main as pictures_main
from zfwarp.valve.build import build_valve
from zfwarp.valve.config import ValveConfig

T, R = 0.32, 181.5e-4
SNAPSHOTS_PER_CYCLE = 6


def series():
    """Two cycles: forward flow while P_V > P_Ao, then backflow (the valve closes at T/2)."""
    t = np.arange(1, 641) * (2 * T / 640)
    q = 5e-3 * np.sin(2 * np.pi * t / T)
    p_ao = 1.2 + 0.5 * np.sin(2 * np.pi * t / T)
    return {"t_s": t, "p_v_mmhg": p_ao + 0.5 * np.sin(2 * np.pi * (t - 0.005) / T), "p_ao_mmhg": p_ao,
            "q_valve_ml_s": q, "q_outlet_ml_s": 0.9 * q}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """Snapshots through cycle 2 (the analysed one) and one in cycle 1: a jet that follows the flow, and
    the leaflets scaled about the annulus centre so that their stretch changes through the cycle."""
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
    for time_s in (0.5 * T, *(T + np.arange(SNAPSHOTS_PER_CYCLE) * T / SNAPSHOTS_PER_CYCLE)):
        beat = np.sin(2 * np.pi * time_s / T)
        w = 10.0 * beat * np.broadcast_to(jet, grid.face_shape(2))
        fluid.add(time_s, fluid_image(grid, np.zeros(grid.face_shape(0)), np.zeros(grid.face_shape(1)), w,
                                      np.zeros(grid.shape)))
        structure.add(time_s, structure_polydata(built.model, built.model.points_cm * (1.0 - 0.05 * beat)))
    return out


@pytest.fixture(autouse=True)
def small_pictures(monkeypatch):
    monkeypatch.setattr(render3d, "PANEL_PX", 128)
    monkeypatch.setattr(render3d, "DPI", 40)


@pytest.fixture(scope="module")
def made(run_dir, tmp_path_factory):
    """The pictures and the movie, default options (pyvista where it renders here)."""
    out = tmp_path_factory.mktemp("pictures")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(render3d, "PANEL_PX", 128)
        patch.setattr(render3d, "DPI", 40)
        report = make_pictures(run_dir, out)
    return out, report


def not_blank(path):
    image = iio.imread(path, index=0)          # a movie's first frame
    return image.ndim == 3 and image[..., :3].var() > 0


def movie_files():
    import importlib.util
    return {"valve_cycle.gif"} | ({"valve_cycle.mp4"} if importlib.util.find_spec("imageio_ffmpeg") else set())


def test_every_picture_and_the_movie_are_made_and_not_blank(made):
    out, report = made
    assert report["metrics_error"] is None and not report["skipped"]
    assert set(report["written"]) == {"waveforms.png", *PICTURES_3D, *movie_files()}
    for name in report["written"]:
        assert not_blank(out / name), name
    assert json.loads((out / "pictures.json").read_text())["instants_s"] == report["instants_s"]


def test_instants_lie_evenly_in_the_analysed_cycle(run_dir, tmp_path):
    assert pictures_main([str(run_dir), "--out", str(tmp_path), "--instants", "3", "--no-movie"]) == 0
    index = json.loads((tmp_path / "pictures.json").read_text())
    start, end = index["cycle_window_s"]
    assert (start, end) == pytest.approx((T, 2 * T))
    instants = np.array(index["instants_s"])
    assert len(instants) == 3 and np.all(np.diff(instants) > 0) and np.all((instants >= start) & (instants < end))
    assert instants == pytest.approx(T + np.arange(3) * T / 3)          # every other of the 6 snapshots
    metrics = cycle_metrics(series(), T, R, 1.0, 0.04)
    assert index["phases"] == [cycle_phase(t, metrics) for t in instants]
    assert index["skipped"] == {"movie": "--no-movie"} and not (tmp_path / "valve_cycle.gif").exists()
    if index["written"]["flow_cycle.png"] == "pyvista":    # three views by three instants
        assert iio.imread(tmp_path / "flow_cycle.png").shape[:2] == (3 * 128, 3 * 128)
    with pytest.raises(ConfigError, match=r"--instants 7: expected 1 to 6, the fluid snapshots in cycle 2"):
        make_pictures(run_dir, tmp_path, instants=7, movie=False)


def test_systole_and_diastole_share_one_colour_range_per_quantity(made):
    ranges = made[1]["colour_ranges"]["mechanics.png"]
    assert len(ranges) == 6
    for field, by_phase in ranges.items():   # the series' valve never closes: no diastole, named so
        assert set(by_phase) == {"systole", "no closure, peak load"}, field
        assert by_phase["systole"] == by_phase["no closure, peak load"], field
    names = [FIELD_NAMES[key].format(d=d) for key in FIELD_NAMES for d in ("circ", "radial")]
    diastole = {name: np.linspace(1.0, 2.0, 12).reshape(4, 3) for name in names}
    systole = {name: 0.5 * values for name, values in diastole.items()}
    panels, ranges = mechanics_panels({"systole": Snapshot(0.1, np.zeros((4, 3, 3)), systole, None),
                                       "diastole": Snapshot(0.2, np.zeros((4, 3, 3)), diastole, None)})
    both = percentile_range(systole[names[0]], diastole[names[0]])
    assert both[0] < percentile_range(diastole[names[0]])[0] and both[1] > percentile_range(systole[names[0]])[1]
    assert len(panels) == 12 and all(panel.clim == both for panel in panels)
    assert ranges == {name: {"systole": both, "diastole": both} for name in names}


def test_the_movie_has_one_frame_per_snapshot(made, run_dir):
    frames = iio.imread(made[0] / "valve_cycle.gif", index=None)
    assert frames.shape[0] == len(read_pvd(run_dir / "vtk" / "fluid.pvd")) == SNAPSHOTS_PER_CYCLE + 1


def test_matplotlib_draws_every_file_where_pyvista_cannot(run_dir, tmp_path, monkeypatch):
    def fail(*args):
        raise RuntimeError("no OpenGL context")
    monkeypatch.setattr(render3d, "_render_pyvista", fail)
    report = make_pictures(run_dir, tmp_path, instants=2)
    assert set(report["written"]) == {"waveforms.png", *PICTURES_3D, *movie_files()}
    assert all(renderer == "matplotlib" for renderer in report["written"].values())
    for name in report["written"]:
        assert not_blank(tmp_path / name), name
    assert iio.imread(tmp_path / "valve_cycle.gif", index=None).shape[0] == SNAPSHOTS_PER_CYCLE + 1


def test_without_snapshots_only_the_waveforms(run_dir, tmp_path, run_module):
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "timeseries.h5").write_bytes((run_dir / "timeseries.h5").read_bytes())
    result = run_module("zfwarp.pictures", str(bare))
    assert result.returncode == 0, result.stderr
    assert "wrote waveforms.png" in result.stdout
    assert all(f"skipped {name}: no VTK snapshots (vtk/fluid.pvd, vtk/structure.pvd) and no fields.h5 to make them "
               "from" in result.stdout for name in (*PICTURES_3D, "movie"))
    assert not_blank(bare / "pictures" / "waveforms.png")
    missing = run_module("zfwarp.pictures", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1 and "no timeseries.h5" in missing.stderr


def test_a_run_that_wrote_no_field_snapshots_is_told_why_and_what_to_set(run_dir, tmp_path, capsys):
    """fields.h5 as a run of 640 rows leaves it when its snapshots are every 1000 steps from step 700."""
    import h5py

    (tmp_path / "timeseries.h5").write_bytes((run_dir / "timeseries.h5").read_bytes())
    with h5py.File(tmp_path / "fields.h5", "w") as f:
        f.create_dataset("t_s", shape=(0,), maxshape=(None,), dtype="f8")
        f.attrs.update(snapshot_every_steps=1000, snapshot_from_step=700, snapshot_at_step=-1)
    assert pictures_main([str(tmp_path), "--no-movie"]) == 0
    printed = capsys.readouterr().out
    assert "VTK snapshots from fields.h5" not in printed and not (tmp_path / "vtk").exists()
    why = ("fields.h5 holds no snapshots: the run wrote none because it ended at t = 0.64 s, before its first field "
           "snapshot at step 1000 (every 1000 steps from step 700, [output] fields_from_s); set [output] "
           "fields_every_s (or an earlier fields_from_s) or run longer")
    assert all(f"skipped {name}: {why}" in printed for name in PICTURES_3D)
    assert json.loads((tmp_path / "pictures" / "pictures.json").read_text())["skipped"]["mechanics.png"] == why


def test_a_summary_of_format_1_counted_its_cycles_from_0():
    from zfwarp.output.pictures import _summary_cycle

    assert _summary_cycle({"cycle": 1}) == 2 and _summary_cycle({"cycle": 2, "format_version": 2}) == 2
    assert _summary_cycle({}) == -1 and _summary_cycle({"cycle": -1, "format_version": 1}) == -1


@pytest.mark.parametrize("declared, marks", [(None, {"undeclared"}), ("", {"predicted"}),
                                             ("stroke_volume_nl,q_max_ul_s", None)])
def test_the_report_marks_each_paper_metric_by_the_waveforms_declaration(tmp_path, capsys, declared, marks):
    """timeseries.h5 carries the inlet waveform's calibration_targets (absent: undeclared); zfwarp report
    writes each paper metric's basis into summary.json and prints it beside the paper's value."""
    from zfwarp.analysis.paper import PAPER_VALUES
    from zfwarp.report import main as report_main

    attrs = {"cycle_s": T, "tube_radius_cm": R, "density_g_cm3": 1.0, "viscosity_poise": 0.04, "scene": "tiny"}
    if declared is not None:
        attrs["calibration_targets"] = declared
    write_timeseries(tmp_path / "timeseries.h5", series(), attrs)
    assert report_main([str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = summary["paper_comparison"]
    assert set(rows) == set(PAPER_VALUES) and summary["cycle"] == 2
    # the series' own exact values: the sine's peak is a sample (t = 1.25 T), its mean over a cycle 0
    for key, exact in (("q_max_ul_s", 5.0), ("p_ao_max_mmhg", 1.7), ("p_ao_mean_mmhg", 1.2)):
        assert rows[key]["zfwarp"] == pytest.approx(exact, rel=1e-12), key
        assert rows[key]["relative_difference"] == pytest.approx(exact / PAPER_VALUES[key] - 1.0, rel=1e-12), key
    if marks is None:  # the declared two and the Reynolds number of the calibrated flow
        assert {k for k, r in rows.items() if r["basis"] == "calibrated"} == {"stroke_volume_nl", "q_max_ul_s",
                                                                              "re_max"}
        assert rows["q_mean_ul_s"]["basis"] == "predicted"
    else:
        assert {r["basis"] for r in rows.values()} == marks
    printed = capsys.readouterr().out
    stroke = next(line for line in printed.splitlines() if line.startswith("stroke_volume_nl"))
    assert stroke.split()[-1] == rows["stroke_volume_nl"]["basis"]


def test_the_means_against_the_load_are_drawn_from_the_reports_table(tmp_path):
    from zfwarp.analysis.mechanics import MECHANICS_MEAN_KEYS
    from zfwarp.output.pictures import mechanics_load_png

    load = np.linspace(0.4, 1.0, 7)
    table = {"t_s": list(0.58 + 0.01 * np.arange(7)), "load_mmhg": list(load),
             **{key: list(1.0 + n * load) for n, key in enumerate(MECHANICS_MEAN_KEYS)}}
    reading = {"t_s": 0.64, "load_mmhg": 1.0, "rule": "end of diastole",
               **{key: values[-1] for key, values in table.items() if key in MECHANICS_MEAN_KEYS}}
    mechanics_load_png(tmp_path / "m.png", {"closed_phase": table, "layer": 0}, reading, "tiny")
    assert not_blank(tmp_path / "m.png")
