"""Measuring zfwarp's speed: the timings behind ``zfwarp bench``."""
