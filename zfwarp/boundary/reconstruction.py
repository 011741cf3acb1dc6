"""A documented reconstruction of the zebrafish ventricular pressure.

The digitized ventricular trace of Hu et al. 2001 (Anat. Rec. 264:1-12) that drove the paper's FSI
is not published as data. This module builds a stand-in from what is published, and writes it as a
CSV in the same format a real trace would use (``t_s, p_mmhg``), so that a measured trace can be
dropped in instead::

    python -m zfwarp.boundary.reconstruction --out configs/ventricular_pressure_reconstruction.csv

The shape (one cycle, t = 0 at the onset of contraction, period T = 0.32 s, 185 bpm):

* systolic rise, [0, t_peak]: p_ed -> p_sys along sin^2(pi/2 w), w = 1 - (1 - t/t_peak)^k_rise
  (a steep isovolumic upstroke that rounds into the ejection dome);
* relaxation, [t_peak, t_relax]: p_sys -> p_dia along cos^2(pi/2 w), w = ((t - t_peak)/(t_relax -
  t_peak))^k_fall (the dome holds through late ejection, then falls fast: isovolumic relaxation);
* diastolic filling, [t_relax, T]: p_dia -> p_ed along sin^2, plus an atrial kick: a raised-cosine
  bump of height kick_mmhg and half-width kick_halfwidth_s ending at T.

Every piece has zero slope at its ends, so the curve is C^1; the inlet pipeline then smooths it
with the 0.025 s cosine bump.

Calibration against the published numbers, through a companion 0D model: the smoothed pressure
drives an ideal-diode valve of resistance R_v into the RCR outlet with the parameters derived by the
authors' method (``zfwarp.boundary.rcr``). Its periodic steady state gives an aortic pressure A(t)
and the flow Q(t). Three parameters are solved for three targets:

* p_sys such that the smoothed ventricular peak equals the aortic (bulbus) peak 2.08 mmHg plus the
  peak transvalvular gradient 0.62 mmHg of the paper's FSI, i.e. 2.70 mmHg;
* p_dia (and p_ed = p_dia + fill_mmhg) such that the mean closing load, the time average of A - V
  while A > V, is 0.925 mmHg (the design pressure of the valve, from Hu et al. via the paper);
* R_v such that the stroke volume is 266 nl (the flow target of the paper's RCR tuning).

The aortic min / max / mean (target 0.89 / 2.08 / 1.39 mmHg) and the ejection time are then checks,
printed into the CSV header. The companion model is not the FSI: it lacks the valve's dynamics and
the fluid's inertia; it only makes the reconstruction consistent with the published aortic numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp.boundary.rcr import PAPER_INPUTS, RCRParameters, derive_rcr_parameters
from zfwarp.boundary.waveform import (
    DEFAULT_RADIUS_S,
    DEFAULT_TERMS,
    FourierWaveform,
    calibration_line,
    waveform_from_trace,
)
from zfwarp.config.errors import ConfigError
from zfwarp.config.units import DYN_CM2_PER_MMHG, ML_PER_NL

#: Published targets (mmHg, nl).
TARGETS = dict(aortic_min_mmhg=0.89, aortic_max_mmhg=2.08, aortic_mean_mmhg=1.39,
               ventricular_peak_minus_aortic_peak_mmhg=0.62,
               closing_load_mmhg=0.925, stroke_volume_nl=266.0)


@dataclass(frozen=True)
class ReconstructionParameters:
    """The named shape parameters (times in s from the onset of contraction, pressures in mmHg)."""

    cycle_s: float = 0.32
    p_sys_mmhg: float = 2.7009        # peak of the raw shape (calibrated: smoothed peak = 2.08 + 0.62)
    p_dia_mmhg: float = 0.0519        # early-diastolic minimum (calibrated: closing load 0.925)
    fill_mmhg: float = 0.10           # passive filling rise over diastole: p_ed = p_dia + fill
    t_peak_s: float = 0.085           # onset to systolic peak
    t_relax_s: float = 0.170          # onset to the end of relaxation (p reaches p_dia)
    k_rise: float = 2.0               # skew of the upstroke (1: symmetric sin^2)
    k_fall: float = 2.5               # skew of the fall (1: symmetric; > 1 holds the dome longer)
    kick_mmhg: float = 0.25           # atrial kick height above the filling curve
    kick_halfwidth_s: float = 0.030   # atrial kick half-width (it ends at t = T)
    valve_resistance_dyn_s_cm5: float = 4.162e5  # R_v of the companion model (calibrated: 266 nl)

    @property
    def p_ed_mmhg(self) -> float:
        return self.p_dia_mmhg + self.fill_mmhg


def ventricular_shape_mmhg(t_s, prm: ReconstructionParameters) -> np.ndarray:
    """The raw (unsmoothed) reconstruction at times t in [0, T] (periodic beyond)."""
    t = np.mod(np.asarray(t_s, dtype=float), prm.cycle_s)
    p = np.empty_like(t)
    rise = t < prm.t_peak_s
    fall = (t >= prm.t_peak_s) & (t < prm.t_relax_s)
    dia = t >= prm.t_relax_s
    w = 1.0 - (1.0 - t[rise] / prm.t_peak_s) ** prm.k_rise
    p[rise] = prm.p_ed_mmhg + (prm.p_sys_mmhg - prm.p_ed_mmhg) * np.sin(0.5 * np.pi * w) ** 2
    w = ((t[fall] - prm.t_peak_s) / (prm.t_relax_s - prm.t_peak_s)) ** prm.k_fall
    p[fall] = prm.p_dia_mmhg + (prm.p_sys_mmhg - prm.p_dia_mmhg) * np.cos(0.5 * np.pi * w) ** 2
    w = (t[dia] - prm.t_relax_s) / (prm.cycle_s - prm.t_relax_s)
    p[dia] = prm.p_dia_mmhg + prm.fill_mmhg * np.sin(0.5 * np.pi * w) ** 2
    s = t - (prm.cycle_s - prm.kick_halfwidth_s)
    kick = np.abs(s) < prm.kick_halfwidth_s
    p[kick] += prm.kick_mmhg * 0.5 * (1.0 + np.cos(np.pi * s[kick] / prm.kick_halfwidth_s))
    return p


def sample_times(prm: ReconstructionParameters, dt_s: float = 5e-4) -> np.ndarray:
    n = int(round(prm.cycle_s / dt_s))
    return np.linspace(0.0, prm.cycle_s, n + 1)


def smoothed_waveform(prm: ReconstructionParameters, dt_s: float = 5e-4) -> FourierWaveform:
    t = sample_times(prm, dt_s)
    return waveform_from_trace(t, ventricular_shape_mmhg(t, prm), cycle_s=prm.cycle_s,
                               smoothing_radius_s=DEFAULT_RADIUS_S, n_terms=DEFAULT_TERMS)


def companion_model(v_mmhg: np.ndarray, dt_s: float, rcr: RCRParameters, valve_resistance: float,
                    cycles: int = 14) -> dict:
    """Periodic steady state of an ideal-diode valve (resistance R_v) into the RCR network.

    ``v_mmhg``: P_V at t = 0, dt, ..., T - dt. Backward Euler in P_wk: open (V > P_wk) gives
    Q = (V - P_wk)/(R_v + R_p); A = P_wk + R_p Q. Returns A (mmHg), Q (ml/s) over the last cycle.
    """
    v = np.asarray(v_mmhg, dtype=float) * DYN_CM2_PER_MMHG
    rs = valve_resistance + rcr.r_p_dyn_s_cm5
    c_dt = rcr.c_cm5_dyn / dt_s
    g_d = 1.0 / rcr.r_d_dyn_s_cm5
    p = float(np.mean(v))
    a = np.empty_like(v)
    q = np.empty_like(v)
    vl = v.tolist()
    for _ in range(cycles):
        for j, vj in enumerate(vl):
            p_open = (c_dt * p + vj / rs) / (c_dt + g_d + 1.0 / rs)
            if vj > p_open:
                p = p_open
                q[j] = (vj - p) / rs
            else:
                p = c_dt * p / (c_dt + g_d)
                q[j] = 0.0
            a[j] = p
    a += rcr.r_p_dyn_s_cm5 * q
    return dict(a_mmhg=a / DYN_CM2_PER_MMHG, q_ml_s=q)


def evaluate(prm: ReconstructionParameters, rcr: RCRParameters | None = None, dt_s: float = 5e-5) -> dict:
    """The companion model's numbers for a parameter set (smoothed P_V)."""
    rcr = rcr or derive_rcr_parameters(**PAPER_INPUTS)
    wave = smoothed_waveform(prm)
    n = int(round(prm.cycle_s / dt_s))
    t = np.arange(n) * (prm.cycle_s / n)
    v = wave.pressure_mmhg(t)
    out = companion_model(v, prm.cycle_s / n, rcr, prm.valve_resistance_dyn_s_cm5)
    a, q = out["a_mmhg"], out["q_ml_s"]
    closing = a > v
    forward = q > 0.0
    return dict(ventricular_max_mmhg=float(v.max()), ventricular_min_mmhg=float(v.min()),
                ventricular_end_diastolic_mmhg=float(v[0]),
                aortic_min_mmhg=float(a.min()), aortic_max_mmhg=float(a.max()), aortic_mean_mmhg=float(a.mean()),
                ventricular_peak_minus_aortic_peak_mmhg=float(v.max() - a.max()),
                peak_gradient_mmhg=float(np.max(v - a)),
                mean_gradient_forward_mmhg=float(np.mean((v - a)[forward])) if forward.any() else 0.0,
                closing_load_mmhg=float(np.mean((a - v)[closing])) if closing.any() else 0.0,
                stroke_volume_nl=float(np.sum(q) * (prm.cycle_s / n) / ML_PER_NL),
                q_max_ul_s=float(q.max() * 1e3),
                ejection_fraction_of_cycle=float(np.mean(forward)))


