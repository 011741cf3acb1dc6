"""Warp's process-wide options, and the float32 and float64 overloads of generic kernels.

Every kernel module imports this first. Options: no adjoint code (zfwarp never differentiates, and
skipping it halves the cold compile), and info messages (module loads) kept quiet.

Declaring both overloads at import puts them in the module from the start, so a module is built
once for both precisions (Warp would otherwise rebuild it when a launch first asks for a new
overload).
"""

from typing import Any

import warp as wp

wp.config.enable_backward = False
wp.config.log_level = wp.LOG_WARNING

REAL_TYPES = (wp.float32, wp.float64)


def _is_generic_array(annotation) -> bool:
    return wp.types.is_array(annotation) and annotation.dtype is Any


def _concrete(annotation, scalar):
    if annotation is Any:
        return scalar
    if _is_generic_array(annotation):
        return type(annotation)(dtype=scalar, ndim=annotation.ndim)
    return annotation


def declare_real_overloads(*kernels) -> None:
    """Declare each kernel's float32 and float64 overload (every ``Any`` becomes that scalar)."""
    for kernel in kernels:
        for scalar in REAL_TYPES:
            wp.overload(kernel, [_concrete(arg.type, scalar) for arg in kernel.adj.args])


def declare_point_overloads(kernel, *vectors: str) -> None:
    """Declare a point kernel's float32 and float64 overload: its ``Any`` arrays named in ``vectors``
    hold 3-vectors of the precision (points, forces, velocities at points), every other ``Any`` its
    scalar. A name that is not one of the kernel's ``Any`` arrays is a TypeError."""
    generic = {arg.label for arg in kernel.adj.args if _is_generic_array(arg.type)}
    if not set(vectors) <= generic:
        raise TypeError(f"{kernel.key}: {', '.join(sorted(set(vectors) - generic))} not among its Any arrays "
                        f"({', '.join(sorted(generic))})")
    for scalar, vec in ((wp.float32, wp.vec3f), (wp.float64, wp.vec3d)):
        wp.overload(kernel, [_concrete(arg.type, vec if arg.label in vectors else scalar) for arg in kernel.adj.args])
