"""IBAMR's structure files, as a run's output: the format, read and written, is
``zfwarp.structure.ibamr``'s (``zfwarp export-ibamr`` writes, ``zfwarp import-ibamr`` reads)."""

from zfwarp.structure.ibamr import EXPONENTIAL_SPRING, LINEAR_SPRING, read_ibamr, write_ibamr  # noqa: F401
