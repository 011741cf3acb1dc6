"""The paper's values to compare a run with, each of a run's values marked by what it is: a
calibration target of the run's inlet waveform, or a prediction.

The ventricular pressure that drove the paper's FSI is not published, so the inlet waveforms are
calibrated; each waveform file declares the metrics it was fitted to (``# calibration_targets``).
A metric that follows from a calibrated one (a Reynolds number from its flow) counts as calibrated.
"""

from __future__ import annotations

# The paper's FSI results (second cycle, fine scene: the paper's results section and its table). Mechanics: diastole, layer 1.
PAPER_VALUES = {
    "stroke_volume_nl": 266.0, "q_max_ul_s": 5.25, "q_mean_ul_s": 2.85, "re_max": 2.30, "re_mean": 1.25,
    "p_ao_min_mmhg": 0.52, "p_ao_max_mmhg": 2.14, "p_ao_mean_mmhg": 1.10,
    "gradient_peak_mmhg": 0.62, "gradient_mean_mmhg": 0.34,
    "stretch_circ_mean": 1.12, "stress_circ_mean": 2.36e4, "modulus_circ_mean": 1.36e6,
    "stretch_radial_mean": 1.44, "stress_radial_mean": 4.09e3, "modulus_radial_mean": 9.16e4,
}
DERIVED_FROM = {"re_max": "q_max_ul_s", "re_mean": "q_mean_ul_s"}  # Re = 2 rho Q / (pi r mu)


def basis(key: str, calibration_targets) -> str:
    """``calibrated``, ``predicted``, or ``undeclared`` where the waveform says nothing of its fit."""
    if calibration_targets is None:
        return "undeclared"
    return "calibrated" if DERIVED_FROM.get(key, key) in calibration_targets else "predicted"


def comparison(summary: dict, calibration_targets) -> dict:
    """Per key of PAPER_VALUES: zfwarp's value (None where the run has none), the paper's, the
    relative difference and the basis."""
    rows = {}
    for key, paper in PAPER_VALUES.items():
        value = summary.get(key)
        rows[key] = {"zfwarp": value, "paper": paper,
                     "relative_difference": None if value is None else value / paper - 1.0,
                     "basis": basis(key, calibration_targets)}
    return rows


def comparison_table(rows: dict) -> str:
    """The rows of ``comparison`` as text, one line a metric."""
    lines = [f"{'quantity':<22} {'zfwarp':>12} {'paper':>12} {'difference':>11}  basis"]
    for key, row in rows.items():
        value, paper = row["zfwarp"], row["paper"]
        if value is None:
            lines.append(f"{key:<22} {'-':>12} {paper:>12.4g} {'':>11}  {row['basis']}")
        else:
            lines.append(f"{key:<22} {value:>12.4g} {paper:>12.4g} {row['relative_difference']:>+10.1%}  "
                         f"{row['basis']}")
    return "\n".join(lines)
