"""Boundary models on the host: the inlet's ventricular pressure and the outlet's RCR Windkessel."""

from zfwarp.boundary.rcr import RCROutlet, RCRParameters, derive_rcr_parameters, format_comparison, paper_comparison
from zfwarp.boundary.waveform import FourierWaveform, load_waveform, read_coefficient_file, write_coefficient_file

__all__ = ["RCROutlet", "RCRParameters", "derive_rcr_parameters", "format_comparison", "paper_comparison",
           "FourierWaveform", "load_waveform", "read_coefficient_file", "write_coefficient_file"]
