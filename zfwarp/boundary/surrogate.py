"""Calibrating the ventricular-pressure reconstruction against an FSI run, through a 0D surrogate
(the command is ``zfwarp surrogate``, ``zfwarp/surrogate.py``).

The reconstruction (``reconstruction.py``) was tuned with an ideal-diode valve of resistance R_v =
4.2e5 dyn s/cm^5. The FSI valve is not that diode: it opens wider (1.3e5 at peak flow, measured)
and its resistance grows as it closes, so driven by the reconstruction the FSI's P_Ao rises to
2.6 mmHg (Hu et al.'s 2.08).

This module fits a valve law to one FSI run's forward flow in one cycle,

    Q = dP^2 / (R_0 dP + c),      dP = P_V - P_out > 0,

(resistance R_0 + c / dP: open at large dP, closing at small); after forward flow, a reversed dP
drives Q = dP / R_close back until the run's closing volume has passed, then Q = 0 (closed). It
integrates that with the authors' RCR outlet and the run's start-up (``rcr.RCROutlet``, the same
code the FSI uses) to that cycle, and moves two waveform parameters, the systolic peak
``p_sys_mmhg`` and the end of relaxation ``t_relax_s`` (how long systole lasts), until the
surrogate's cycle has the authors' inputs for their outlet (``TARGETS``): Hu et al.'s aortic maximum,
2.08 mmHg, and a stroke volume of 266 nl. Nothing of the paper's FSI results enters.

The curve written declares as calibrated (``# calibration_targets``) the stroke volume, P_Ao max and
mean P_Ao (in a state that repeats the Windkessel's mean pressure is R_d SV / T, so 266 nl fixes
the mean P_Ao near Hu et al.'s 1.39 mmHg: not an independent number) and what the reconstruction it
starts from was built from (the peak gradient). Every other metric of an FSI run driven by it is a
prediction: of the FSI, not of this surrogate, which lacks the valve's opening dynamics and the
fluid's inertia.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from zfwarp.analysis.cycle import cycle_metrics
from zfwarp.analysis.paper import PAPER_VALUES
from zfwarp.boundary import reconstruction
from zfwarp.boundary.rcr import PAPER_INPUTS, RCROutlet, RCRParameters, derive_rcr_parameters
from zfwarp.config.errors import ConfigError
from zfwarp.config.units import DYN_CM2_PER_MMHG

#: Forward flow below this fraction of the peak is left out of the fit (opening and closing tails).
FIT_FLOW_FRACTION = 0.05
#: Tube radius, density and viscosity only enter Re, which the calibration does not use.
_RE_INPUTS = dict(tube_radius_cm=0.01815, density_g_cm3=1.0, viscosity_poise=0.04)


@dataclasses.dataclass(frozen=True)
class ValveLaw:
    """Forward: Q = dP^2 / (R_0 dP + c) for dP > 0 (CGS: dyn/cm^2, ml/s). Closing: Q = dP / R_close
    for dP < 0 until closing_volume_ml has flowed back since the last forward flow; then 0."""

    r0_dyn_s_cm5: float
    c_dyn2_s_cm7: float
    closing_resistance_dyn_s_cm5: float
    closing_volume_ml: float

    def forward_ml_s(self, dp_dyn_cm2):
        dp = np.maximum(dp_dyn_cm2, 0.0)
        return dp * dp / (self.r0_dyn_s_cm5 * dp + self.c_dyn2_s_cm7)


def fit_valve_law(t_s, p_v_mmhg, p_ao_mmhg, q_valve_ml_s, cycle_s: float, cycle: int = 1) -> ValveLaw:
    """Least squares in Q over the forward flow of one cycle (``cycle`` counts from 1, each cycle_s
    long); the closing volume is the backflow between the end of forward flow and closure, R_close =
    dP / Q at the backflow's peak."""
    from scipy.optimize import least_squares

    t, q = np.asarray(t_s, float), np.asarray(q_valve_ml_s, float)
    dp = (np.asarray(p_v_mmhg, float) - np.asarray(p_ao_mmhg, float)) * DYN_CM2_PER_MMHG
    window = (t >= (cycle - 1) * cycle_s) & (t < cycle * cycle_s)
    if not window.any() or q[window].max() <= 0.0:
        raise ConfigError(f"the time series has no forward flow in its cycle {cycle}: nothing to fit a valve "
                          "law to")
    use = window & (q > FIT_FLOW_FRACTION * q[window].max()) & (dp > 0.0)
    scale = np.array([1e5, 1e7])

    def residual(x):
        law = ValveLaw(*(x * scale), 1.0, 0.0)
        return (law.forward_ml_s(dp[use]) - q[use]) * 1e3

    fit = least_squares(residual, [1.0, 1.0], bounds=([1e-3, 0.0], [np.inf, np.inf]))
    peak = int(np.argmax(np.where(window, q, -np.inf)))
    after = np.flatnonzero(window & (np.arange(len(t)) > peak) & (q < 0.0))
    if not after.size:
        raise ConfigError(f"the time series' cycle {cycle} has no backflow after its peak: the valve never "
                          "closed")
    start = after[0]
    ends = np.flatnonzero(window & (np.arange(len(t)) > start) & (q >= 0.0))
    end = ends[0] if ends.size else int(np.flatnonzero(window)[-1])
    back = slice(start, end)
    volume = float(-np.sum(0.5 * (q[back][1:] + q[back][:-1]) * np.diff(t[back])))
    lowest = start + int(np.argmin(q[back]))
    return ValveLaw(*(fit.x * scale), closing_resistance_dyn_s_cm5=float(dp[lowest] / q[lowest]),
                    closing_volume_ml=volume)


