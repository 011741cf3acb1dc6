"""The command-line entry points, run as a user runs them."""

import json
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def test_simulate_duct_scene_writes_results_and_refuses_to_overwrite(tmp_path, run_module):
    out = tmp_path / "run"
    result = run_module("zfwarp.simulate", "--config", str(CONFIGS / "duct.toml"), "--device", "cpu", "--out", str(out),
                        "--steps", "200", "--no-progress")
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 200 and summary["scene"] == "duct"
    with h5py.File(out / "timeseries.h5") as f:
        q_in, q_out = f["q_inlet_ml_s"][:], f["q_outlet_ml_s"][:]
    # incompressible: what enters leaves, at every sample, to the scene's CG tolerance (rtol 1e-8)
    np.testing.assert_allclose(q_in, q_out, rtol=1e-6)
    # after 200 of 1072 steps the duct is still accelerating: its flux against the exact start-up
    # series is 1.62% high at 16 cells across (the spatial error and the time step's, both second
    # order in h at this dt; docs/fluid.md)
    from zfwarp.config.scene import load_scene
    from zfwarp.config.units import ML_PER_UL, mmhg_to_dyn_cm2
    from zfwarp.analysis.exact import duct_startup_flow_rate

    scene = load_scene(CONFIGS / "duct.toml")
    half_width_cm = scene.grid.cells[0] * scene.grid.h_cm / 2
    gradient = mmhg_to_dyn_cm2(scene.boundary.inlet.pressure_mmhg) / (scene.grid.cells[2] * scene.grid.h_cm)
    nu = scene.fluid.viscosity_poise / scene.fluid.density_g_cm3
    q_exact_ul_s = duct_startup_flow_rate(summary["time_s"], half_width_cm, half_width_cm, gradient,
                                          scene.fluid.viscosity_poise, nu)[0] / ML_PER_UL
    assert 0.0 < summary["q_outlet_ul_s"] / q_exact_ul_s - 1.0 < 0.019
    again = run_module("zfwarp.simulate", "--out", str(out), "--steps", "5", "--no-progress")
    assert again.returncode == 2 and "--overwrite" in again.stderr and "Traceback" not in again.stderr
    assert json.loads((out / "summary.json").read_text())["steps"] == 200


def test_verify_writes_the_rows_it_prints(tmp_path, run_module):
    path = tmp_path / "verify.json"
    result = run_module("zfwarp.verify", "--quick", "--only", "poisson,damping", "--precision", "float64",
                        "--json", str(path))
    assert result.returncode == 0, result.stdout + result.stderr
    rows = json.loads(path.read_text())["rows"]
    assert {r["name"] for r in rows} == {"poisson", "damping"}
    assert all(r["passed"] and r["error"] <= r["tolerance"] for r in rows)
    assert set(rows[0]) >= {"name", "device", "precision", "resolution", "error", "tolerance", "order", "passed"}
    assert "5 passed, 0 failed" in result.stdout  # poisson: 2 boxes x 2 preconditioners; damping


def test_verify_rejects_an_unknown_problem(run_module):
    result = run_module("zfwarp.verify", "--only", "nonsense")
    assert result.returncode == 2 and "no such problem" in result.stderr and "Traceback" not in result.stderr


def test_bench_runs_on_a_small_grid(tmp_path, run_module):
    path = tmp_path / "bench.json"
    result = run_module("zfwarp.bench", "--cells", "8,8,16", "--repeat", "2", "--json", str(path))
    assert result.returncode == 0, result.stderr
    rows = {r["name"]: r for r in json.loads(path.read_text())["rows"]}
    assert set(rows) >= {"copy", "cg_iteration", "pressure_solve", "fluid_step", "predictor", "pressure_rhs",
                         "projection", "spread_10k_sorted", "spread_gather_10k_sorted", "interp_10k_sorted",
                         "forces_10k_sorted", "interp_sorted_10k_sorted", "projection_mean"}
    assert all(r["ms"] > 0 for r in rows.values())
    faces = 9 * 8 * 16 + 8 * 9 * 16 + 8 * 8 * 17  # the 8 x 8 x 16 grid's u, v, w faces
    assert rows["predictor"]["bytes"] == 8 * faces * 4 and rows["projection"]["bytes"] == (2 * faces + 8 * 8 * 16) * 4
    assert rows["projection_mean"]["bytes"] == (4 * faces + 8 * 8 * 16) * 4
    assert rows["fluid_step"]["ms"] > rows["predictor"]["ms"] + rows["projection"]["ms"]  # and the solve


