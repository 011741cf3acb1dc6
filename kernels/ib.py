"""Immersed-boundary kernels: regularized delta functions, spreading, interpolation, elastic forces.

Delta functions (phi(r), r in units of h; the 3-D delta is phi(rx) phi(ry) phi(rz) / h^3):
- IB_4 (Peskin's 4-point), support 4 points.
- IB_5 (Bao, Kaiser, Kaye, Peskin: the C^3 5-point kernel with K = (38 - sqrt 69)/60, IBAMR's
  default for this valve), support 5 points.
- the cubic B-spline, support 4 points.

Spreading puts f(x) = sum_l F_l delta_h(x - X_l) on the MAC faces with atomic adds; interpolation
takes U_l = sum_x u(x) delta_h(x - X_l) h^3, with the same weights, so the two are adjoint.
Faces outside the grid are skipped (the weight is dropped, as if the fluid there were at rest).
"""

from typing import Any

import warp as wp

IB_4 = 0
IB_5 = 1
BSPLINE_3 = 2
KERNEL_NAMES = {"IB_4": IB_4, "IB_5": IB_5, "BSPLINE_3": BSPLINE_3}
# link laws (the codes of a structure model's link_law; zfwarp.ib checks that the two agree)
LAW_EXPONENTIAL = wp.constant(0)
LAW_LINEAR = wp.constant(1)
SUPPORT = {IB_4: 4, IB_5: 5, BSPLINE_3: 4}


d = wp.float64  # the weights are computed in float64 whatever the arrays' precision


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
def face_position(x: Any, a: int, origin: wp.vec3d, inv_h: wp.float64):
    """Fractional face index along each axis of point x for the a-faces (faces sit at integer
    positions along a, at half-integers along the other two axes)."""
    s = wp.vec3d(d(0.0), d(0.0), d(0.0))
    for axis in range(3):
        s[axis] = (d(x[axis]) - origin[axis]) * inv_h
        if axis != a:
            s[axis] = s[axis] - d(0.5)
    return s


@wp.func
def point_stencil(x: Any, a: int, origin: wp.vec3d, inv_h: wp.float64, kernel: int):
    """The a-faces around point x: the first index along each axis and the 1-D weights."""
    s = face_position(x, a, origin, inv_h)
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
def point_stencil_in(x: Any, a: int, origin: wp.vec3d, inv_h: wp.float64, kernel: int, real: Any):
    """``point_stencil`` with the weights rounded to the field's precision (ptxas, sm_90, float32:
    the atomic spread 88 -> 78 registers a thread, the interpolation 80 -> 79)."""
    start, wx, wy, wz = point_stencil(x, a, origin, inv_h, kernel)
    return start, in_precision(wx, real), in_precision(wy, real), in_precision(wz, real)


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
def pick(w: Any, n: int):
    """w[n] of a 5-vector for a run-time n without indexing the vector (which the GPU keeps in local
    memory)."""
    return wp.where(n == 0, w[0], wp.where(n == 1, w[1], wp.where(n == 2, w[2], wp.where(n == 3, w[3], w[4]))))


@wp.kernel
def spread(
    points: wp.array(dtype=Any),
    forces: wp.array(dtype=Any),
    origin: wp.vec3d,
    inv_h: wp.float64,
    kernel: int,
    f_u: wp.array3d(dtype=Any),
    f_v: wp.array3d(dtype=Any),
    f_w: wp.array3d(dtype=Any),
):
    """f += sum_l F_l delta_h(x - X_l) on the faces of each component; one thread per (axis, point), so
    that a warp's threads add the same component of consecutive points (the faces they share)."""
    a, p = wp.tid()
    inv_h3 = type(forces[p][0])(inv_h * inv_h * inv_h)
    value = forces[p][a] * inv_h3
    start, wx, wy, wz = point_stencil_in(points[p], a, origin, inv_h, kernel, value)
    width = support_of(kernel)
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


# Gather spreading. The points are binned into the cells that hold them (cells -BIN_PAD .. n + BIN_PAD - 1
# along each axis: every cell whose points reach a face of the grid) and sorted by bin, the bin's linear
# index running fastest along z. A point in cell c reaches, along each axis, only faces c - 2 .. c + 3
# (every kernel here, both staggerings), so its weights are stored in that window of 6 faces, zeros
# outside its stencil: the window slot of a face is then its offset from the cell. One thread owns a run
# of faces (i, j, k0 .. k1 - 1) of one column; it goes up the z-cells, adds the points of each cell of
# the neighbouring columns into a sliding window of the 6 faces c - 2 .. c + 3 (fixed indices: registers
# on the GPU), and after cell c face c - 2 has all its points.
BIN_PAD = wp.constant(3)
window6 = wp.types.vector(length=6, dtype=wp.float64)


@wp.func
def component(a: int, u: wp.array3d(dtype=Any), v: wp.array3d(dtype=Any), w: wp.array3d(dtype=Any)):
    """The face array of component a."""
    if a == 1:
        return v
    if a == 2:
        return w
    return u


