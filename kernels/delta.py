"""Regularized delta functions, and the grid as the points see it (``PointGrid``).

phi(r), r in units of h; the 3-D delta is phi(rx) phi(ry) phi(rz) / h^3:
- IB_4 (Peskin's 4-point), support 4 points.
- IB_5 (Bao, Kaiser, Kaye, Peskin: the C^3 5-point kernel with K = (38 - sqrt 69)/60, as the
  paper's IBAMR runs use it), support 5 points.
- the cubic B-spline, support 4 points.

The weights are computed in float64 whatever the arrays' precision. Spreading (``spread.py``) and
interpolation (``interpolate.py``) use the same weights, so the two are adjoint.
"""

from typing import Any

import warp as wp

from .overloads import declare_point_overloads

IB_4 = 0
IB_5 = 1
BSPLINE_3 = 2
KERNEL_NAMES = {"IB_4": IB_4, "IB_5": IB_5, "BSPLINE_3": BSPLINE_3}
SUPPORT = {IB_4: 4, IB_5: 5, BSPLINE_3: 4}

d = wp.float64


@wp.struct
class PointGrid:
    """The MAC grid as the transfer kernels see it, filled once by the host (zfwarp/coupling)."""

    origin: wp.vec3d                      # cm: the corner of cell (0, 0, 0)
    inv_h: wp.float64                     # 1 / h, 1/cm
    kernel: int                           # IB_4, IB_5 or BSPLINE_3
    bins: wp.vec3i                        # cells + 2 binning.BIN_PAD along each axis (the sorted transfers)


@wp.func
def ib5_core(r: wp.float64, k: wp.float64):
    """The central piece of IB_5, phi(r) for |r| < 1/2; the outer pieces are built from it."""
    r2 = r * r
    disc = (d(3123.0) - d(6840.0) * k + d(3600.0) * k * k - d(12440.0) * r2 + d(25680.0) * k * r2
            - d(12600.0) * k * k * r2 + d(8080.0) * r2 * r2 - d(8400.0) * k * r2 * r2 - d(1400.0) * r2 * r2 * r2)
    return (d(136.0) - d(40.0) * k - d(40.0) * r2 + wp.sqrt(d(2.0)) * wp.sqrt(wp.max(disc, d(0.0)))) / d(280.0)


@wp.func
def phi(r_in: wp.float64, kernel: int):
    """The 1-D kernel at distance r (in cells)."""
    r = wp.abs(r_in)
    if kernel == IB_4:
        if r < d(1.0):
            return (d(3.0) - d(2.0) * r + wp.sqrt(d(1.0) + d(4.0) * r - d(4.0) * r * r)) / d(8.0)
        if r < d(2.0):
            return (d(5.0) - d(2.0) * r - wp.sqrt(wp.max(d(-7.0) + d(12.0) * r - d(4.0) * r * r, d(0.0)))) / d(8.0)
        return d(0.0)
    if kernel == IB_5:
        k = (d(38.0) - wp.sqrt(d(69.0))) / d(60.0)
        if r < d(0.5):
            return ib5_core(r, k)
        if r < d(1.5):
            s = r - d(1.0)
            return (d(4.0) - d(4.0) * ib5_core(s, k) - k - d(4.0) * s + d(3.0) * k * s - s * s + s * s * s) / d(6.0)
        if r < d(2.5):
            s = r - d(2.0)
            return (d(-2.0) + d(2.0) * ib5_core(s, k) + d(2.0) * k + s - d(3.0) * k * s + d(2.0) * s * s
                    - s * s * s) / d(12.0)
        return d(0.0)
    if r < d(1.0):
        return d(2.0) / d(3.0) - r * r + d(0.5) * r * r * r
    if r < d(2.0):
        return (d(2.0) - r) * (d(2.0) - r) * (d(2.0) - r) / d(6.0)
    return d(0.0)


@wp.func
def support_of(kernel: int):
    if kernel == IB_5:
        return 5
    return 4


@wp.func
def stencil_start(s: wp.float64, width: int):
    """First grid index of the ``width`` points nearest to the (fractional) index s."""
    return int(wp.floor(s - d(0.5) * d(float(width)))) + 1


