"""Stateless Warp kernels: no I/O, no configuration; they take typed arrays and scalars.

Imported as ``zfwarp.kernels`` (mapped from the top-level ``kernels/`` folder by pyproject.toml).
Importing it sets Warp's process-wide options: no adjoint code (zfwarp never differentiates,
and skipping it halves the cold compile), and info messages (module loads) kept quiet.
"""

import warp as wp

wp.config.enable_backward = False
wp.config.log_level = wp.LOG_WARNING