@wp.func
def window_corner(key: int, bins: wp.vec3i):
    """The first face along each axis of the window (faces c - 2 .. c + 3) of the cell with bin key
    ``key`` (``point_bin``)."""
    return wp.vec3i(key / (bins[2] * bins[1]) - BIN_PAD - 2, (key / bins[2]) % bins[1] - BIN_PAD - 2,
                    key % bins[2] - BIN_PAD - 2)


@wp.func
def cell_of(x: Any, axis: int, origin: wp.vec3d, inv_h: wp.float64):
    """Index of the cell holding x along axis, in float64: the expression of ``face_position``."""
    return wp.floor((d(x[axis]) - origin[axis]) * inv_h)


@wp.func
def point_bin(x: Any, origin: wp.vec3d, inv_h: wp.float64, bins: wp.vec3i):
    """Linear bin index of the cell holding x, or bins[0] bins[1] bins[2] (the discard bin) for a point
    whose support misses the grid (also a non-finite one)."""
    key = int(0)
    inside = int(1)
    for axis in range(3):
        c = cell_of(x, axis, origin, inv_h)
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
    origin: wp.vec3d,
    inv_h: wp.float64,
    bins: wp.vec3i,
    keys: wp.array(dtype=wp.int32),
    order: wp.array(dtype=wp.int32),
    counts: wp.array(dtype=wp.int32),
):
    """The sort's (bin, point) pairs and the number of points in each bin; one thread per point."""
    p = wp.tid()
    key = point_bin(points[p], origin, inv_h, bins)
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
    origin: wp.vec3d,
    inv_h: wp.float64,
    kernel: int,
    weights: wp.array3d(dtype=Any),
):
    """For the q-th point in cell order and axis a, in the windows of its cell: the x, y and z
    weights of ``point_stencil`` (those of ``spread`` and ``interpolate``) at weights[a, slot, q];
    one thread per (a, q), so that a warp's stores are contiguous. (A discarded point's are never read.)"""
    a, q = wp.tid()
    x = points[order[q]]
    start, wx, wy, wz = point_stencil(x, a, origin, inv_h, kernel)
    ox = in_window(wx, start[0] - (int(cell_of(x, 0, origin, inv_h)) - 2))
    oy = in_window(wy, start[1] - (int(cell_of(x, 1, origin, inv_h)) - 2))
    oz = in_window(wz, start[2] - (int(cell_of(x, 2, origin, inv_h)) - 2))
    for n in range(6):
        weights[a, n, q] = type(weights[a, n, q])(ox[n])
        weights[a, 6 + n, q] = type(weights[a, n, q])(oy[n])
        weights[a, 12 + n, q] = type(weights[a, n, q])(oz[n])


@wp.kernel
def sorted_values(forces: wp.array(dtype=Any), order: wp.array(dtype=wp.int32), inv_h3: wp.float64,
                  values: wp.array2d(dtype=Any)):
    """values[a, q] = F_a / h^3 of the q-th point in cell order; one thread per (a, q)."""
    a, q = wp.tid()
    values[a, q] = type(values[a, q])(d(forces[order[q]][a]) * inv_h3)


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
    bins: wp.vec3i,
    u: wp.array3d(dtype=Any),
    v: wp.array3d(dtype=Any),
    w: wp.array3d(dtype=Any),
    out: wp.array(dtype=Any),
):
    """``interpolate`` with the weights of ``sorted_weights`` (the points' sort of the step's
    spreading): the same sums in the same order, no kernel evaluations; one thread per (a, q)."""
    a, q = wp.tid()
    out[order[q]][a] = window_sum(weights, a, q, keys[q], bins, component(a, u, v, w))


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
    bins: wp.vec3i,
    kernel: int,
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
    width = support_of(kernel)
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
    bins: wp.vec3i,
    f_u: wp.array3d(dtype=Any),
    f_v: wp.array3d(dtype=Any),
    f_w: wp.array3d(dtype=Any),
):
    """f += sum_l F_l delta_h(x - X_l) with the weights of ``sorted_weights`` (those of ``spread``)
    times F_a / h^3 (``sorted_values``) for the points in cell order (``keys``: their sorted bins);
    one thread per (chunk of CHUNK points, axis a, x face di of the points' window)."""
    chunk, a, di = wp.tid()
    f = component(a, f_u, f_v, f_w)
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


