"""Unit conversions at the edges (configs, reports). Everything inside zfwarp is CGS."""

DYN_CM2_PER_MMHG = 1333.22
CM_PER_UM = 1.0e-4
ML_PER_NL = 1.0e-6
ML_PER_UL = 1.0e-3


def mmhg_to_dyn_cm2(p_mmhg: float) -> float:
    return p_mmhg * DYN_CM2_PER_MMHG


def dyn_cm2_to_mmhg(p_dyn_cm2: float) -> float:
    return p_dyn_cm2 / DYN_CM2_PER_MMHG