def test_bench_only_ib_times_both_spreadings_without_the_fluid(tmp_path, run_module):
    import re

    path = tmp_path / "bench.json"
    result = run_module("zfwarp.bench", "--only", "ib", "--cells", "8,8,16", "--points", "2000", "--repeat", "1",
                        "--json", str(path))
    assert result.returncode == 0, result.stderr
    rows = {r["name"]: r for r in json.loads(path.read_text())["rows"]}
    assert "cg_iteration" not in rows and "fluid_step" not in rows
    for order in ("sorted", "shuffled"):
        assert {f"spread_2k_{order}", f"spread_gather_2k_{order}", f"spread_gather_2k_{order}_prep"} <= set(rows)
        difference = float(re.search(r"differs from atomic by (\S+)$", rows[f"spread_gather_2k_{order}"]["note"])[1])
        assert difference < 1e-5  # float32


@pytest.mark.parametrize("outlet_every_steps", [1, 4])
def test_bench_only_step_times_a_scenes_step_and_its_phases(tmp_path, run_module, outlet_every_steps):
    """With an outlet block longer than the timed steps (4 > 1 + 2), a captured step's solves are
    read back only at the block's end: the step's note must still give their mean iterations."""
    import re

    text = (CONFIGS / "zebrafish_small.toml").read_text()
    scene = tmp_path / "scene.toml"
    scene.write_text(text.replace('parameters = "derived"',
                                  f'parameters = "derived"\nupdate_every_steps = {outlet_every_steps}'))
    path = tmp_path / "bench.json"
    started = time.perf_counter()
    result = run_module("zfwarp.bench", "--only", "step", "--scene", str(scene), "--repeat", "2", "--json", str(path))
    elapsed_s = time.perf_counter() - started
    assert result.returncode == 0, result.stderr
    table = json.loads(path.read_text())["rows"]
    notes, rows = {r["name"]: r["note"] for r in table}, {r["name"]: r["ms"] for r in table}
    block = {"fsi_step_block"} if outlet_every_steps > 1 else set()
    assert set(rows) == {"copy", "fsi_step", "fsi_step_launched", "fluid_step", "structure_forces", "spread",
                         "interpolate", "boundary_fluxes"} | block
    for step in ("fsi_step", "fsi_step_launched"):
        assert float(re.search(r"(\S+) CG iterations$", notes[step])[1]) >= 1.0, notes[step]
    # times are the bench's to report, not a test's to compare (two calls on a loaded 2-core machine
    # put a whole step below its fluid phase once). What must hold whatever the machine: each is
    # positive; the timed calls (--repeat 2 of each row, after a warm-up) took less than the whole
    # process, which times reported in us or a sum for a mean would not; and the copy's bandwidth is
    # its bytes over its time
    assert all(ms > 0 for ms in rows.values()), rows
    assert 2 * sum(rows.values()) * 1e-3 < elapsed_s, (rows, elapsed_s)
    copy = next(r for r in table if r["name"] == "copy")
    assert copy["gb_s"] == pytest.approx(copy["bytes"] / (copy["ms"] * 1e-3) / 1e9, rel=1e-12)
    missing = run_module("zfwarp.bench", "--only", "step")
    assert missing.returncode == 2 and "--scene" in missing.stderr and "Traceback" not in missing.stderr


