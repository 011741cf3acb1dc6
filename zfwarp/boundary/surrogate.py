"""Calibrating the ventricular-pressure reconstruction against an FSI run, through a 0D surrogate.

    python -m zfwarp.boundary.surrogate RUN_DIR/timeseries.h5 [--out configs/ventricular_pressure_calibrated.csv]

The reconstruction (``reconstruction.py``) was tuned with an ideal-diode valve of resistance R_v =
4.2e5 dyn s/cm^5 toward Hu et al.'s aortic pressures. The FSI valve is not that diode: it opens
wider (1.3e5 at peak flow, measured) and its resistance grows as it closes. Driven by the shipped
curve, the FSI's P_Ao therefore rises to 2.6 mmHg (paper 2.14) and the closing load to 1.6 mmHg.

This module fits a valve law to one FSI run's forward flow,

    Q = dP^2 / (R_0 dP + c),      dP = P_V - P_out > 0,

(resistance R_0 + c / dP: open at large dP, closing at small); after forward flow, a reversed dP
drives Q = dP / R_close back until the run's closing volume has passed, then Q = 0 (closed). It
integrates that with the authors'
RCR outlet and start-up (``rcr.RCROutlet``, the same code the FSI uses) for two cycles. It then
moves two waveform parameters, the systolic peak ``p_sys_mmhg`` and the end of relaxation
``t_relax_s`` (how long systole lasts), until the surrogate's second cycle has the paper's P_Ao max
(2.14 mmHg) and misses its stroke volume (266 nl) and mean P_Ao (1.10 mmHg) by equal relative
amounts, on opposite sides.

Why not both exactly: in a periodic state the Windkessel's mean pressure is R_d SV / T, so SV =
266 nl holds only with mean P_wk = 2.119e6 x 266e-6 / 0.32 dyn/cm^2 = 1.32 mmHg, and mean P_Ao
= 1.40 mmHg (Hu et al.'s 1.39, the value the authors tuned their RCR to). The paper's 1.10 with
266 nl means its second cycle was still charging the Windkessel; a waveform cannot give both
in a state that repeats. The curve then has those three (CALIBRATE_KEYS) and the reconstruction's
own paper inputs (stroke volume, peak gradient) calibrated; the other metrics are predictions of
the FSI run with the curve, not of this surrogate, which lacks the valve's opening dynamics and the
fluid's inertia.

``--cycle 2 --method minimax --source-waveform CURVE`` calibrates for scenes reported on their
second cycle instead (docs/boundary.md section 4b): the law is fitted to the run's second cycle,
each metric's surrogate value is corrected by the ratio run / surrogate at the run's own curve, and
p_sys, t_relax and t_peak move until the worst relative miss of the eight flow and pressure metrics
(MINIMAX_KEYS) is as small as it gets: all eight are then calibration targets, and only the
mechanics and the Reynolds numbers (which follow from Q) are left as predictions.

Each curve written declares its calibration targets in its header (``# calibration_targets = ...``,
``waveform.read_calibration_targets``), so a run's report marks each metric calibrated or predicted.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np

from zfwarp.analysis.cycle import cycle_metrics
from zfwarp.analysis.paper import PAPER_VALUES
from zfwarp.boundary import reconstruction
from zfwarp.boundary.rcr import PAPER_INPUTS, RCROutlet, RCRParameters, derive_rcr_parameters
from zfwarp.boundary.waveform import read_calibration_targets
from zfwarp.cli import command_parser, run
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
    start-up (or, ``hold_during_startup=False``, the one of runs made before 2026-12-13), explicit in
    the outlet pressure as in the FSI step (``docs/valve_run.md``)."""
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


#: The second-cycle metrics the two-parameter calibration fits (calibration targets, not predictions).
CALIBRATE_KEYS = ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg")


def calibrate(law: ValveLaw, prm: reconstruction.ReconstructionParameters | None = None, rcr=None):
    """p_sys and t_relax: P_Ao max = the paper's; SV and mean P_Ao off by equal and opposite fractions."""
    from scipy.optimize import least_squares

    prm = prm or reconstruction.SHIPPED
    paper = PAPER_VALUES

    def with_x(x):
        return dataclasses.replace(prm, p_sys_mmhg=float(x[0]), t_relax_s=float(x[1]))

    def residual(x):
        m = surrogate_metrics(with_x(x), law, rcr)
        return [m["stroke_volume_nl"] / paper["stroke_volume_nl"] + m["p_ao_mean_mmhg"] / paper["p_ao_mean_mmhg"] - 2.0,
                m["p_ao_max_mmhg"] / paper["p_ao_max_mmhg"] - 1.0]

    lower = [prm.p_dia_mmhg + 0.5, prm.t_peak_s + 0.01]
    sol = least_squares(residual, [prm.p_sys_mmhg, prm.t_relax_s], bounds=(lower, [10.0, prm.cycle_s - 0.05]),
                        x_scale=[0.1, 0.01], diff_step=1e-3, xtol=1e-8)
    best = with_x(sol.x)
    return best, surrogate_metrics(best, law, rcr)