@wp.kernel
def phi_table(r: wp.array(dtype=wp.float64), kernel: int, out: wp.array(dtype=wp.float64)):
    """phi at each r: lets the tests check the device's kernel against the formulas."""
    i = wp.tid()
    out[i] = phi(r[i], kernel)


weights5 = wp.types.vector(length=5, dtype=wp.float64)


@wp.func
def axis_weights(s: wp.float64, start: int, width: int, kernel: int):
    """The 1-D weights phi(s - i) for i = start .. start + width - 1 (unused entries 0).

    IB_5's five weights share one central piece: with r = s - (start + 2) in [-1/2, 1/2), the outer
    pieces of ``phi`` at r + 1, r - 1, r + 2, r - 2 are polynomials in r plus a multiple of
    ib5_core(r) (the construction of the kernel), so one square root serves the stencil instead of
    five (the GPU's float64 square roots and divisions were most of a weight evaluation's cost)."""
    w = weights5()
    if kernel == IB_5:
        k = (d(38.0) - wp.sqrt(d(69.0))) / d(60.0)
        r = s - d(float(start + 2))
        core = ib5_core(r, k)
        r2 = r * r
        r3 = r2 * r
        near = d(4.0) - d(4.0) * core - k - r2
        near_odd = (d(3.0) * k - d(4.0)) * r + r3
        far = d(-2.0) + d(2.0) * core + d(2.0) * k + d(2.0) * r2
        far_odd = (d(1.0) - d(3.0) * k) * r - r3
        w[0] = (far + far_odd) / d(12.0)
        w[1] = (near + near_odd) / d(6.0)
        w[2] = core
        w[3] = (near - near_odd) / d(6.0)
        w[4] = (far - far_odd) / d(12.0)
        return w
    for m in range(width):
        w[m] = phi(s - d(float(start + m)), kernel)
    return w


@wp.func
def face_position(x: Any, a: int, grid: PointGrid):
    """Fractional face index along each axis of point x for the a-faces (faces sit at integer
    positions along a, at half-integers along the other two axes)."""
    s = wp.vec3d(d(0.0), d(0.0), d(0.0))
    for axis in range(3):
        s[axis] = (d(x[axis]) - grid.origin[axis]) * grid.inv_h
        if axis != a:
            s[axis] = s[axis] - d(0.5)
    return s


@wp.func
def point_stencil(x: Any, a: int, grid: PointGrid):
    """The a-faces around point x: the first index along each axis and the 1-D weights."""
    s = face_position(x, a, grid)
    kernel = grid.kernel
    width = support_of(kernel)
    start = wp.vec3i(stencil_start(s[0], width), stencil_start(s[1], width), stencil_start(s[2], width))
    return (start, axis_weights(s[0], start[0], width, kernel), axis_weights(s[1], start[1], width, kernel),
            axis_weights(s[2], start[2], width, kernel))


@wp.func
def in_precision(w: weights5, real: Any):
    """The weights rounded to the field's precision (``real``: a value of that type), as the sorted
    kernels store them; their products are then taken in that precision."""
    out = wp.vector(length=5, dtype=type(real))
    for m in range(5):
        out[m] = type(real)(w[m])
    return out


@wp.func
def point_stencil_in(x: Any, a: int, grid: PointGrid, real: Any):
    """``point_stencil`` with the weights rounded to the field's precision (``real``: a value of that
    type): the stencil's first face and its x, y, z weights, whose products the caller then takes in
    that precision (fewer registers a thread on the GPU than float64 weights: docs/performance.md)."""
    start, wx, wy, wz = point_stencil(x, a, grid)
    return start, in_precision(wx, real), in_precision(wy, real), in_precision(wz, real)