def calibrate(prm: ReconstructionParameters | None = None, rcr: RCRParameters | None = None):
    """Solve p_sys, p_dia, R_v for the smoothed peak 2.70, closing load 0.925, stroke volume 266 nl."""
    from scipy.optimize import least_squares

    prm = prm or ReconstructionParameters()
    rcr = rcr or derive_rcr_parameters(**PAPER_INPUTS)
    peak_target = TARGETS["aortic_max_mmhg"] + TARGETS["ventricular_peak_minus_aortic_peak_mmhg"]

    def with_x(x):
        return dataclasses.replace(prm, p_sys_mmhg=x[0], p_dia_mmhg=x[1], valve_resistance_dyn_s_cm5=x[2] * 1e5)

    def residual(x):
        e = evaluate(with_x(x), rcr)
        return [e["ventricular_max_mmhg"] - peak_target, e["closing_load_mmhg"] - TARGETS["closing_load_mmhg"],
                (e["stroke_volume_nl"] - TARGETS["stroke_volume_nl"]) / 100.0]

    x0 = [prm.p_sys_mmhg, prm.p_dia_mmhg, prm.valve_resistance_dyn_s_cm5 / 1e5]
    sol = least_squares(residual, x0, x_scale=[0.1, 0.1, 0.1], xtol=1e-10, ftol=1e-12, gtol=1e-12,
                        diff_step=1e-4)
    best = with_x(sol.x)
    return best, evaluate(best, rcr)