@wp.kernel
def interpolate(
    points: wp.array(dtype=Any),
    origin: wp.vec3d,
    inv_h: wp.float64,
    kernel: int,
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
    start, wx, wy, wz = point_stencil_in(points[p], a, origin, inv_h, kernel, total)
    width = support_of(kernel)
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


@wp.kernel
def link_forces(
    points: wp.array(dtype=Any),
    ends: wp.array(dtype=wp.vec2i),
    law: wp.array(dtype=wp.int32),
    rest_length: wp.array(dtype=Any),
    kappa: wp.array(dtype=Any),
    eta: wp.array(dtype=Any),
    forces: wp.array(dtype=Any),
):
    """Tension along each link on both ends (equal and opposite); one thread per link.

    LAW_EXPONENTIAL: T = kappa (exp(eta (L/R - 1)) - 1) for L > R, else 0.
    LAW_LINEAR:      T = kappa (L/R - 1).
    """
    e = wp.tid()
    a = ends[e][0]
    b = ends[e][1]
    d = points[b] - points[a]
    length = wp.length(d)
    one = type(length)(1.0)
    strain = length / rest_length[e] - one
    tension = kappa[e] * strain
    if law[e] == LAW_EXPONENTIAL:
        tension = type(length)(0.0)
        if strain > type(length)(0.0):
            tension = kappa[e] * (wp.exp(eta[e] * strain) - one)
    if length > type(length)(0.0):
        f = d * (tension / length)
        wp.atomic_add(forces, a, f)
        wp.atomic_sub(forces, b, f)


@wp.kernel
def target_forces(
    points: wp.array(dtype=Any),
    target_point: wp.array(dtype=wp.int32),
    stiffness: wp.array(dtype=Any),
    target_position: wp.array(dtype=Any),
    forces: wp.array(dtype=Any),
):
    """F = k (X_target - X) on each target point (a zero-rest-length spring to a fixed position)."""
    t = wp.tid()
    p = target_point[t]
    wp.atomic_add(forces, p, (target_position[t] - points[p]) * stiffness[t])


@wp.kernel
def axpy_points(x: wp.array(dtype=Any), y: wp.array(dtype=Any), a: Any, out: wp.array(dtype=Any)):
    """out = x + a y for arrays of 3-vectors (point updates)."""
    i = wp.tid()
    out[i] = x[i] + y[i] * a


def _vector_overloads():
    """Spreading and interpolation take points and forces as vec3 of the precision's scalar."""
    for scalar, vec in ((wp.float32, wp.vec3f), (wp.float64, wp.vec3d)):
        wp.overload(spread, [wp.array(dtype=vec), wp.array(dtype=vec), wp.vec3d, wp.float64, int,
                             wp.array3d(dtype=scalar), wp.array3d(dtype=scalar), wp.array3d(dtype=scalar)])
        wp.overload(bin_points, [wp.array(dtype=vec), wp.vec3d, wp.float64, wp.vec3i, wp.array(dtype=wp.int32),
                                 wp.array(dtype=wp.int32), wp.array(dtype=wp.int32)])
        wp.overload(sorted_weights, [wp.array(dtype=vec), wp.array(dtype=wp.int32), wp.vec3d, wp.float64, int,
                                     wp.array3d(dtype=scalar)])
        wp.overload(sorted_values, [wp.array(dtype=vec), wp.array(dtype=wp.int32), wp.float64,
                                    wp.array2d(dtype=scalar)])
        wp.overload(spread_gather, [wp.array3d(dtype=scalar), wp.array2d(dtype=scalar), wp.array(dtype=wp.int32),
                                    wp.vec3i, int, int, wp.vec3i, int, wp.array3d(dtype=scalar),
                                    wp.array3d(dtype=scalar), wp.array3d(dtype=scalar)])
        wp.overload(spread_chunked, [wp.array3d(dtype=scalar), wp.array2d(dtype=scalar), wp.array(dtype=wp.int32),
                                     int, wp.vec3i, wp.array3d(dtype=scalar), wp.array3d(dtype=scalar),
                                     wp.array3d(dtype=scalar)])
        wp.overload(interpolate_sorted, [wp.array3d(dtype=scalar), wp.array(dtype=wp.int32), wp.array(dtype=wp.int32),
                                         wp.vec3i, wp.array3d(dtype=scalar), wp.array3d(dtype=scalar),
                                         wp.array3d(dtype=scalar), wp.array(dtype=vec)])
        wp.overload(interpolate, [wp.array(dtype=vec), wp.vec3d, wp.float64, int, wp.array3d(dtype=scalar),
                                  wp.array3d(dtype=scalar), wp.array3d(dtype=scalar), wp.array(dtype=vec)])
        wp.overload(link_forces, [wp.array(dtype=vec), wp.array(dtype=wp.vec2i), wp.array(dtype=wp.int32),
                                  wp.array(dtype=scalar), wp.array(dtype=scalar), wp.array(dtype=scalar),
                                  wp.array(dtype=vec)])
        wp.overload(target_forces, [wp.array(dtype=vec), wp.array(dtype=wp.int32), wp.array(dtype=scalar),
                                    wp.array(dtype=vec), wp.array(dtype=vec)])
        wp.overload(axpy_points, [wp.array(dtype=vec), wp.array(dtype=vec), scalar, wp.array(dtype=vec)])


_vector_overloads()