@wp.func
def ib4_weights(s: wp.float64, start: int):
    """IB_4's four weights phi(s - i), i = start .. start + 3, from one square root: with r = s - (start + 1)
    in [0, 1) the distances are 1 + r, r, 1 - r, 2 - r, and the root of phi's piece at each of them is
    sqrt(1 + 4 r - 4 r^2), so the stencil needs one root instead of four (the roots were nearly all of
    the CPU's weight evaluation). Equal to ``axis_weights`` to the rounding of the root's argument."""
    r = s - d(float(start + 1))
    q = wp.sqrt(d(1.0) + d(4.0) * r - d(4.0) * r * r)
    w = weights5()
    w[0] = (d(3.0) - d(2.0) * r - q) / d(8.0)
    w[1] = (d(3.0) - d(2.0) * r + q) / d(8.0)
    w[2] = (d(1.0) + d(2.0) * r + q) / d(8.0)
    w[3] = (d(1.0) + d(2.0) * r - q) / d(8.0)
    return w


@wp.func
def axis_stencil(x: Any, axis: int, half: int, grid: PointGrid, width: int, real: Any):
    """Along one axis, the first face and the rounded weights of ``point_stencil_in`` for the faces
    at integer positions (``half`` 0: the faces normal to the axis) or at half-integers (1); IB_4's
    from ``ib4_weights``."""
    s = (d(x[axis]) - grid.origin[axis]) * grid.inv_h
    if half != 0:
        s = s - d(0.5)
    start = stencil_start(s, width)
    if grid.kernel == IB_4:
        return start, in_precision(ib4_weights(s, start), real)
    return start, in_precision(axis_weights(s, start, width, grid.kernel), real)


@wp.kernel
def point_weights(points: wp.array(dtype=Any), grid: PointGrid, starts: wp.array2d(dtype=wp.vec3i),
                  weights: wp.array3d(dtype=Any)):
    """Each point's stencils for the CPU's transfers (``spread_weighted``, ``interpolate_weighted``):
    starts[p, a] and weights[p, 3 a + axis, :] are the first face and the weights of
    ``point_stencil_in(points[p], a, ...)`` (IB_4's to the rounding of ``ib4_weights``); one thread a point, which evaluates
    each axis's two staggerings once (6 weight sets a point instead of 9)."""
    p = wp.tid()
    x = points[p]
    real = weights.dtype(0.0)
    width = support_of(grid.kernel)
    normal_start = wp.vec3i(0, 0, 0)
    across_start = wp.vec3i(0, 0, 0)
    for axis in range(3):
        first, normal = axis_stencil(x, axis, 0, grid, width, real)
        normal_start[axis] = first
        first, across = axis_stencil(x, axis, 1, grid, width, real)
        across_start[axis] = first
        for a in range(3):
            w = across
            if a == axis:
                w = normal
            for m in range(5):
                weights[p, 3 * a + axis, m] = w[m]
    for a in range(3):
        starts[p, a] = wp.vec3i(wp.where(a == 0, normal_start[0], across_start[0]),
                                wp.where(a == 1, normal_start[1], across_start[1]),
                                wp.where(a == 2, normal_start[2], across_start[2]))


@wp.func
def stored_weights(weights: wp.array3d(dtype=Any), p: int, row: int):
    """The 5 weights of one row of ``point_weights``'s output."""
    return wp.vector(weights[p, row, 0], weights[p, row, 1], weights[p, row, 2], weights[p, row, 3],
                     weights[p, row, 4])


@wp.func
def stencil_inside(q: wp.array3d(dtype=Any), start: wp.vec3i, width: int):
    """True when every face of the stencil from ``start`` lies in the face array ``q``."""
    return (wp.min(wp.min(start[0], start[1]), start[2]) >= 0 and start[0] + width <= q.shape[0]
            and start[1] + width <= q.shape[1] and start[2] + width <= q.shape[2])


@wp.func
def pick(w: Any, n: int):
    """w[n] of a 5-vector for a run-time n without indexing the vector (which the GPU keeps in local
    memory)."""
    return wp.where(n == 0, w[0], wp.where(n == 1, w[1], wp.where(n == 2, w[2], wp.where(n == 3, w[3], w[4]))))


@wp.func
def component(a: int, u: wp.array3d(dtype=Any), v: wp.array3d(dtype=Any), w: wp.array3d(dtype=Any)):
    """The face array of component a."""
    if a == 1:
        return v
    if a == 2:
        return w
    return u


declare_point_overloads(point_weights, "points")
