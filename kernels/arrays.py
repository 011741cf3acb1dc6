"""Small element-wise kernels on flat arrays and the stability reductions, generic over float32 / float64."""

from typing import Any

import warp as wp

from .overloads import declare_real_overloads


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


@wp.kernel
def copy_row(src: wp.array2d(dtype=Any), row: int, dest: wp.array(dtype=Any)):
    """dest <- src[row]; one thread an entry."""
    i = wp.tid()
    dest[i] = src[row, i]


_LARGEST = wp.constant(wp.float64(1.7976931348623157e308))


@wp.func
def _finite(a: wp.float64):
    """|a| <= the largest float64 is false exactly for NaN and +-inf (IEEE comparisons: Warp builds
    without fast math). On the CPU wp.isfinite is a call a value: 2x the time of max_abs_3d, 4x that
    of count_nonfinite (measured)."""
    return wp.abs(a) <= _LARGEST


@wp.kernel
def max_abs_3d(x: wp.array3d(dtype=Any), out: wp.array(dtype=wp.float64), slot: int):
    """out[slot] <- max(out[slot], largest finite |x|) and out[slot + 1] += the number of NaN or
    infinite entries of x (counted, not left to atomic_max, which may drop a NaN).

    One thread per (i, k) runs over j: consecutive threads read consecutive entries on CUDA (one
    atomic a thread), and on the CPU it is as fast as a thread per (i, j) column (measured). The
    caller zeroes ``out`` first. Launch with dim = (x.shape[0], x.shape[2])."""
    i, k = wp.tid()
    largest = wp.float64(0.0)
    bad = int(0)
    for j in range(x.shape[1]):
        a = wp.abs(wp.float64(x[i, j, k]))
        if _finite(a):
            largest = wp.max(largest, a)
        else:
            bad += 1
    wp.atomic_max(out, slot, largest)
    if bad > 0:
        wp.atomic_add(out, slot + 1, wp.float64(bad))


@wp.kernel
def count_nonfinite(x: wp.array(dtype=Any), out: wp.array(dtype=wp.float64), slot: int):
    """out[slot] += 1 for every entry of x (a vec3 of points) with a NaN or infinite component."""
    p = x[wp.tid()]
    if not (_finite(wp.float64(p[0])) and _finite(wp.float64(p[1])) and _finite(wp.float64(p[2]))):
        wp.atomic_add(out, slot, wp.float64(1.0))


declare_real_overloads(add_scalar, extrapolate, copy_row, max_abs_3d)
for _vec in (wp.vec3f, wp.vec3d):
    wp.overload(count_nonfinite, [wp.array(dtype=_vec), wp.array(dtype=wp.float64), int])
