"""The paper's values to compare a run with."""

from __future__ import annotations

# The paper's FSI results (second cycle, fine scene: the paper's results section and its table). Mechanics: diastole, layer 1.
PAPER_VALUES = {
    "stroke_volume_nl": 266.0, "q_max_ul_s": 5.25, "q_mean_ul_s": 2.85, "re_max": 2.30, "re_mean": 1.25,
    "p_ao_min_mmhg": 0.52, "p_ao_max_mmhg": 2.14, "p_ao_mean_mmhg": 1.10,
    "gradient_peak_mmhg": 0.62, "gradient_mean_mmhg": 0.34,
    "stretch_circ_mean": 1.12, "stress_circ_mean": 2.36e4, "modulus_circ_mean": 1.36e6,
    "stretch_radial_mean": 1.44, "stress_radial_mean": 4.09e3, "modulus_radial_mean": 9.16e4,
}


def comparison_table(summary: dict) -> str:
    """zfwarp's value, the paper's and the relative difference, one line per key of PAPER_VALUES."""
    lines = [f"{'quantity':<22} {'zfwarp':>12} {'paper':>12} {'difference':>11}"]
    for key, paper in PAPER_VALUES.items():
        value = summary.get(key)
        if value is None:
            lines.append(f"{key:<22} {'-':>12} {paper:>12.4g} {'':>11}")
        else:
            lines.append(f"{key:<22} {value:>12.4g} {paper:>12.4g} {value / paper - 1.0:>+10.1%}")
    return "\n".join(lines)