def run_surrogate(prm: reconstruction.ReconstructionParameters, law: ValveLaw, rcr: RCRParameters | None = None,
                  cycles: int = 2, dt_s: float = 5e-5, hold_during_startup: bool = True) -> dict:
    """The 0D run: the smoothed curve drives the valve law into the RCR outlet, with the authors'
    start-up (or, ``hold_during_startup=False``, zfwarp's earlier one, integrated from t = 0),
    explicit in the outlet pressure as in the FSI step (``docs/valve_run.md``)."""
    rcr = rcr or derive_rcr_parameters(**PAPER_INPUTS)
    n = int(round(cycles * prm.cycle_s / dt_s))
    t = np.arange(1, n + 1) * dt_s
    wave = reconstruction.smoothed_waveform(prm)
    p_v = wave.pressure_dyn_cm2(t)
    outlet = RCROutlet(rcr, t_on_s=prm.cycle_s / 4.0, p_ventricle=wave.pressure_dyn_cm2,
                       hold_during_startup=hold_during_startup)
    p_out, q = np.empty(n), np.empty(n)
    returned_ml = law.closing_volume_ml  # closed at rest
    for i in range(n):
        p_out[i] = outlet.outlet_pressure_dyn_cm2()
        dp = p_v[i] - p_out[i]
        if dp > 0.0:
            q[i], returned_ml = law.forward_ml_s(dp), 0.0
        elif returned_ml < law.closing_volume_ml:
            q[i] = max(dp / law.closing_resistance_dyn_s_cm5, -(law.closing_volume_ml - returned_ml) / dt_s)
            returned_ml -= q[i] * dt_s
        else:
            q[i] = 0.0
        outlet.advance(dt_s, q[i])
    return dict(t_s=t, p_v_mmhg=p_v / DYN_CM2_PER_MMHG, p_ao_mmhg=p_out / DYN_CM2_PER_MMHG, q_valve_ml_s=q)


def surrogate_metrics(prm, law, rcr=None, cycle: int = 2, hold_during_startup: bool = True) -> dict:
    series = run_surrogate(prm, law, rcr, cycles=cycle, hold_during_startup=hold_during_startup)
    return cycle_metrics(series, prm.cycle_s, cycle=cycle, **_RE_INPUTS)


#: The calibration targets: the authors' inputs for their outlet (Hu et al.'s aortic maximum, 266 nl).
TARGETS = {"stroke_volume_nl": reconstruction.TARGETS["stroke_volume_nl"],
           "p_ao_max_mmhg": reconstruction.TARGETS["aortic_max_mmhg"]}