#: The second-cycle flow and pressure metrics the minimax calibration fits (calibration targets, not predictions).
MINIMAX_KEYS = ("stroke_volume_nl", "q_max_ul_s", "q_mean_ul_s", "p_ao_min_mmhg", "p_ao_max_mmhg",
                "p_ao_mean_mmhg", "gradient_peak_mmhg", "gradient_mean_mmhg")
#: What the minimax calibration moves: the peak, the end of relaxation and the time to the peak.
MINIMAX_PARAMETERS = ("p_sys_mmhg", "t_relax_s", "t_peak_s")
#: Each parameter's starting grid, as factors of the source curve's value.
GRID_FACTORS = (0.6, 0.8, 1.0, 1.2)


def calibrate_minimax(law: ValveLaw, source: reconstruction.ReconstructionParameters, run_metrics: dict,
                      rcr=None, names=MINIMAX_PARAMETERS):
    """The waveform parameters ``names`` that make the worst of the second cycle's MINIMAX_KEYS as
    close to the paper's as it can be, judged by the surrogate corrected toward the FSI.

    ``law`` is fitted to the run's second cycle, ``source`` is the curve that drove the run and
    ``run_metrics`` its second-cycle metrics: the correction is the ratio run / surrogate of each
    metric at ``source``, held fixed as the curve moves (the surrogate's own misses, a few per cent
    for a law fitted to the same cycle). Returns the parameters, the corrected predictions and the
    corrections. A coarse grid picks the starts of a Nelder-Mead search on the worst relative miss.
    """
    from scipy.optimize import minimize

    start = surrogate_metrics(source, law, rcr)
    correction = {k: run_metrics[k] / start[k] for k in MINIMAX_KEYS}

    def with_x(x):
        return dataclasses.replace(source, **{n: float(v) for n, v in zip(names, x)})

    def predicted(prm):
        m = surrogate_metrics(prm, law, rcr)
        return {k: m[k] * correction[k] for k in MINIMAX_KEYS}

    def worst(x):
        prm = with_x(x)
        if prm.t_peak_s < 0.02 or prm.t_relax_s < prm.t_peak_s + 0.02 or prm.p_sys_mmhg < prm.p_dia_mmhg + 0.5:
            return np.inf
        return max(abs(v / PAPER_VALUES[k] - 1.0) for k, v in predicted(prm).items())

    x0 = np.array([getattr(source, n) for n in names])
    grid = [x0 * np.array(f) for f in itertools.product(GRID_FACTORS, repeat=len(names))]
    starts = sorted(grid, key=worst)[:3]
    best = min((minimize(worst, x, method="Nelder-Mead", options=dict(xatol=1e-5, fatol=1e-6)) for x in starts),
               key=lambda r: r.fun)
    prm = with_x(best.x)
    return prm, predicted(prm), correction


def _read_series(path: Path) -> dict:
    import h5py

    if not path.is_file():
        raise ConfigError(f"{path}: no such time series (expected a run's timeseries.h5)")
    with h5py.File(path, "r") as f:
        missing = [k for k in ("t_s", "p_v_mmhg", "p_ao_mmhg", "q_valve_ml_s") if k not in f]
        if missing:
            raise ConfigError(f"{path}: missing {', '.join(missing)}: expected a zfwarp timeseries.h5")
        return {k: f[k][:] for k in ("t_s", "p_v_mmhg", "p_ao_mmhg", "q_valve_ml_s")}


