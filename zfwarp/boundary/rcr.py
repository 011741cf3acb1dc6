"""The outlet: a three-element Windkessel (RCR) network, integrated on the host.

The network: the outlet flux Q (ml/s = cm^3/s) passes a proximal resistance R_p into a node at
pressure P_wk, which a capacitance C (compliance of the distal vessels) and a distal resistance R_d
to zero pressure load::

    C dP_wk/dt = Q - P_wk / R_d,        P_Ao = P_wk + R_p Q.

Its input impedance is Z(w) = R_p + R_d / (1 + i w R_d C). zfwarp integrates it as the authors do
(``CirculationModel_aorta.cpp``): once per time step, after the fluid step, with the outlet flux of
the new velocity, backward Euler::

    P_wk <- (C/dt P_wk + Q) / (C/dt + 1/R_d),      P_Ao = P_wk + R_p Q.

Start-up (the authors' ``RCR_ON_TIME`` with ``P_initial_aorta_equal_to_ventricle``, as in their
``CirculationModel_aorta.cpp`` of 2025-2026): the pressure imposed at the outlet is

    t <  t_eq = equal_fraction t_on:   P_out(t) = P_V(t)                  (the outlet follows the inlet)
    t_eq <= t < t_on:                  P_out(t) = (1 - s) P_V(t_eq) + s P_wk(0) + R_p Q,  s = (t - t_eq)/(t_on - t_eq)
    t >= t_on:                         P_out(t) = P_Ao(t) = P_wk(t) + R_p Q

with t_on = cycle/4 and equal_fraction = 1/10 by default. What is ramped is the *weight* s, linearly
from 0 to 1; its two ends are the ventricular pressure held at its value at t_eq (the authors keep it
in ``d_P_min_linear_interp``) and the Windkessel pressure, to which the proximal drop R_p Q is added
in full ("then gets the proximal resistance, no capacitor"). The capacitor is *held* at P_wk(0) =
1.2575 mmHg until t_on (the authors integrate it only in their ``else`` branch), so the volume that
leaves during the start-up does not charge it. ``hold_during_startup=False`` integrates it from
t = 0 instead and ramps to the live P_Ao, zfwarp's reading of the start-up before it read that code
(kept to replay runs made with it; docs/boundary.md gives the difference it makes).

All quantities are CGS: pressure dyn/cm^2, flux ml/s, resistance dyn s/cm^5, compliance cm^5/dyn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from zfwarp.config.units import dyn_cm2_to_mmhg, mmhg_to_dyn_cm2

#: The authors' inputs to their parameter script (spec README, "Known inconsistencies").
PAPER_INPUTS = dict(p_min_mmhg=0.8349, p_max_mmhg=2.0820, p_mean_mmhg=1.3912, q_mean_ml_s=8.2187e-4,
                    beat_s=0.323651, ratio=77.0 / 1185.0, tau_fraction=0.6)
#: The values the authors' script gives for those inputs.
AUTHORS_SCRIPT_VALUES = dict(r_p_dyn_s_cm5=1.3769e5, r_d_dyn_s_cm5=2.1190e6, c_cm5_dyn=1.0029e-7)
#: The values printed in the paper's appendix.
PAPER_PRINTED_VALUES = dict(r_p_dyn_s_cm5=1.3e4, r_d_dyn_s_cm5=2.1e6, c_cm5_dyn=1.0e-7, ratio=0.065)


@dataclass(frozen=True)
class RCRParameters:
    """R_p, C, R_d of the network (CGS)."""

    r_p_dyn_s_cm5: float
    c_cm5_dyn: float
    r_d_dyn_s_cm5: float

    def __post_init__(self):
        for name in ("r_p_dyn_s_cm5", "c_cm5_dyn", "r_d_dyn_s_cm5"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} = {value!r}: expected a finite value >= 0")
        if self.c_cm5_dyn <= 0.0 or self.r_d_dyn_s_cm5 <= 0.0:
            raise ValueError("C and R_d must be > 0")

    @property
    def tau_s(self) -> float:
        """The diastolic decay time R_d C (s)."""
        return self.r_d_dyn_s_cm5 * self.c_cm5_dyn

    def impedance(self, omega_rad_s: float) -> complex:
        """Input impedance Z(w) = R_p + R_d / (1 + i w R_d C) (dyn s/cm^5)."""
        return self.r_p_dyn_s_cm5 + self.r_d_dyn_s_cm5 / (1.0 + 1j * omega_rad_s * self.tau_s)


def derive_rcr_parameters(p_min_mmhg: float, p_max_mmhg: float, p_mean_mmhg: float, q_mean_ml_s: float,
                          beat_s: float, ratio: float, tau_fraction: float) -> RCRParameters:
    """The authors' method (Kaiser et al. 2020).

    R_total = P_mean / Q_mean splits as R_p = R_total ratio/(1+ratio), R_d = R_total/(1+ratio), with
    ratio = R_p/R_d; C is chosen so that a diastolic decay P_max exp(-t/(R_d C)) reaches P_min after
    tau = tau_fraction * beat: C = -tau / (R_d ln(P_min/P_max)).
    """
    if not (0.0 < p_min_mmhg < p_max_mmhg):
        raise ValueError(f"expected 0 < P_min < P_max, got P_min = {p_min_mmhg}, P_max = {p_max_mmhg}")
    if p_mean_mmhg <= 0.0 or q_mean_ml_s <= 0.0 or beat_s <= 0.0 or ratio < 0.0 or tau_fraction <= 0.0:
        raise ValueError("expected P_mean, Q_mean, beat, tau_fraction > 0 and ratio >= 0")
    r_total = mmhg_to_dyn_cm2(p_mean_mmhg) / q_mean_ml_s
    r_p = r_total * ratio / (1.0 + ratio)
    r_d = r_total / (1.0 + ratio)
    tau = tau_fraction * beat_s
    c = -tau / (r_d * math.log(p_min_mmhg / p_max_mmhg))
    return RCRParameters(r_p_dyn_s_cm5=r_p, c_cm5_dyn=c, r_d_dyn_s_cm5=r_d)


def paper_comparison(params: RCRParameters | None = None) -> dict:
    """The derived parameters beside the authors' script and the paper's printed values.

    The paper prints R_p = 1.3e4 with R_p/R_d = 0.065 and R_d = 2.1e6; 0.065 x 2.1e6 = 1.37e5, so the
    printed R_p is inconsistent with the stated ratio (a factor 10 slip); the authors' script and the
    method give 1.3769e5.
    """
    if params is None:
        params = derive_rcr_parameters(**PAPER_INPUTS)
    rows = {}
    for key in ("r_p_dyn_s_cm5", "r_d_dyn_s_cm5", "c_cm5_dyn"):
        derived = getattr(params, key)
        rows[key] = dict(derived=derived, authors_script=AUTHORS_SCRIPT_VALUES[key],
                         paper_printed=PAPER_PRINTED_VALUES[key],
                         rel_diff_script=derived / AUTHORS_SCRIPT_VALUES[key] - 1.0)
    ratio_printed = PAPER_PRINTED_VALUES["r_p_dyn_s_cm5"] / PAPER_PRINTED_VALUES["r_d_dyn_s_cm5"]
    note = (f"paper prints R_p = 1.3e4 dyn s/cm^5, but its stated R_p/R_d = 0.065 with R_d = 2.1e6 gives "
            f"{0.065 * 2.1e6:.3g}; printed R_p/R_d = {ratio_printed:.4f}, not 0.065: the printed R_p is "
            f"inconsistent; zfwarp uses the derived R_p = {params.r_p_dyn_s_cm5:.5g}")
    return dict(rows=rows, note=note)


def format_comparison(params: RCRParameters | None = None) -> str:
    """A few lines for the simulate command to print."""
    cmp = paper_comparison(params)
    names = {"r_p_dyn_s_cm5": "R_p (dyn s/cm^5)", "r_d_dyn_s_cm5": "R_d (dyn s/cm^5)",
             "c_cm5_dyn": "C (cm^5/dyn)"}
    lines = [f"{'RCR outlet':18s} {'derived':>12s} {'authors':>12s} {'paper':>10s}"]
    for key, row in cmp["rows"].items():
        lines.append(f"{names[key]:18s} {row['derived']:12.5g} {row['authors_script']:12.5g} "
                     f"{row['paper_printed']:10.3g}")
    lines.append("note: " + cmp["note"])
    return "\n".join(lines)


class RCROutlet:
    """The Windkessel state and the outlet pressure, with the start-up ramp.

    Use per time step (t_n -> t_n + dt)::

        p_out = outlet.outlet_pressure_dyn_cm2()     # boundary value for the step, at t_n
        ... fluid step ...
        outlet.advance(dt_s, q_ml_s)                 # Q through the outlet from the new velocity

    ``p_ventricle`` (t_s -> dyn/cm^2) gives P_V for the start-up; without it the start-up is off
    and the outlet pressure is P_Ao from t = 0.
    """

    def __init__(self, params: RCRParameters, *, p_wk_initial_dyn_cm2: float = mmhg_to_dyn_cm2(1.2575),
                 t_on_s: float = 0.32 / 4.0, equal_fraction: float = 0.1,
                 p_ventricle: Callable[[float], float] | None = None, t_s: float = 0.0,
                 hold_during_startup: bool = True):
        if t_on_s < 0.0 or not (0.0 <= equal_fraction < 1.0):
            raise ValueError("expected t_on_s >= 0 and 0 <= equal_fraction < 1")
        self.params = params
        self.t_on_s = float(t_on_s)
        self.equal_fraction = float(equal_fraction)
        self.p_ventricle = p_ventricle
        self.hold_during_startup = bool(hold_during_startup)
        self.t_s = float(t_s)
        self.p_wk_dyn_cm2 = float(p_wk_initial_dyn_cm2)
        self.q_ml_s = 0.0
        self.steps = 0

    # -- the network ------------------------------------------------------------------------------
    @property
    def p_ao_dyn_cm2(self) -> float:
        """The Windkessel's outlet pressure P_Ao = P_wk + R_p Q (no start-up)."""
        return self.p_wk_dyn_cm2 + self.params.r_p_dyn_s_cm5 * self.q_ml_s

    def advance(self, dt_s: float, q_ml_s: float) -> float:
        """One backward-Euler step with the outlet flux at the new time; returns P_Ao (dyn/cm^2).
        Before t_on, with the start-up's capacitor held, only the flux and the time move."""
        if not self.holding:
            c_dt = self.params.c_cm5_dyn / dt_s
            self.p_wk_dyn_cm2 = (c_dt * self.p_wk_dyn_cm2 + q_ml_s) / (c_dt + 1.0 / self.params.r_d_dyn_s_cm5)
        self.q_ml_s = float(q_ml_s)
        self.t_s += dt_s
        self.steps += 1
        return self.p_ao_dyn_cm2

    # -- the start-up -----------------------------------------------------------------------------
    @property
    def t_equal_s(self) -> float:
        return self.equal_fraction * self.t_on_s

    @property
    def holding(self) -> bool:
        """Whether the capacitor is held now (the start-up before t_on, as the authors do)."""
        return self.hold_during_startup and self.p_ventricle is not None and self.t_s < self.t_on_s

    def ramp_weight(self, t_s: float | None = None) -> float:
        """s(t): 0 before t_eq, linear to 1 at t_on, 1 after."""
        t = self.t_s if t_s is None else t_s
        if self.p_ventricle is None or t >= self.t_on_s:
            return 1.0
        if t < self.t_equal_s:
            return 0.0
        return (t - self.t_equal_s) / (self.t_on_s - self.t_equal_s)

    def outlet_pressure_dyn_cm2(self) -> float:
        """The pressure to impose at the outlet now (at ``t_s``), start-up included."""
        t = self.t_s
        if self.p_ventricle is None or t >= self.t_on_s:
            return self.p_ao_dyn_cm2
        if t < self.t_equal_s:
            return float(self.p_ventricle(t))
        s = self.ramp_weight(t)
        held_end = float(self.p_ventricle(self.t_equal_s))
        if self.hold_during_startup:
            return (1.0 - s) * held_end + s * self.p_wk_dyn_cm2 + self.params.r_p_dyn_s_cm5 * self.q_ml_s
        return (1.0 - s) * held_end + s * self.p_ao_dyn_cm2

    # -- checkpoints ------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The state as plain floats (parameters included, to check a restart against the scene)."""
        return dict(t_s=self.t_s, p_wk_dyn_cm2=self.p_wk_dyn_cm2, q_ml_s=self.q_ml_s, steps=self.steps,
                    r_p_dyn_s_cm5=self.params.r_p_dyn_s_cm5, c_cm5_dyn=self.params.c_cm5_dyn,
                    r_d_dyn_s_cm5=self.params.r_d_dyn_s_cm5, t_on_s=self.t_on_s,
                    equal_fraction=self.equal_fraction, hold_during_startup=float(self.hold_during_startup))

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()``; the parameters must match this outlet's (else ValueError)."""
        for key in ("r_p_dyn_s_cm5", "c_cm5_dyn", "r_d_dyn_s_cm5", "t_on_s", "equal_fraction", "hold_during_startup"):
            mine = getattr(self.params, key) if hasattr(self.params, key) else getattr(self, key)
            if not math.isclose(float(state[key]), mine, rel_tol=1e-12, abs_tol=0.0):
                raise ValueError(f"checkpoint has {key} = {state[key]!r}, this outlet has {mine!r}")
        self.t_s = float(state["t_s"])
        self.p_wk_dyn_cm2 = float(state["p_wk_dyn_cm2"])
        self.q_ml_s = float(state["q_ml_s"])
        self.steps = int(state["steps"])

    def summary(self) -> str:
        """One line for logs: P_wk, P_Ao in mmHg and Q."""
        return (f"t = {self.t_s:.6f} s, P_wk = {dyn_cm2_to_mmhg(self.p_wk_dyn_cm2):.4f} mmHg, "
                f"P_Ao = {dyn_cm2_to_mmhg(self.p_ao_dyn_cm2):.4f} mmHg, Q = {self.q_ml_s:.4e} ml/s")