#: What the calibration moves.
PARAMETERS = ("p_sys_mmhg", "t_relax_s")
#: The metrics a curve of this calibration declares calibrated: the targets and the mean P_Ao they fix.
DECLARED = ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg")


def calibrate(law: ValveLaw, prm: reconstruction.ReconstructionParameters | None = None, rcr=None, cycle: int = 2,
              hold_during_startup: bool = True):
    """p_sys and t_relax such that the surrogate's cycle ``cycle`` meets ``TARGETS``; returns the
    parameters (the rest as ``prm``, default the shipped reconstruction) and that cycle's metrics.
    A ConfigError where no curve of the family meets them (the first cycle with the held start-up,
    whose P_Ao max the start-up sets)."""
    from scipy.optimize import least_squares

    prm = prm or reconstruction.SHIPPED

    def with_x(x):
        return dataclasses.replace(prm, **{name: float(v) for name, v in zip(PARAMETERS, x)})

    def metrics(x):
        return surrogate_metrics(with_x(x), law, rcr, cycle=cycle, hold_during_startup=hold_during_startup)

    def residual(x):
        m = metrics(x)
        return [m[k] / v - 1.0 for k, v in TARGETS.items()]

    lower = [prm.p_dia_mmhg + 0.5, prm.t_peak_s + 0.01]
    sol = least_squares(residual, [prm.p_sys_mmhg, prm.t_relax_s], bounds=(lower, [10.0, prm.cycle_s - 0.05]),
                        x_scale=[0.1, 0.01], diff_step=1e-3, xtol=1e-10)
    if np.max(np.abs(sol.fun)) > 1e-4:
        misses = ", ".join(f"{k} {100 * r:+.2f}%" for k, r in zip(TARGETS, sol.fun))
        raise ConfigError(f"the surrogate's cycle {cycle} cannot meet the targets: the closest curve (p_sys_mmhg = "
                          f"{sol.x[0]:.4g}, t_relax_s = {sol.x[1]:.4g}) misses them by {misses}")
    return with_x(sol.x), metrics(sol.x)


def read_series(path: Path) -> dict:
    import h5py

    if not path.is_file():
        raise ConfigError(f"{path}: no such time series (expected a run's timeseries.h5)")
    with h5py.File(path, "r") as f:
        missing = [k for k in ("t_s", "p_v_mmhg", "p_ao_mmhg", "q_valve_ml_s") if k not in f]
        if missing:
            raise ConfigError(f"{path}: missing {', '.join(missing)}: expected a zfwarp timeseries.h5")
        return {k: f[k][:] for k in ("t_s", "p_v_mmhg", "p_ao_mmhg", "q_valve_ml_s")}


def header_lines(law: ValveLaw, source: str, cycle: int, startup: str, prm, numbers: dict) -> list[str]:
    """The CSV header's account of a calibration: the fitted law, what moved, what the surrogate gives."""
    moved = ", ".join(f"{name} = {getattr(prm, name):.9g}" for name in PARAMETERS)
    targets = ", ".join(f"{k} = {v:g}" for k, v in TARGETS.items())
    lines = [f"# CALIBRATED against the FSI (zfwarp/boundary/surrogate.py) from {source}:",
             f"#   valve law fitted to its cycle {cycle} ({startup} start-up): Q = dP^2/(R_0 dP + c), R_0 = "
             f"{law.r0_dyn_s_cm5:.4g} dyn s/cm^5, c = {law.c_dyn2_s_cm7:.4g} dyn^2 s/cm^7; closing: R_close = "
             f"{law.closing_resistance_dyn_s_cm5:.4g} dyn s/cm^5 for {law.closing_volume_ml * 1e6:.3g} nl",
             f"#   moved: {moved} (the rest as shipped), for the surrogate's cycle {cycle} to meet the authors' "
             f"inputs {targets};",
             f"#   surrogate's cycle {cycle} (the paper's FSI in brackets):"]
    for key in ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg", "p_ao_min_mmhg", "q_max_ul_s", "q_mean_ul_s",
                "gradient_peak_mmhg", "gradient_mean_mmhg"):
        lines.append(f"#     {key} = {numbers[key]:.4g}  [{PAPER_VALUES[key]:g}]")
    return lines