#: The parameters shipped in configs/: the defaults above, whose three calibrated values are
#: ``calibrate()``'s solution rounded to 4-5 digits (``--calibrate`` reruns it).
SHIPPED = ReconstructionParameters()


#: The paper's own numbers among the reconstruction's inputs (its other inputs are Hu et al.'s aortic
#: pressures, not the paper's FSI results): a run driven by it has these metrics calibrated.
PAPER_TARGETS = ("stroke_volume_nl", "gradient_peak_mmhg")


def csv_text(prm: ReconstructionParameters, numbers: dict, dt_s: float = 5e-4,
             calibration_targets: tuple[str, ...] = PAPER_TARGETS) -> str:
    t = sample_times(prm, dt_s)
    p = ventricular_shape_mmhg(t, prm)
    p[-1] = p[0]
    fields = dataclasses.asdict(prm)
    lines = [
        "# RECONSTRUCTION, NOT MEASURED DATA.",
        "# Zebrafish (adult) ventricular pressure over one cardiac cycle, t = 0 at the onset of contraction.",
        "# The digitized trace of Hu et al. 2001 (Anat. Rec. 264:1-12) that drove Kaiser et al.'s FSI is not",
        "# published; this curve is built from published numbers only, by zfwarp/boundary/reconstruction.py:",
        "#   python -m zfwarp.boundary.reconstruction --out configs/ventricular_pressure_reconstruction.csv",
        "# Built from: aortic (bulbus) min/max/mean 0.89/2.08/1.39 mmHg (Hu et al. via the paper); peak",
        "# transvalvular gradient 0.62 mmHg (the paper's FSI); mean closing load 0.925 mmHg (mean A - V while",
        "# A > V); stroke volume 266 nl; 185 bpm (T = 0.32 s); a low end-diastolic pressure.",
        "# Calibrated through a 0D companion model (ideal-diode valve of resistance R_v into the RCR outlet",
        "# derived by the authors' method), on the series smoothed with the 0.025 s cosine bump:",
        "#   smoothed peak = 2.08 + 0.62 mmHg, closing load = 0.925 mmHg, stroke volume = 266 nl.",
        "# Shape parameters (see the module's docstring):",
    ]
    lines += [f"#   {k} = {v:.9g}" for k, v in fields.items()]
    lines += [f"#   p_ed_mmhg = {prm.p_ed_mmhg:.6g}", "# Companion-model results (smoothed P_V; target in brackets):"]
    for key, value in numbers.items():
        target = TARGETS.get(key)
        lines.append(f"#   {key} = {value:.4g}" + (f"  [{target:g}]" if target is not None else ""))
    lines += ["# To use a measured trace instead: the same format, 't_s,p_mmhg' rows, times increasing, the",
              "# last row closing the period (its value should equal the first).",
              calibration_line(calibration_targets),
              "t_s,p_mmhg"]
    lines += [f"{ti:.6f},{pi:.6f}" for ti, pi in zip(t, p)]
    return "\n".join(lines) + "\n"


