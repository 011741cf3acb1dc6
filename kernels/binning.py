"""The points sorted into the cells that hold them, for the sorted spreadings and interpolation.

The points are binned into cells -BIN_PAD .. n + BIN_PAD - 1 along each axis (every cell whose points
reach a face of the grid) and sorted by bin, the bin's linear index running fastest along z. A point
in cell c reaches, along each axis, only faces c - 2 .. c + 3 (every delta function here, both
staggerings), so its weights are stored in that window of 6 faces, zeros outside its stencil: the
window slot of a face is then its offset from the cell.
"""

from typing import Any

import warp as wp

from .overloads import declare_point_overloads
from .delta import PointGrid, d, point_stencil, weights5

BIN_PAD = wp.constant(3)
window6 = wp.types.vector(length=6, dtype=wp.float64)


@wp.func
def window_corner(key: int, bins: wp.vec3i):
    """The first face along each axis of the window (faces c - 2 .. c + 3) of the cell with bin key
    ``key`` (``point_bin``)."""
    return wp.vec3i(key / (bins[2] * bins[1]) - BIN_PAD - 2, (key / bins[2]) % bins[1] - BIN_PAD - 2,
                    key % bins[2] - BIN_PAD - 2)



@wp.func
def cell_of(x: Any, axis: int, grid: PointGrid):
    """Index of the cell holding x along axis, in float64: the expression of ``face_position``."""
    return wp.floor((d(x[axis]) - grid.origin[axis]) * grid.inv_h)


@wp.func
def point_bin(x: Any, grid: PointGrid):
    """Linear bin index of the cell holding x, or bins[0] bins[1] bins[2] (the discard bin) for a point
    whose support misses the grid (also a non-finite one)."""
    bins = grid.bins
    key = int(0)
    inside = int(1)
    for axis in range(3):
        c = cell_of(x, axis, grid)
        if c >= d(float(-BIN_PAD)) and c < d(float(bins[axis] - BIN_PAD)):
            key = key * bins[axis] + int(c) + BIN_PAD
        else:
            inside = 0
    if inside == 0:
        key = bins[0] * bins[1] * bins[2]
    return key


@wp.kernel
def bin_points(
    points: wp.array(dtype=Any),
    grid: PointGrid,
    keys: wp.array(dtype=wp.int32),
    order: wp.array(dtype=wp.int32),
    counts: wp.array(dtype=wp.int32),
):
    """The sort's (bin, point) pairs and the number of points in each bin; one thread per point."""
    p = wp.tid()
    key = point_bin(points[p], grid)
    keys[p] = key
    order[p] = p
    wp.atomic_add(counts, key, 1)


@wp.func
def in_window(w: weights5, first: int):
    """The stencil's weights w placed in the window of faces c - 2 .. c + 3 of the point's cell c, the
    stencil starting at window slot ``first`` (0 or 1); static indices only.

    first is -1 or 2 only where the stencil's start and the cell were rounded apart: a point within an
    ulp of a cell boundary, when the compiler fuses (x - origin) / h - 1/2 into one rounding (an FMA)
    for the stencil but not for the bin. Then the weight that falls outside the window is that of a
    face at the edge of the support (|r| = 2.5 or 2 less an ulp), zero to rounding, and is dropped."""
    out = window6()
    if first == 0:
        for n in range(5):
            out[n] = w[n]
    elif first == 1:
        for n in range(5):
            out[n + 1] = w[n]
    elif first < 0:
        for n in range(4):
            out[n] = w[n + 1]
    else:
        for n in range(4):
            out[n + 2] = w[n]
    return out


@wp.kernel
def sorted_weights(
    points: wp.array(dtype=Any),
    order: wp.array(dtype=wp.int32),
    grid: PointGrid,
    weights: wp.array3d(dtype=Any),
):
    """For the q-th point in cell order and axis a, in the windows of its cell: the x, y and z
    weights of ``point_stencil`` (those of ``spread`` and ``interpolate``) at weights[a, slot, q];
    one thread per (a, q), so that a warp's stores are contiguous. (A discarded point's are never read.)"""
    a, q = wp.tid()
    x = points[order[q]]
    start, wx, wy, wz = point_stencil(x, a, grid)
    ox = in_window(wx, start[0] - (int(cell_of(x, 0, grid)) - 2))
    oy = in_window(wy, start[1] - (int(cell_of(x, 1, grid)) - 2))
    oz = in_window(wz, start[2] - (int(cell_of(x, 2, grid)) - 2))
    for n in range(6):
        weights[a, n, q] = type(weights[a, n, q])(ox[n])
        weights[a, 6 + n, q] = type(weights[a, n, q])(oy[n])
        weights[a, 12 + n, q] = type(weights[a, n, q])(oz[n])


@wp.kernel
def sorted_values(forces: wp.array(dtype=Any), order: wp.array(dtype=wp.int32), grid: PointGrid,
                  values: wp.array2d(dtype=Any)):
    """values[a, q] = F_a / h^3 of the q-th point in cell order; one thread per (a, q)."""
    a, q = wp.tid()
    inv_h3 = grid.inv_h * grid.inv_h * grid.inv_h
    values[a, q] = type(values[a, q])(d(forces[order[q]][a]) * inv_h3)



declare_point_overloads(bin_points, "points")
declare_point_overloads(sorted_weights, "points")
declare_point_overloads(sorted_values, "forces")
