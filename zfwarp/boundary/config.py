"""Scene blocks of the boundary models: ``[inlet]`` (ventricular pressure) and ``[outlet]`` (RCR).

Not registered in ``zfwarp.config.scene`` here; the scene wiring builds them with ``parse_section``.
Pressures in mmHg and flux in ml/s at the edge, as the key names say; the builders give CGS objects.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from zfwarp.boundary.rcr import PAPER_INPUTS, RCROutlet, RCRParameters, derive_rcr_parameters
from zfwarp.boundary.waveform import FourierWaveform, load_waveform
from zfwarp.config.parse import input_path, option
from zfwarp.config.units import mmhg_to_dyn_cm2


@dataclass(frozen=True)
class InletConfig:
    """Scene block ``[inlet]``: the ventricular pressure P_V(t)."""

    waveform_file: str = option("ventricular_pressure_calibrated.csv",
                                doc="CSV trace (t_s, p_mmhg) or the authors' Fourier coefficient file; a "
                                    "relative path beside the scene file, else a shipped waveform's name")
    waveform_format: str = option("auto", doc="'csv', 'coefficients', or 'auto' (.csv suffix = trace)",
                                  choices=("auto", "csv", "coefficients"))
    cycle_s: float = option(0.32, doc="simulated cardiac cycle (s); the trace is time-scaled to it", gt=0.0)
    source_period_s: float | None = option(None, doc="period of the trace in the file (s); default: the CSV's "
                                           "time span, or line 2 of a coefficient file", gt=0.0)
    smoothing_radius_s: float = option(0.025, doc="radius of the normalized cosine bump (s, source time); "
                                       "0 = no smoothing; CSV traces only", ge=0.0)
    fourier_terms: int = option(600, doc="number of Fourier terms N kept", ge=1)
    phase_offset_s: float = option(0.0, doc="time into the cycle at which the run starts (s)", ge=0.0)

    def build(self, scene_file: str | Path | None = None) -> FourierWaveform:
        """The waveform; a relative ``waveform_file`` is looked for beside ``scene_file``, then among
        the shipped waveforms (``config.input_path``)."""
        return load_waveform(input_path(self.waveform_file, scene_file), cycle_s=self.cycle_s, source_period_s=self.source_period_s,
                             smoothing_radius_s=self.smoothing_radius_s, n_terms=self.fourier_terms,
                             phase_offset_s=self.phase_offset_s, file_format=self.waveform_format)


@dataclass(frozen=True)
class OutletConfig:
    """Scene block ``[outlet]``: the three-element Windkessel.

    ``parameters = "derived"`` (default) computes R_p, C, R_d from the data fields by the authors'
    method; ``"given"`` takes r_p / c / r_d as they are.
    """

    parameters: str = option("derived", doc="'derived' (from the data fields) or 'given' (r_p, c, r_d)",
                             choices=("derived", "given"))
    r_p_dyn_s_cm5: float = option(0.0, doc="proximal resistance R_p (dyn s/cm^5), for 'given'", ge=0.0)
    c_cm5_dyn: float = option(0.0, doc="capacitance C (cm^5/dyn), for 'given'", ge=0.0)
    r_d_dyn_s_cm5: float = option(0.0, doc="distal resistance R_d (dyn s/cm^5), for 'given'", ge=0.0)
    p_min_mmhg: float = option(PAPER_INPUTS["p_min_mmhg"], doc="aortic minimum pressure (mmHg)", gt=0.0)
    p_max_mmhg: float = option(PAPER_INPUTS["p_max_mmhg"], doc="aortic maximum pressure (mmHg)", gt=0.0)
    p_mean_mmhg: float = option(PAPER_INPUTS["p_mean_mmhg"], doc="aortic mean pressure (mmHg)", gt=0.0)
    q_mean_ml_s: float = option(PAPER_INPUTS["q_mean_ml_s"], doc="mean outlet flow (ml/s)", gt=0.0)
    beat_s: float = option(PAPER_INPUTS["beat_s"], doc="beat length of the data (s)", gt=0.0)
    ratio: float = option(PAPER_INPUTS["ratio"], doc="R_p / R_d (77/1185 = 0.065, Laskey et al.)", ge=0.0)
    tau_fraction: float = option(PAPER_INPUTS["tau_fraction"], doc="decay time P_max -> P_min, fraction of the "
                                 "beat", gt=0.0)
    p_wk_initial_mmhg: float = option(1.2575, doc="initial Windkessel pressure P_wk (mmHg)")
    startup: bool = option(True, doc="start-up: P_out = P_V, then a linear ramp to the Windkessel pressure")
    t_on_fraction: float = option(0.25, doc="t_on, end of the start-up ramp, as a fraction of the cycle", ge=0.0)
    equal_fraction: float = option(0.1, doc="P_out = P_V until equal_fraction t_on", ge=0.0, lt=1.0)
    hold_windkessel_in_startup: bool = option(True, doc="hold P_wk at p_wk_initial until t_on, as the authors do "
                                              "(false: integrate it from t = 0, zfwarp's earlier start-up)")
    update_every_steps: int = option(1, doc="advance the RCR once every this many steps, with the mean outlet "
                                     "flux over them (the outlet pressure then lags by up to that many steps, "
                                     "and the recorded fluxes are the last block's means)", ge=1)

    def __post_init__(self):
        if self.parameters == "given" and (self.c_cm5_dyn <= 0.0 or self.r_d_dyn_s_cm5 <= 0.0):
            raise ValueError("parameters = 'given' needs c_cm5_dyn > 0 and r_d_dyn_s_cm5 > 0 (and r_p_dyn_s_cm5)")
        if self.parameters == "derived" and not self.p_min_mmhg < self.p_max_mmhg:
            raise ValueError(f"p_min_mmhg = {self.p_min_mmhg} must be < p_max_mmhg = {self.p_max_mmhg}")

    def rcr_parameters(self) -> RCRParameters:
        if self.parameters == "given":
            return RCRParameters(self.r_p_dyn_s_cm5, self.c_cm5_dyn, self.r_d_dyn_s_cm5)
        return derive_rcr_parameters(self.p_min_mmhg, self.p_max_mmhg, self.p_mean_mmhg, self.q_mean_ml_s,
                                     self.beat_s, self.ratio, self.tau_fraction)

    def build(self, cycle_s: float, p_ventricle=None) -> RCROutlet:
        """The outlet; ``p_ventricle`` (t -> dyn/cm^2, e.g. the inlet waveform) enables the start-up."""
        return RCROutlet(self.rcr_parameters(), p_wk_initial_dyn_cm2=mmhg_to_dyn_cm2(self.p_wk_initial_mmhg),
                         t_on_s=self.t_on_fraction * cycle_s, equal_fraction=self.equal_fraction,
                         p_ventricle=p_ventricle if self.startup else None,
                         hold_during_startup=self.hold_windkessel_in_startup)