def header_lines(law: ValveLaw, source: str, cycle: int, prm, moved, numbers: dict, correction=None) -> list[str]:
    """The CSV header's account of a calibration: the fitted law, what moved, what the surrogate gives."""
    moved_text = ", ".join(f"{name} = {getattr(prm, name):.9g}" for name in moved)
    lines = [f"# CALIBRATED against the FSI (zfwarp/boundary/surrogate.py) from {source}:",
             f"#   valve law fitted to its cycle {cycle}: Q = dP^2/(R_0 dP + c), R_0 = {law.r0_dyn_s_cm5:.4g} "
             f"dyn s/cm^5, c = {law.c_dyn2_s_cm7:.4g} dyn^2 s/cm^7; closing: R_close = "
             f"{law.closing_resistance_dyn_s_cm5:.4g} dyn s/cm^5 for {law.closing_volume_ml * 1e6:.3g} nl",
             f"#   moved: {moved_text} (the rest as shipped);"]
    if correction is None:
        lines.append("#   surrogate's second cycle (paper in brackets):")
        keys = ("stroke_volume_nl", "p_ao_max_mmhg", "p_ao_mean_mmhg", "p_ao_min_mmhg", "q_max_ul_s",
                "gradient_peak_mmhg")
    else:
        lines.append("#   the worst relative miss made smallest; predicted second cycle: the surrogate's x (the run's "
                     "/ the surrogate's at the run's curve), paper in brackets:")
        keys = MINIMAX_KEYS
    for key in keys:
        extra = "" if correction is None else f"  (x {correction[key]:.4f})"
        lines.append(f"#     {key} = {numbers[key]:.4g}  [{PAPER_VALUES[key]:g}]{extra}")
    return lines


def main(argv=None) -> int:
    parser = command_parser("zfwarp surrogate", __doc__, "zfwarp surrogate runs/coarse/timeseries.h5 --out curve.csv")
    parser.add_argument("timeseries", type=Path, help="an FSI run's timeseries.h5 (the cycle of --cycle is fitted)")
    parser.add_argument("--cycle-s", type=float, default=reconstruction.SHIPPED.cycle_s)
    parser.add_argument("--cycle", type=int, choices=(1, 2), default=1,
                        help="the run's cycle whose forward flow the valve law is fitted to (default 1)")
    parser.add_argument("--method", choices=("pressures", "minimax"), default="pressures",
                        help="pressures: p_sys, t_relax for the paper's P_Ao max, SV and mean P_Ao off by equal and "
                             "opposite fractions; minimax: p_sys, t_relax, t_peak for the smallest worst miss of the "
                             "second cycle's flow and pressure metrics, corrected toward the run (needs --cycle 2 and "
                             "--source-waveform)")
    parser.add_argument("--source-waveform", type=Path, default=None,
                        help="the curve that drove the run (its header's shape parameters), for --method minimax")
    parser.add_argument("--out", type=Path, default=Path("configs/ventricular_pressure_calibrated.csv"))
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    if args.method == "minimax" and (args.cycle != 2 or args.source_waveform is None):
        raise ConfigError("--method minimax corrects the surrogate toward the run's second cycle: it needs --cycle 2 "
                          "and --source-waveform (the curve that drove the run)")
    source = reconstruction.read_parameters(args.source_waveform) if args.method == "minimax" else None
    series = _read_series(args.timeseries)
    if args.out.exists() and not args.overwrite:
        raise ConfigError(f"{args.out} exists: pass --overwrite to replace it")
    cycle = args.cycle
    law = fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"], series["q_valve_ml_s"], args.cycle_s,
                        cycle=cycle)
    if args.method == "minimax":
        run_metrics = cycle_metrics(series, args.cycle_s, cycle=cycle, **_RE_INPUTS)  # the fitted cycle's
        prm, numbers, correction = calibrate_minimax(law, source, run_metrics)
        head = header_lines(law, str(args.timeseries), cycle, prm, MINIMAX_PARAMETERS, numbers, correction)
        fitted = (*MINIMAX_KEYS, *(read_calibration_targets(args.source_waveform) or ()))
    else:
        prm, numbers = calibrate(law)
        head = header_lines(law, str(args.timeseries), cycle, prm, ("p_sys_mmhg", "t_relax_s"), numbers)
        fitted = CALIBRATE_KEYS
    # a curve stays calibrated to what its source curve was built from, and adds what this fit targets
    targets = tuple(k for k in PAPER_VALUES if k in {*reconstruction.PAPER_TARGETS, *fitted})
    text = reconstruction.csv_text(prm, reconstruction.evaluate(prm), calibration_targets=targets)
    first, rest = text.split("\n", 1)
    args.out.write_text("\n".join([first, *head]) + "\n" + rest)  # it stays a reconstruction: say so first
    print(f"wrote {args.out}")
    print("\n".join(line[1:] for line in head[1:]))
    return 0


if __name__ == "__main__":
    run(main, "zfwarp surrogate")
