"""Small element-wise kernels on flat arrays, generic over float32 / float64."""

from typing import Any

import warp as wp

from ._overloads import declare_real_overloads


@wp.kernel
def add_scalar(x: wp.array(dtype=Any), s: Any):
    x[wp.tid()] += s


@wp.kernel
def extrapolate(x: wp.array(dtype=Any), previous: wp.array(dtype=Any)):
    """x <- 2 x - previous and previous <- x: the linear extrapolation of a sequence in time."""
    i = wp.tid()
    now = x[i]
    x[i] = type(now)(2.0) * now - previous[i]
    previous[i] = now


declare_real_overloads(add_scalar, extrapolate)
