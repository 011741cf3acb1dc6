"""Explicit float32 and float64 overloads for generic kernels.

Declaring both at import puts them in the module from the start, so a module is built once for
both precisions (Warp would otherwise rebuild it when a launch first asks for a new overload).
"""

from typing import Any

import warp as wp

REAL_TYPES = (wp.float32, wp.float64)


def _concrete(annotation, scalar):
    if annotation is Any:
        return scalar
    if wp.types.is_array(annotation) and annotation.dtype is Any:
        return type(annotation)(dtype=scalar, ndim=annotation.ndim)
    return annotation


def declare_real_overloads(*kernels) -> None:
    """Declare each kernel's float32 and float64 overload (every ``Any`` becomes that scalar)."""
    for kernel in kernels:
        for scalar in REAL_TYPES:
            wp.overload(kernel, [_concrete(arg.type, scalar) for arg in kernel.adj.args])
