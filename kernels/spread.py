"""Spreading: f(x) += sum_l F_l delta_h(x - X_l) on the MAC faces, three ways with the same weights.

- ``spread``: one thread per (component, point), atomic adds (125 a point with IB_5).
- ``spread_gather``: the points sorted by cell (``binning.py``), one thread per run of faces of a
  column sums the points that reach them: no float atomics, float64 sums in a fixed order.
- ``spread_chunked``: the sorted points, a chunk's contributions summed in registers, then one
  atomic add a face.
- ``spread_weighted`` (the CPU's): ``spread``'s adds in its order, from the stencils that
  ``delta.point_weights`` stored (which the interpolation at the same positions reads too).
Faces outside the grid are skipped (the weight is dropped, as if the fluid there were at rest).
"""

from typing import Any

import warp as wp

from .overloads import declare_point_overloads, declare_real_overloads
from .binning import BIN_PAD, window6, window_corner
from .delta import PointGrid, component, d, pick, point_stencil_in, stored_weights, support_of


@wp.kernel
def spread(
    points: wp.array(dtype=Any),
    forces: wp.array(dtype=Any),
    grid: PointGrid,
    f_u: wp.array3d(dtype=Any),
    f_v: wp.array3d(dtype=Any),
    f_w: wp.array3d(dtype=Any),
):
    """f += sum_l F_l delta_h(x - X_l) on the faces of each component; one thread per (axis, point), so
    that a warp's threads add the same component of consecutive points (the faces they share)."""
    a, p = wp.tid()
    inv_h3 = type(forces[p][0])(grid.inv_h * grid.inv_h * grid.inv_h)
    value = forces[p][a] * inv_h3
    start, wx, wy, wz = point_stencil_in(points[p], a, grid, value)
    width = support_of(grid.kernel)
    f = component(a, f_u, f_v, f_w)
    for di in range(width):
        i = start[0] + di
        if i < 0 or i >= f.shape[0]:
            continue
        for dj in range(width):
            j = start[1] + dj
            if j < 0 or j >= f.shape[1]:
                continue
            wxy = pick(wx, di) * pick(wy, dj)
            row = f[i, j]
            for dk in range(5):  # unrolled: the z weights by constant index, in registers
                k = start[2] + dk
                if dk < width and k >= 0 and k < row.shape[0]:
                    wp.atomic_add(row, k, value * (wxy * wz[dk]))


# Gather spreading (the sort and its windows: ``binning.py``). One thread owns a run of faces
# (i, j, k0 .. k1 - 1) of one column; it goes up the z-cells, adds the points of each cell of the
# neighbouring columns into a sliding window of the 6 faces c - 2 .. c + 3 (fixed indices: registers
# on the GPU), and after cell c face c - 2 has all its points.


@wp.func
def reaching_cells(face: int, along_axis: bool, width: int):
    """The first and last cell whose points reach face index ``face``: a point reaches it when its
    fractional face index s lies in [face - width/2, face + width/2), and s is the point's cell
    coordinate, less 1/2 across the axis (faces sit at half-integers there)."""
    shift = d(0.5)
    if along_axis:
        shift = d(0.0)
    half = d(0.5) * d(float(width))
    return wp.vec2i(face + int(wp.floor(shift - half)), face + int(wp.ceil(shift + half)) - 1)


