"""The 0D surrogate that calibrates the ventricular pressure against an FSI run (zfwarp.boundary.surrogate)."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from zfwarp.analysis import PAPER_VALUES, cycle_metrics
from zfwarp.boundary import reconstruction, surrogate

ROOT = Path(__file__).resolve().parents[1]
CPU_RUN = ROOT / "benchmarks/results/2026-12-13-cpu-valve"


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
    mine = surrogate.surrogate_metrics(reconstruction.SHIPPED, law, cycle=0, hold_during_startup=False)
    for key in ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg", "q_max_ul_s", "gradient_peak_mmhg"):
        assert mine[key] == pytest.approx(fsi[key], rel=0.03), key


def test_calibration_meets_its_two_conditions():
    law = surrogate.ValveLaw(1.586e5, 0.0, 2.06e5, 40e-6)
    prm, numbers = surrogate.calibrate(law)
    again = cycle_metrics(surrogate.run_surrogate(prm, law), prm.cycle_s, cycle=1, **surrogate._RE_INPUTS)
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