def read_parameters(path) -> ReconstructionParameters:
    """The shape parameters a curve written by ``csv_text`` names in its header (to the digits it gives)."""
    if not Path(path).is_file():
        raise ConfigError(f"{path}: no such curve (expected a ventricular-pressure CSV with its shape parameters)")
    names = {f.name for f in dataclasses.fields(ReconstructionParameters)}
    found = {}
    for line in Path(path).read_text().splitlines():
        if not line.startswith("#"):
            break
        name, _, value = line[1:].strip().partition(" = ")
        if name in names:
            found[name] = float(value)
    if not found:
        raise ConfigError(f"{path}: no shape parameters in its header (expected a curve written by "
                          "zfwarp.boundary.reconstruction or zfwarp.boundary.surrogate)")
    return dataclasses.replace(SHIPPED, **found)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m zfwarp.boundary.reconstruction",
                                     description="Write the documented reconstruction of the ventricular pressure.")
    parser.add_argument("--out", default="configs/ventricular_pressure_reconstruction.csv")
    parser.add_argument("--calibrate", action="store_true",
                        help="re-solve p_sys, p_dia, R_v from the shipped values (a few seconds)")
    parser.add_argument("--coefficients", default=None,
                        help="also write the smoothed 600-term coefficient file here")
    args = parser.parse_args(argv)
    prm = SHIPPED
    if args.calibrate:
        prm, numbers = calibrate(prm)
    else:
        numbers = evaluate(prm)
    Path(args.out).write_text(csv_text(prm, numbers))
    print(f"wrote {args.out}")
    for key, value in numbers.items():
        print(f"  {key:32s} {value:.4g}" + (f"  (target {TARGETS[key]:g})" if key in TARGETS else ""))
    if args.calibrate:
        print("calibrated:", ", ".join(f"{k} = {getattr(prm, k):.6g}" for k in
                                       ("p_sys_mmhg", "p_dia_mmhg", "valve_resistance_dyn_s_cm5")))
    if args.coefficients:
        smoothed_waveform(prm).write(args.coefficients)
        print(f"wrote {args.coefficients}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
