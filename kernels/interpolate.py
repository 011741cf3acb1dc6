"""Interpolation: U_l = sum_x u(x) delta_h(x - X_l) h^3, with the weights of spreading (its adjoint).

``interpolate`` evaluates the delta function; ``interpolate_sorted`` reads the weights that the
step's sort of the same points stored (``binning.sorted_weights``), ``interpolate_weighted`` (the
CPU's) those of ``delta.point_weights``: the same sums in the same order (of IB_4's weights to their
rounding: ``delta.ib4_weights``). Faces outside the grid are skipped.
"""

from typing import Any

import warp as wp

from .overloads import declare_point_overloads
from .binning import window_corner
from .delta import PointGrid, component, pick, point_stencil_in, stencil_inside, stored_weights, support_of


@wp.func
def row_sum(total: Any, row: wp.array(dtype=Any), k0: int, w: Any, wz: Any):
    """total + row[k0 + m] w wz[m] for m = 0 .. 5 in turn, over the slots with a nonzero weight whose
    face is in the row (one row of faces along z: one index product an access, not three)."""
    for m in range(6):
        k = k0 + m
        if wz[m] != type(w)(0.0) and k >= 0 and k < row.shape[0]:
            total = total + row[k] * (w * wz[m])
    return total



@wp.func
def window_sum(weights: wp.array3d(dtype=Any), a: int, q: int, key: int, bins: wp.vec3i, f: wp.array3d(dtype=Any)):
    """sum_x f(x) delta_h(x - X_q) h^3 from the point's stored weights: the sum of ``interpolate``,
    in its order, without kernel evaluations."""
    total = f.dtype(0.0)
    if key < bins[0] * bins[1] * bins[2]:  # else the discard bin: no face in reach
        # the window's first face along each axis; the x and y loops run over its faces in the grid
        # (bounds known at run time, so that the compiler does not unroll 216 loads into registers),
        # the z loop over the 6 slots (unrolled: the z weights stay in registers) along one row
        corner = window_corner(key, bins)
        wz = wp.vector(length=6, dtype=f.dtype)
        for m in range(6):
            wz[m] = f.dtype(weights[a, 12 + m, q])
        for i in range(wp.max(corner[0], 0), wp.min(corner[0] + 6, f.shape[0])):
            wx = f.dtype(weights[a, i - corner[0], q])
            if wx != f.dtype(0.0):
                for j in range(wp.max(corner[1], 0), wp.min(corner[1] + 6, f.shape[1])):
                    wxy = wx * f.dtype(weights[a, 6 + j - corner[1], q])
                    if wxy != f.dtype(0.0):
                        total = row_sum(total, f[i, j], corner[2], wxy, wz)
    return total


@wp.kernel
def interpolate_sorted(
    weights: wp.array3d(dtype=Any),
    keys: wp.array(dtype=wp.int32),
    order: wp.array(dtype=wp.int32),
    grid: PointGrid,
    u: wp.array3d(dtype=Any),
    v: wp.array3d(dtype=Any),
    w: wp.array3d(dtype=Any),
    out: wp.array(dtype=Any),
):
    """``interpolate`` with the weights of ``sorted_weights`` (the points' sort of the step's
    spreading): the same sums in the same order, no kernel evaluations; one thread per (a, q)."""
    a, q = wp.tid()
    out[order[q]][a] = window_sum(weights, a, q, keys[q], grid.bins, component(a, u, v, w))


@wp.kernel
def interpolate(
    points: wp.array(dtype=Any),
    grid: PointGrid,
    u: wp.array3d(dtype=Any),
    v: wp.array3d(dtype=Any),
    w: wp.array3d(dtype=Any),
    out: wp.array(dtype=Any),
):
    """U_l = sum_x u(x) delta_h(x - X_l) h^3, the same weights as ``spread``; one thread per (axis, point),
    so that a warp's threads read the same component around consecutive points (rows they share).
    The weights' products in the field's precision (float64 in float64 runs, as the weights)."""
    a, p = wp.tid()
    q = component(a, u, v, w)
    total = q.dtype(0.0)
    start, wx, wy, wz = point_stencil_in(points[p], a, grid, total)
    width = support_of(grid.kernel)
    wz_row = wp.vector(length=6, dtype=q.dtype)  # slot 5 stays 0: the stencil is 4 or 5 faces
    for m in range(5):
        wz_row[m] = wz[m]
    for di in range(width):
        i = start[0] + di
        if i < 0 or i >= q.shape[0]:
            continue
        for dj in range(width):
            j = start[1] + dj
            if j < 0 or j >= q.shape[1]:
                continue
            total = row_sum(total, q[i, j], start[2], pick(wx, di) * pick(wy, dj), wz_row)
    out[p][a] = total