def test_an_unstable_run_stops_with_exit_3_and_keeps_the_last_good_state(tmp_path, run_module):
    """A speed bound below what the duct reaches trips the monitor: exit 3, one line naming the
    step, time and quantity, the last good state on disk, and no sample past it in the series."""
    from pathlib import Path

    scene = (Path(__file__).resolve().parent.parent / "configs" / "duct.toml").read_text()
    scene += "\n[stability]\nmax_speed_cm_s = 0.004\ncheck_every = 5\n"
    path = tmp_path / "fragile.toml"
    path.write_text(scene)
    out = tmp_path / "run"
    result = run_module("zfwarp.simulate", "--config", str(path), "--out", str(out), "--no-progress")
    assert result.returncode == 3, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("zfwarp simulate: error: unstable at step ") and "largest speed" in last
    assert "try dt = 7e-07 s" in last and "Traceback" not in result.stderr
    with h5py.File(out / "last_good_state.h5") as f:
        step = int(f.attrs["step"])
        assert np.isfinite(f["w_cm_s"][:]).all() and np.abs(f["w_cm_s"][:]).max() <= 0.004
    with h5py.File(out / "timeseries.h5") as f:
        assert np.all(f["max_speed_cm_s"][:] <= 0.004) and np.isfinite(f["q_outlet_ml_s"][:]).all()
    assert f"step {step + 5}," in last


