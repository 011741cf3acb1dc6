"""Small element-wise kernels on flat arrays, generic over float32 / float64."""

from typing import Any

import warp as wp

from ._overloads import declare_real_overloads


@wp.kernel
def add_scalar(x: wp.array(dtype=Any), s: Any):
    x[wp.tid()] += s


declare_real_overloads(add_scalar)