@wp.kernel
def spread_gather(
    weights: wp.array3d(dtype=Any),
    values: wp.array2d(dtype=Any),
    offsets: wp.array(dtype=wp.int32),
    grid: PointGrid,
    faces_per_thread: int,
    threads: wp.vec3i,
    y_first: int,
    f_u: wp.array3d(dtype=Any),
    f_v: wp.array3d(dtype=Any),
    f_w: wp.array3d(dtype=Any),
):
    """f += sum_l F_l delta_h(x - X_l) by gathering (no atomics): one thread per run of
    ``faces_per_thread`` faces (i, j, k0 ..) of one column of a-faces; float64 sums of the weights of
    ``spread`` (``sorted_weights``) times F_a / h^3 (``sorted_values``), in a fixed order.
    ``threads``: the columns along x and y and the runs a column; consecutive threads take the runs
    of one column (y_first 0: alike work) or the same run of the columns along y (1: they read
    mostly the same points)."""
    a, t = wp.tid()
    if y_first == 0:
        run = t % threads[2]
        j = (t / threads[2]) % threads[1]
        i = t / (threads[2] * threads[1])
    else:
        j = t % threads[1]
        i = (t / threads[1]) % threads[0]
        run = t / (threads[1] * threads[0])
    f = component(a, f_u, f_v, f_w)
    k0 = run * faces_per_thread
    if i >= f.shape[0] or j >= f.shape[1] or k0 >= f.shape[2]:
        return
    k1 = wp.min(k0 + faces_per_thread, f.shape[2])
    bins = grid.bins
    width = support_of(grid.kernel)
    cx = reaching_cells(i, a == 0, width)
    cy = reaching_cells(j, a == 1, width)
    ny = cy[1] - cy[0] + 1
    # the neighbouring columns with points in the cells k0 - 3 .. k1 + 1 (at most 6 x 5: bits of an int)
    occupied = int(0)
    for x in range(cx[0], cx[1] + 1):
        for y in range(cy[0], cy[1] + 1):
            column = ((x + BIN_PAD) * bins[1] + y + BIN_PAD) * bins[2] + BIN_PAD
            if offsets[column + k0 - 3] != offsets[column + k1 + 2]:
                occupied = occupied | (1 << ((x - cx[0]) * ny + y - cy[0]))
    if occupied == 0:
        return
    window = window6()
    for c in range(k0 - 3, k1 + 2):
        for x in range(cx[0], cx[1] + 1):
            slot_x = i - x + 2
            for y in range(cy[0], cy[1] + 1):
                if (occupied & (1 << ((x - cx[0]) * ny + y - cy[0]))) == 0:
                    continue
                cell = ((x + BIN_PAD) * bins[1] + y + BIN_PAD) * bins[2] + BIN_PAD + c
                slot_y = 6 + j - y + 2
                for q in range(offsets[cell], offsets[cell + 1]):
                    wxy = d(weights[a, slot_x, q]) * d(weights[a, slot_y, q]) * d(values[a, q])
                    for n in range(6):
                        window[n] = window[n] + wxy * d(weights[a, 12 + n, q])
        if c - 2 >= k0:
            f[i, j, c - 2] = f[i, j, c - 2] + type(f[i, j, c - 2])(window[0])
        for n in range(5):
            window[n] = window[n + 1]
        window[5] = d(0.0)


# Chunked spreading: atomic adds, but one a face of a thread's window instead of one a contribution.
# The points are sorted by cell as for the gather (z fastest), and one thread takes CHUNK consecutive
# sorted points, one component and one x face of their 6-face x window. It sums their contributions
# in registers over the 6 y by 6 z faces of one cell's window (a point in cell c reaches faces
# c - 2 .. c + 3), the window sliding up the column with the points: at each step up a cell its
# lowest z row is complete (no later point reaches it) and goes to the grid, one atomic a nonzero
# face. A point in another column, or 6 or more cells higher, adds the whole window and starts a
# new one. Sorted along z, a chunk of the tube's wall (a column of cells with ~4 points each) adds
# each face it reaches about once.
CHUNK = wp.constant(32)


@wp.func
def add_rows(acc: Any, f: wp.array3d(dtype=Any), anchor: int, di: int, bins: wp.vec3i, rows: int):
    """f += the first ``rows`` z rows of the window ``acc`` (faces c - 2 .. c + 3 of the cell c with key
    ``anchor``), at the x face ``di`` of the window."""
    corner = window_corner(anchor, bins)
    i = corner[0] + di
    if i < 0 or i >= f.shape[0]:
        return
    for dj in range(6):
        j = corner[1] + dj
        if j >= 0 and j < f.shape[1]:
            row = f[i, j]
            for m in range(6):
                k = corner[2] + m
                if m < rows and acc[dj, m] != f.dtype(0.0) and k >= 0 and k < row.shape[0]:
                    wp.atomic_add(row, k, acc[dj, m])


