"""The 0D surrogate that calibrates the ventricular pressure against an FSI run (zfwarp.boundary.surrogate)."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zfwarp.analysis.cycle import cycle_metrics
from zfwarp.analysis.paper import PAPER_VALUES
from zfwarp.boundary import reconstruction, surrogate

ROOT = Path(__file__).resolve().parents[1]
CPU_RUN = ROOT / "benchmarks/results/default_scene_uncalibrated_waveform-cpu-2026-12-13"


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
    the Windkessel during the start-up (before 2026-12-13), so the surrogate replays it that way."""
    series = surrogate._read_series(CPU_RUN / "timeseries.h5")
    law = surrogate.fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"], series["q_valve_ml_s"], 0.32)
    fsi = json.loads((CPU_RUN / "summary.json").read_text())
    mine = surrogate.surrogate_metrics(reconstruction.SHIPPED, law, cycle=1, hold_during_startup=False)
    for key in ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg", "q_max_ul_s", "gradient_peak_mmhg"):
        assert mine[key] == pytest.approx(fsi[key], rel=0.03), key


def test_calibration_meets_its_two_conditions():
    law = surrogate.ValveLaw(1.586e5, 0.0, 2.06e5, 40e-6)
    prm, numbers = surrogate.calibrate(law)
    again = cycle_metrics(surrogate.run_surrogate(prm, law), prm.cycle_s, cycle=2, **surrogate._RE_INPUTS)
    assert again["p_ao_max_mmhg"] == pytest.approx(PAPER_VALUES["p_ao_max_mmhg"], abs=2e-3)
    sv_error = again["stroke_volume_nl"] / PAPER_VALUES["stroke_volume_nl"] - 1.0
    mean_error = again["p_ao_mean_mmhg"] / PAPER_VALUES["p_ao_mean_mmhg"] - 1.0
    assert sv_error == pytest.approx(-mean_error, abs=2e-3)
    assert prm == dataclasses.replace(reconstruction.SHIPPED, p_sys_mmhg=prm.p_sys_mmhg, t_relax_s=prm.t_relax_s)
    # the periodic bound of the module's docstring: SV = 266 nl forces mean P_Ao near 1.4 mmHg, so
    # calibrated SV stays short of 266 nl while mean P_Ao stays above 1.10
    assert sv_error < 0.0 < mean_error


def test_command_refuses_to_overwrite_and_bad_input(tmp_path):
    out = tmp_path / "curve.csv"
    out.write_text("keep me\n")
    cmd = [sys.executable, "-m", "zfwarp.boundary.surrogate", str(CPU_RUN / "timeseries.h5"), "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "--overwrite" in done.stderr and "Traceback" not in done.stderr
    assert out.read_text() == "keep me\n"
    bad = subprocess.run([sys.executable, "-m", "zfwarp.boundary.surrogate", str(tmp_path / "none.h5"),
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


def test_minimax_calibration_is_a_local_minimum_of_the_worst_miss():
    """The returned curve's worst relative miss of the paper (corrected predictions) is no larger than
    the source curve's and than any curve 1% away in each moved parameter; its predictions are the
    surrogate's at that curve times the corrections, which are run / surrogate at the source."""
    law = surrogate.ValveLaw(1.66e5, 0.0, 2.14e5, 28e-6)
    source = dataclasses.replace(reconstruction.SHIPPED, p_sys_mmhg=2.3862, t_relax_s=0.1445)
    at_source = surrogate.surrogate_metrics(source, law)
    factors = dict(zip(surrogate.MINIMAX_KEYS, (1.03, 1.04, 1.02, 0.97, 1.0, 1.0, 1.02, 1.01)))
    run_metrics = {k: at_source[k] * factors[k] for k in surrogate.MINIMAX_KEYS}
    names = ("p_sys_mmhg", "t_peak_s")
    prm, predicted, correction = surrogate.calibrate_minimax(law, source, run_metrics, names=names)
    assert correction == pytest.approx(factors, rel=1e-12)
    raw = surrogate.surrogate_metrics(prm, law)
    for k in surrogate.MINIMAX_KEYS:
        assert predicted[k] == pytest.approx(raw[k] * factors[k], rel=1e-12)

    def worst(p):
        m = surrogate.surrogate_metrics(p, law)
        return max(abs(m[k] * factors[k] / PAPER_VALUES[k] - 1.0) for k in surrogate.MINIMAX_KEYS)

    best = worst(prm)
    assert best == pytest.approx(max(abs(predicted[k] / PAPER_VALUES[k] - 1.0) for k in predicted), rel=1e-12)
    assert best < worst(source) - 0.02
    for name in names:
        for step in (0.99, 1.01):
            assert worst(dataclasses.replace(prm, **{name: getattr(prm, name) * step})) >= best - 1e-4, (name, step)


def test_shipped_two_cycle_curve_is_its_header_parameters():
    """configs/ventricular_pressure_calibrated_2cycles.csv, the paper scenes' curve: its rows are the
    reconstruction's formula at the three moved values of its header, and the paper scenes use it."""
    import re
    import tomllib

    path = ROOT / "configs/ventricular_pressure_calibrated_2cycles.csv"
    text = path.read_text()
    moved = dict(re.findall(r"(\w+) = ([\d.]+)", re.search(r"moved: (.*) \(the rest", text).group(1)))
    assert set(moved) == set(surrogate.MINIMAX_PARAMETERS)
    prm = dataclasses.replace(reconstruction.SHIPPED, **{k: float(v) for k, v in moved.items()})
    assert reconstruction.read_parameters(path) == prm

    def rows(csv):
        return np.array([[float(v) for v in line.split(",")] for line in csv.splitlines()
                         if line and not line.startswith(("#", "t_s"))])

    np.testing.assert_allclose(rows(text), rows(reconstruction.csv_text(prm, {})), rtol=0, atol=2e-6)
    for scene in ("zebrafish", "zebrafish_coarse", "zebrafish_coarse_mask", "zebrafish_mask"):
        inlet = tomllib.loads((ROOT / "configs" / f"{scene}.toml").read_text())["inlet"]
        assert inlet["waveform_file"] == "ventricular_pressure_calibrated_2cycles.csv", scene


def test_minimax_needs_the_second_cycle_and_the_source_curve(tmp_path):
    cmd = [sys.executable, "-m", "zfwarp.boundary.surrogate", str(CPU_RUN / "timeseries.h5"), "--method", "minimax",
           "--cycle", "2", "--out", str(tmp_path / "new.csv")]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "--source-waveform" in done.stderr and len(done.stderr.splitlines()) == 1
    assert not (tmp_path / "new.csv").exists()
    missing = subprocess.run(cmd + ["--source-waveform", str(tmp_path / "none.csv")], capture_output=True, text=True,
                             cwd=ROOT)
    assert missing.returncode == 2 and "no such curve" in missing.stderr and len(missing.stderr.splitlines()) == 1
