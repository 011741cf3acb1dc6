"""The 0D surrogate that calibrates the ventricular pressure against an FSI run (zfwarp.boundary.surrogate)."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zfwarp.analysis.cycle import cycle_metrics
from zfwarp.boundary import reconstruction, surrogate

ROOT = Path(__file__).resolve().parents[1]
# The default scene's one-cycle CPU run with the uncalibrated waveform: the four columns the surrogate
# reads and the run's summary.json (tests/data/README.md says how it was cut from the run)
CPU_RUN = ROOT / "tests/data/default_scene_uncalibrated_waveform-cpu-2026-12-13.h5"


def run_summary(path: Path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["summary_json"])


def run_source(path: Path) -> str:
    """The committed run a tests/data slice was cut from, as the repository named it."""
    import h5py

    with h5py.File(path, "r") as f:
        return str(f.attrs["source"])


def test_fit_recovers_a_known_valve_law():
    """The fit returns the law that made the data (an exact answer), from a surrogate run of it."""
    truth = surrogate.ValveLaw(r0_dyn_s_cm5=1.5e5, c_dyn2_s_cm7=2.0e7, closing_resistance_dyn_s_cm5=3.0e5,
                               closing_volume_ml=30e-6)
    series = surrogate.run_surrogate(reconstruction.SHIPPED, truth, cycles=1, dt_s=2e-5)
    fitted = surrogate.fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"],
                                     series["q_valve_ml_s"], reconstruction.SHIPPED.cycle_s)
    assert fitted.r0_dyn_s_cm5 == pytest.approx(truth.r0_dyn_s_cm5, rel=1e-4)
    assert fitted.c_dyn2_s_cm7 == pytest.approx(truth.c_dyn2_s_cm7, rel=1e-3)
    # the closing volume is integrated by the trapezoid rule over the sampled backflow
    assert fitted.closing_volume_ml == pytest.approx(truth.closing_volume_ml, rel=2e-2)
    assert fitted.closing_resistance_dyn_s_cm5 == pytest.approx(truth.closing_resistance_dyn_s_cm5, rel=1e-6)


def test_surrogate_reproduces_the_fsi_run_it_was_fitted_to():
    """Against an independent reference: the default scene's FSI run (one cycle, CPU). Fitted to its
    valve flow, the surrogate gives its stroke volume, P_Ao and gradient within 3%. That run integrated
    the Windkessel during the start-up (zfwarp's start-up then), so the surrogate replays it that way."""
    series = surrogate.read_series(CPU_RUN)
    assert len(series["t_s"]) == 2000 and series["t_s"][-1] == pytest.approx(0.32)  # the whole cycle, every sample
    law = surrogate.fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"], series["q_valve_ml_s"], 0.32)
    fsi = run_summary(CPU_RUN)
    mine = surrogate.surrogate_metrics(reconstruction.SHIPPED, law, cycle=1, hold_during_startup=False)
    for key in ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg", "q_max_ul_s", "gradient_peak_mmhg"):
        assert mine[key] == pytest.approx(fsi[key], rel=0.03), key


@pytest.mark.parametrize("cycle, held", [(2, False), (2, True), (1, False)])
def test_calibration_meets_the_authors_inputs(cycle, held):
    """The calibrated curve, run through the surrogate again, has the targets (266 nl, P_Ao max 2.08
    mmHg) in the calibrated cycle; only p_sys and t_relax moved."""
    law = surrogate.ValveLaw(1.46e5, 2.06e7, 3.17e5, 15e-6)
    prm, numbers = surrogate.calibrate(law, cycle=cycle, hold_during_startup=held)
    again = cycle_metrics(surrogate.run_surrogate(prm, law, cycles=cycle, hold_during_startup=held), prm.cycle_s,
                          cycle=cycle, **surrogate._RE_INPUTS)
    assert again["stroke_volume_nl"] == pytest.approx(266.0, rel=1e-4)
    assert again["p_ao_max_mmhg"] == pytest.approx(2.08, rel=1e-4)
    assert numbers["stroke_volume_nl"] == pytest.approx(again["stroke_volume_nl"], rel=1e-12)
    assert prm == dataclasses.replace(reconstruction.SHIPPED, p_sys_mmhg=prm.p_sys_mmhg, t_relax_s=prm.t_relax_s)
    assert prm.p_sys_mmhg != reconstruction.SHIPPED.p_sys_mmhg


def test_calibration_says_when_the_targets_are_out_of_reach():
    """With the held start-up the first cycle's P_Ao max is the start-up's: no curve reaches 2.08 mmHg
    with 266 nl, and the calibration says so instead of returning the closest curve."""
    from zfwarp.config.errors import ConfigError

    law = surrogate.ValveLaw(1.46e5, 2.06e7, 3.17e5, 15e-6)
    with pytest.raises(ConfigError, match="cannot meet the targets"):
        surrogate.calibrate(law, cycle=1, hold_during_startup=True)


def test_command_refuses_to_overwrite_and_bad_input(tmp_path):
    out = tmp_path / "curve.csv"
    out.write_text("keep me\n")
    cmd = [sys.executable, "-m", "zfwarp.surrogate", str(CPU_RUN), "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "--overwrite" in done.stderr and "Traceback" not in done.stderr
    assert out.read_text() == "keep me\n"
    bad = subprocess.run([sys.executable, "-m", "zfwarp.surrogate", str(tmp_path / "none.h5"),
                          "--out", str(tmp_path / "new.csv")],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "no such time series" in bad.stderr and len(bad.stderr.splitlines()) == 1


def test_fit_of_the_second_cycle_recovers_its_law():
    """The law of a run's second cycle alone (``cycle=2``), from a two-cycle surrogate run of that law
    whose first cycle is driven through another law: the first cycle must not leak into the fit."""
    truth = surrogate.ValveLaw(1.7e5, 1.0e7, 2.5e5, 25e-6)
    other = surrogate.ValveLaw(1.2e5, 0.0, 1.5e5, 45e-6)
    one = surrogate.run_surrogate(reconstruction.SHIPPED, other, cycles=2, dt_s=2e-5)
    two = surrogate.run_surrogate(reconstruction.SHIPPED, truth, cycles=2, dt_s=2e-5)
    second = two["t_s"] >= reconstruction.SHIPPED.cycle_s
    series = {k: np.where(second, two[k], one[k]) for k in one}
    fitted = surrogate.fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"], series["q_valve_ml_s"],
                                     reconstruction.SHIPPED.cycle_s, cycle=2)
    assert fitted.r0_dyn_s_cm5 == pytest.approx(truth.r0_dyn_s_cm5, rel=1e-4)
    assert fitted.c_dyn2_s_cm7 == pytest.approx(truth.c_dyn2_s_cm7, rel=1e-3)
    assert fitted.closing_volume_ml == pytest.approx(truth.closing_volume_ml, rel=2e-2)
    first = surrogate.fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"], series["q_valve_ml_s"],
                                    reconstruction.SHIPPED.cycle_s, cycle=1)
    assert first.r0_dyn_s_cm5 == pytest.approx(other.r0_dyn_s_cm5, rel=1e-4)


def test_curve_parameters_read_back_from_its_header(tmp_path):
    prm = dataclasses.replace(reconstruction.SHIPPED, p_sys_mmhg=2.2949377, t_relax_s=0.13944989, t_peak_s=0.050063)
    path = tmp_path / "curve.csv"
    path.write_text(reconstruction.csv_text(prm, {}))
    back = reconstruction.read_parameters(path)
    for field in dataclasses.fields(prm):
        assert getattr(back, field.name) == pytest.approx(getattr(prm, field.name), rel=1e-9), field.name


# The second cycle (every sample from t = 0.32 s on) of the default scene's two-cycle CPU run that the
# shipped curve was fitted to: the four columns the surrogate reads (tests/data/README.md)
TWO_CYCLE_RUN = "tests/data/default_scene_calibrated_two_cycles-cpu-2026-12-13_cycle2.h5"


def test_shipped_curve_is_what_the_command_writes_and_every_valve_scene_uses_it(tmp_path):
    """configs/ventricular_pressure_calibrated.csv is the command's output from the run its header
    names, to the byte but for the source's path (the run's cycle 2 as cut into tests/data); it
    declares the stroke volume, P_Ao max and mean and the peak gradient (the reconstruction's)
    calibrated; and every shipped valve scene is driven by it: one calibration."""
    import tomllib

    from zfwarp.boundary.waveform import read_calibration_targets

    curve = ROOT / "configs/ventricular_pressure_calibrated.csv"
    shipped = curve.read_text()
    named = next(line for line in shipped.splitlines() if line.startswith("# CALIBRATED against the FSI"))
    named = named.rsplit(" from ", 1)[1].removesuffix(":")
    assert Path(named).parts[-2:] == Path(run_source(ROOT / TWO_CYCLE_RUN)).parts  # the run the slice was cut from
    out = tmp_path / "curve.csv"
    done = subprocess.run([sys.executable, "-m", "zfwarp.surrogate", TWO_CYCLE_RUN, "--cycle", "2",
                           "--startup", "integrated", "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert out.read_text() == shipped.replace(f"from {named}:", f"from {TWO_CYCLE_RUN}:")
    assert set(read_calibration_targets(curve)) == {"stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg",
                                                    "gradient_peak_mmhg"}
    scenes = [p for p in (ROOT / "configs").glob("zebrafish*.toml")]
    assert len(scenes) == 5
    for scene in scenes:
        inlet = tomllib.loads(scene.read_text())["inlet"]
        assert inlet["waveform_file"] == "ventricular_pressure_calibrated.csv", scene.name


def test_command_refuses_a_cycle_the_run_does_not_have(tmp_path):
    cmd = [sys.executable, "-m", "zfwarp.surrogate", str(CPU_RUN), "--cycle", "2",
           "--out", str(tmp_path / "new.csv")]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "cycle 2" in done.stderr and len(done.stderr.splitlines()) == 1
    assert not (tmp_path / "new.csv").exists()