@wp.kernel
def spread_chunked(
    weights: wp.array3d(dtype=Any),
    values: wp.array2d(dtype=Any),
    keys: wp.array(dtype=wp.int32),
    count: int,
    grid: PointGrid,
    f_u: wp.array3d(dtype=Any),
    f_v: wp.array3d(dtype=Any),
    f_w: wp.array3d(dtype=Any),
):
    """f += sum_l F_l delta_h(x - X_l) with the weights of ``sorted_weights`` (those of ``spread``)
    times F_a / h^3 (``sorted_values``) for the points in cell order (``keys``: their sorted bins);
    one thread per (chunk of CHUNK points, axis a, x face di of the points' window)."""
    chunk, a, di = wp.tid()
    f = component(a, f_u, f_v, f_w)
    bins = grid.bins
    discard = bins[0] * bins[1] * bins[2]
    acc = wp.matrix(shape=(6, 6), dtype=f.dtype)
    wz = wp.vector(length=6, dtype=f.dtype)
    anchor = int(-1)
    for q in range(chunk * CHUNK, wp.min(chunk * CHUNK + CHUNK, count)):
        key = keys[q]
        if key == discard:
            break  # the discard bin sorts last
        if anchor >= 0 and (key / bins[2] != anchor / bins[2] or key - anchor >= 6):
            add_rows(acc, f, anchor, di, bins, 6)
            acc = wp.matrix(shape=(6, 6), dtype=f.dtype)
            anchor = -1
        if anchor < 0:
            anchor = key
        while anchor < key:  # up a cell: the lowest row is complete
            add_rows(acc, f, anchor, di, bins, 1)
            for dj in range(6):
                for m in range(5):
                    acc[dj, m] = acc[dj, m + 1]
                acc[dj, 5] = f.dtype(0.0)
            anchor += 1
        wx = f.dtype(weights[a, di, q]) * f.dtype(values[a, q])
        if wx != f.dtype(0.0):
            for m in range(6):
                wz[m] = f.dtype(weights[a, 12 + m, q])
            for dj in range(6):
                wxy = wx * f.dtype(weights[a, 6 + dj, q])
                for m in range(6):
                    acc[dj, m] = acc[dj, m] + wxy * wz[m]
    if anchor >= 0:
        add_rows(acc, f, anchor, di, bins, 6)


@wp.func
def spread_stencil(f: wp.array3d(dtype=Any), start: wp.vec3i, wx: Any, wy: Any, wz: Any, width: int, value: Any):
    """``spread``'s adds for one component from its stencil, to the faces in the grid (the stencil's
    ranges clipped once), each row of faces along z a 1-D view (one index product an access)."""
    k_lo = -start[2]
    k_hi = f.shape[2] - start[2]
    for di in range(wp.max(0, -start[0]), wp.min(width, f.shape[0] - start[0])):
        for dj in range(wp.max(0, -start[1]), wp.min(width, f.shape[1] - start[1])):
            wxy = wx[di] * wy[dj]
            row = f[start[0] + di, start[1] + dj]
            for m in range(5):  # unrolled: the z weights by constant index
                if m < width and m >= k_lo and m < k_hi:
                    k = start[2] + m
                    row[k] = row[k] + value * (wxy * wz[m])


@wp.kernel
def spread_weighted(
    starts: wp.array2d(dtype=wp.vec3i),
    weights: wp.array3d(dtype=Any),
    forces: wp.array(dtype=Any),
    grid: PointGrid,
    f_u: wp.array3d(dtype=Any),
    f_v: wp.array3d(dtype=Any),
    f_w: wp.array3d(dtype=Any),
):
    """``spread`` from the stencils of ``delta.point_weights``, on the CPU only (its adds are plain
    read-modify-writes: one thread at a time). One thread a point; every face array receives its
    adds in ``spread``'s order (the points in turn), so the sums are the same bits of the same weights
    (IB_4's stored weights equal ``spread``'s to their rounding: ``delta.ib4_weights``)."""
    p = wp.tid()
    width = support_of(grid.kernel)
    inv_h3 = type(forces[p][0])(grid.inv_h * grid.inv_h * grid.inv_h)
    spread_stencil(f_u, starts[p, 0], stored_weights(weights, p, 0), stored_weights(weights, p, 1),
                   stored_weights(weights, p, 2), width, forces[p][0] * inv_h3)
    spread_stencil(f_v, starts[p, 1], stored_weights(weights, p, 3), stored_weights(weights, p, 4),
                   stored_weights(weights, p, 5), width, forces[p][1] * inv_h3)
    spread_stencil(f_w, starts[p, 2], stored_weights(weights, p, 6), stored_weights(weights, p, 7),
                   stored_weights(weights, p, 8), width, forces[p][2] * inv_h3)


declare_point_overloads(spread, "points", "forces")
declare_real_overloads(spread_gather, spread_chunked)
declare_point_overloads(spread_weighted, "forces")