def test_the_duct_example_runs_and_approaches_the_exact_flux():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "examples" / "duct_flow.py"
    result = subprocess.run([sys.executable, str(script), "1072"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    last = result.stdout.strip().splitlines()[-1]
    ratio = float(last.split("(")[1].split()[0])
    assert abs(ratio - 1.015) < 0.002  # +1.5% at 16 cells across (second order; docs/fluid.md)


def test_the_valve_example_runs_the_default_scene_through_the_api(tmp_path):
    """examples/valve_small.py for 12 ms (1,500 steps): its callback prints at 10 ms; the run's inlet
    pressure is the scene's waveform at every sample, what enters the chamber leaves it, and the
    valve's flow and the aortic pressure are the stored run's (tests/data/valve_small_12ms.json)."""
    import subprocess
    import sys
    from pathlib import Path

    from zfwarp.config.scene import load_scene
    from zfwarp.config.units import dyn_cm2_to_mmhg

    root = Path(__file__).resolve().parent.parent
    result = subprocess.run([sys.executable, str(root / "examples" / "valve_small.py"), str(tmp_path / "run"), "0.012"],
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    printed = [line for line in result.stdout.splitlines() if line.startswith("t =")]
    assert len(printed) == 1 and "10.0 ms" in printed[0]
    assert any(line.startswith("largest valve flow") for line in result.stdout.splitlines())  # read by open_run
    with h5py.File(tmp_path / "run" / "timeseries.h5") as f:
        got = {k: f[k][:] for k in ("t_s", "p_v_mmhg", "p_ao_mmhg", "q_inlet_ml_s", "q_outlet_ml_s", "q_valve_ml_s")}
        scene_hash = f.attrs["scene_hash"]
    stored = json.loads((Path(__file__).parent / "data" / "valve_small_12ms.json").read_text())
    assert scene_hash == stored["scene_hash"], "configs/zebrafish_small.toml changed: remake the stored run"
    np.testing.assert_allclose(got["t_s"], stored["t_s"], rtol=1e-12)
    scene = load_scene(root / "configs" / "zebrafish_small.toml")
    wave = scene.inlet.build(scene.origin)
    np.testing.assert_allclose(got["p_v_mmhg"], [dyn_cm2_to_mmhg(wave.pressure_dyn_cm2(t)) for t in got["t_s"]],
                               rtol=1e-12)
    # incompressible: the inlet's flux is the outlet's to the scene's CG tolerance (rtol 1e-4, float32: 1.4e-4)
    q_scale = np.abs(got["q_inlet_ml_s"]).max()
    assert np.abs(got["q_inlet_ml_s"] - got["q_outlet_ml_s"]).max() < 5e-4 * q_scale
    # the same run as stored, to 0.2% of each series' largest value (float32 rounding is far below)
    for key in ("q_valve_ml_s", "p_ao_mmhg"):
        np.testing.assert_allclose(got[key], stored[key], rtol=0, atol=2e-3 * np.abs(stored[key]).max(), err_msg=key)

IB_SCENE = """
name = "valve_box"
precision = "float32"
[grid]
cells = [24, 24, 25]
h_cm = 2.0e-3
origin_cm = [-0.024, -0.024, -0.01]
[fluid]
viscosity_poise = 0.04
[time]
dt_s = 1.0e-6
end_time_s = 3.0e-5
[pressure_solver]
rtol = 1e-6
[boundary.inlet]
shape = "disc"
radius_cm = 0.01815
pressure_mmhg = 0.5
[boundary.outlet]
shape = "disc"
radius_cm = 0.01815
[damping]
outside_radius_cm = 0.01815
[ib]
model_file = "MODEL"
"""


def test_simulate_runs_a_structure_model_in_the_box(tmp_path, run_module):
    """The valve model (N = 48, no tube) from build_valve in a 20 um box: the coupled step runs, and
    the leaflets' largest displacement and the flow through the open valve after 30 steps are the
    stored run's (tests/data/valve_box_30_steps.json)."""
    import dataclasses
    from pathlib import Path

    from zfwarp.config.scene import load_scene
    from zfwarp.structure.model import save_h5
    from zfwarp.valve.build import build_valve

    scene = load_scene(Path(__file__).resolve().parent.parent / "configs" / "zebrafish.toml")
    save_h5(build_valve(dataclasses.replace(scene.valve, n_circumferential=48), None).model, tmp_path / "valve.h5")
    config = tmp_path / "valve_box.toml"
    config.write_text(IB_SCENE.replace("MODEL", str(tmp_path / "valve.h5")))
    result = run_module("zfwarp.simulate", "--config", str(config), "--out", str(tmp_path / "run"), "--no-progress",
                        "--no-pictures")
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["structure_points"] == 1458 and summary["delta"] == "IB_5"
    stored = json.loads((Path(__file__).parent / "data" / "valve_box_30_steps.json").read_text())
    for key in ("max_point_displacement_um", "q_outlet_ul_s"):  # float64 moves them by 7e-5 and 2e-6
        assert summary[key] == pytest.approx(stored[key], rel=1e-3), key

    # a speed bound below what the flow reaches stops the coupled run: exit 3, points kept
    fragile = tmp_path / "fragile.toml"
    fragile.write_text(config.read_text() + "\n[stability]\nmax_speed_cm_s = 0.01\ncheck_every = 5\n")
    result = run_module("zfwarp.simulate", "--config", str(fragile), "--out", str(tmp_path / "run4"), "--no-progress",
                        "--no-pictures")
    assert result.returncode == 3 and "unstable at step" in result.stderr.strip().splitlines()[-1]
    with h5py.File(tmp_path / "run4" / "last_good_state.h5") as f:
        assert f["points_cm"].shape == (1458, 3) and np.isfinite(f["points_cm"][:]).all()

    bad = tmp_path / "bad.toml"
    bad.write_text(IB_SCENE.replace("MODEL", str(tmp_path / "missing.h5")))
    result = run_module("zfwarp.simulate", "--config", str(bad), "--out", str(tmp_path / "run2"), "--no-progress")
    assert result.returncode == 2 and "[ib] model_file" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "run2").exists()  # bad input writes nothing
    (tmp_path / "junk.h5").write_text("not hdf5")
    bad.write_text(IB_SCENE.replace("MODEL", str(tmp_path / "junk.h5")))
    result = run_module("zfwarp.simulate", "--config", str(bad), "--out", str(tmp_path / "run3"), "--no-progress")
    assert result.returncode == 2 and "not a zfwarp structure model" in result.stderr


def test_the_capsule_example_relaxes_toward_a_sphere_at_constant_volume(tmp_path):
    """examples/capsule_in_box.py for 100 steps: the membrane stretched to an aspect ratio of
    1.3^1.5 = 1.48 relaxes (falls below it) and the enclosed volume stays within 1e-3."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "examples" / "capsule_in_box.py"
    result = subprocess.run([sys.executable, str(script), "100"], capture_output=True, text=True, timeout=300,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines() if line.startswith("step")]
    assert [int(r[1]) for r in rows] == [50, 100]
    aspect = [float(r[4]) for r in rows]
    assert aspect[1] < aspect[0] < 1.3 ** 1.5
    assert all(abs(float(r[6])) < 1e-3 for r in rows)