@wp.func
def stencil_sum(q: wp.array3d(dtype=Any), start: wp.vec3i, wx: Any, wy: Any, wz: Any, width: int):
    """``interpolate``'s sum for one component from its stencil, over the faces in the grid (the
    stencil's ranges clipped once), each row of faces along z a 1-D view."""
    total = q.dtype(0.0)
    k_lo = -start[2]
    k_hi = q.shape[2] - start[2]
    for di in range(wp.max(0, -start[0]), wp.min(width, q.shape[0] - start[0])):
        for dj in range(wp.max(0, -start[1]), wp.min(width, q.shape[1] - start[1])):
            w = wx[di] * wy[dj]
            row = q[start[0] + di, start[1] + dj]
            for m in range(5):  # unrolled: the z weights by constant index
                if m < width and m >= k_lo and m < k_hi:
                    total = total + row[start[2] + m] * (w * wz[m])
    return total


@wp.kernel
def interpolate_weighted(
    starts: wp.array2d(dtype=wp.vec3i),
    weights: wp.array3d(dtype=Any),
    grid: PointGrid,
    u: wp.array3d(dtype=Any),
    v: wp.array3d(dtype=Any),
    w: wp.array3d(dtype=Any),
    out: wp.array(dtype=Any),
):
    """``interpolate`` from the stencils of ``delta.point_weights`` (CPU): one thread a point, whose
    three sums run in step where every stencil is inside the grid (three independent chains of
    additions instead of one, each in ``interpolate``'s order). The faces of a zero weight are
    added too (``interpolate`` skips them): a sum that starts at +0 is left the same by a +-0 term."""
    p = wp.tid()
    width = support_of(grid.kernel)
    su, sv, sw = starts[p, 0], starts[p, 1], starts[p, 2]
    wxu, wyu, wzu = stored_weights(weights, p, 0), stored_weights(weights, p, 1), stored_weights(weights, p, 2)
    wxv, wyv, wzv = stored_weights(weights, p, 3), stored_weights(weights, p, 4), stored_weights(weights, p, 5)
    wxw, wyw, wzw = stored_weights(weights, p, 6), stored_weights(weights, p, 7), stored_weights(weights, p, 8)
    if stencil_inside(u, su, width) and stencil_inside(v, sv, width) and stencil_inside(w, sw, width):
        tu, tv, tw = u.dtype(0.0), u.dtype(0.0), u.dtype(0.0)
        for di in range(width):
            for dj in range(width):
                cu, cv, cw = wxu[di] * wyu[dj], wxv[di] * wyv[dj], wxw[di] * wyw[dj]
                for m in range(5):  # unrolled: the z weights by constant index
                    if m < width:
                        tu = tu + u[su[0] + di, su[1] + dj, su[2] + m] * (cu * wzu[m])
                        tv = tv + v[sv[0] + di, sv[1] + dj, sv[2] + m] * (cv * wzv[m])
                        tw = tw + w[sw[0] + di, sw[1] + dj, sw[2] + m] * (cw * wzw[m])
        out[p] = type(out[p])(tu, tv, tw)
    else:
        out[p] = type(out[p])(stencil_sum(u, su, wxu, wyu, wzu, width), stencil_sum(v, sv, wxv, wyv, wzv, width),
                              stencil_sum(w, sw, wxw, wyw, wzw, width))


declare_point_overloads(interpolate, "points", "out")
declare_point_overloads(interpolate_sorted, "out")
declare_point_overloads(interpolate_weighted, "out")
