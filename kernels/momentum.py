"""The momentum predictor: q* = q + dt (-AB2 advection + nu lap q + f / rho), damped implicitly.

Two kernels: the interior faces, whose stencil reads no ghost value (all but a layer at the box's
walls and the faces near the solid), one thread a face of the whole array; and the other faces, one
thread an entry of their list (``ghost_faces`` in zfwarp/fluid/solver.py). Two kernels, because
one with both paths takes the ghost path's registers for every face, which limits how many threads
the GPU keeps resident (docs/performance.md). Grid geometry and boundaries: ``mac.py``.

On the CPU the listed faces take ``momentum_predict_listed`` instead of the ghost kernel: the faces
each one's stencil reads, and their signs, found once (``ghost_stencil_table``, by the ghost
kernel's own functions), so that a step reads them without the ghost path's branches.
"""

from typing import Any

import warp as wp

from .overloads import declare_real_overloads
from .mac import (
    NEAR_SOLID,
    Box,
    FaceAxes,
    FluidStep,
    flat_index,
    is_open_face,
    is_solid_face,
    sample,
    shifted,
    stride_along,
    transverse_velocity,
    unit,
)


@wp.func
def advect_diffuse_interior(q: wp.array(dtype=Any), qb: wp.array(dtype=Any), qc: wp.array(dtype=Any),
                            a: int, b: int, c: int, i: int, j: int, k: int,
                            strides_q: wp.vec2i, strides_b: wp.vec2i, strides_c: wp.vec2i):
    """(h^2 lap q, 2 h (u . grad) q) at an a-face whose stencil reads no ghost value.

    The same stencil as ``advect_diffuse_boundary``, on the flat arrays with one index and integer
    offsets: the 3-D indexing (three 64-bit products and the negative-index checks an access) made
    the kernel bound by its integer instructions on the GPU, and the ghost-aware path's index
    vectors and branches are several times dearer still on the CPU.
    """
    e = flat_index(i, j, k, strides_q)
    oa, ob, oc = stride_along(a, strides_q), stride_along(b, strides_q), stride_along(c, strides_q)
    q0 = q[e]
    qa_p, qa_m = q[e + oa], q[e - oa]
    qb_p, qb_m = q[e + ob], q[e - ob]
    qc_p, qc_m = q[e + oc], q[e - oc]
    eb = flat_index(i, j, k, strides_b)
    ba, bb = stride_along(a, strides_b), stride_along(b, strides_b)
    vb = qb[eb] + qb[eb - ba] + qb[eb + bb] + qb[eb + bb - ba]
    ec = flat_index(i, j, k, strides_c)
    ca, cc = stride_along(a, strides_c), stride_along(c, strides_c)
    vc = qc[ec] + qc[ec - ca] + qc[ec + cc] + qc[ec + cc - ca]
    quarter = type(q0)(0.25)
    lap = qa_p + qa_m + qb_p + qb_m + qc_p + qc_m - type(q0)(6.0) * q0
    adv = q0 * (qa_p - qa_m) + quarter * (vb * (qb_p - qb_m) + vc * (qc_p - qc_m))
    return lap, adv


@wp.func
def advect_diffuse_boundary(q: wp.array3d(dtype=Any), qb: wp.array3d(dtype=Any), qc: wp.array3d(dtype=Any),
                            a: int, b: int, c: int, idx: wp.vec3i, n: wp.vec3i, flags: wp.array3d(dtype=wp.uint8)):
    """(h^2 lap q, 2 h (u . grad) q) at any open a-face, ghost values from ``sample`` and the solid."""
    q0 = q[idx[0], idx[1], idx[2]]
    lap = type(q0)(-6.0) * q0
    adv = type(q0)(0.0)
    for d in range(3):
        qp = sample(q, a, shifted(idx, d, 1), n)
        qm = sample(q, a, shifted(idx, d, -1), n)
        if d != a:
            if is_solid_face(a, idx[0] + unit(d, 0), idx[1] + unit(d, 1), idx[2] + unit(d, 2), n, flags):
                qp = -q0
            if is_solid_face(a, idx[0] - unit(d, 0), idx[1] - unit(d, 1), idx[2] - unit(d, 2), n, flags):
                qm = -q0
        lap = lap + qp + qm
        vel = q0
        if d == b:
            vel = transverse_velocity(qb, b, a, idx, n)
        elif d == c:
            vel = transverse_velocity(qc, c, a, idx, n)
        adv = adv + vel * (qp - qm)
    return lap, adv


@wp.func
def near_solid_interior(a: int, i: int, j: int, k: int, flags: wp.array3d(dtype=wp.uint8)):
    """True when a solid cell lies within one cell of either cell of the interior a-face (i, j, k)
    (both cells in the box)."""
    near = int(flags[i, j, k]) | int(flags[i - unit(a, 0), j - unit(a, 1), k - unit(a, 2)])
    return (near & NEAR_SOLID) != 0


@wp.func
def reads_no_ghost(a: int, i: int, j: int, k: int, n: wp.vec3i):
    """True when the momentum stencil of a-face (i, j, k) stays inside the stored arrays."""
    lo = wp.min(wp.min(i, j), k) >= 1
    return lo and i <= n[0] - 2 + unit(a, 0) and j <= n[1] - 2 + unit(a, 1) and k <= n[2] - 2 + unit(a, 2)


@wp.func
def momentum_update(q0: Any, lap: Any, adv: Any, f: Any, damping: Any, damped: int, adv_old: Any, step: FluidStep):
    """(q* at an open face, this step's advective term) from the face's q, (h^2 lap q, 2 h (u . grad) q),
    force density, damping and previous advective term."""
    dt = type(q0)(step.dt)
    inv_h = type(q0)(step.inv_h)
    adv = adv * type(q0)(0.5) * inv_h
    rhs = (-(type(q0)(step.adv_new_weight) * adv + type(q0)(step.adv_old_weight) * adv_old)
           + type(q0)(step.nu) * lap * inv_h * inv_h + f * type(q0)(step.inv_rho))
    value = q0 + dt * rhs
    if damped != 0:
        value = value / (type(q0)(1.0) + dt * damping * type(q0)(step.inv_rho))
    return value, adv


@wp.kernel
def momentum_predict(
    q: wp.array(dtype=Any),
    qb: wp.array(dtype=Any),
    qc: wp.array(dtype=Any),
    axes: FaceAxes,
    box: Box,
    force: wp.array(dtype=Any),
    damping: wp.array(dtype=Any),
    adv_prev: wp.array(dtype=Any),
    step: FluidStep,
    q_star: wp.array(dtype=Any),
):
    """q* at the interior a-faces; one thread per a-face (the others return: ``momentum_predict_ghost``
    has them). The face arrays are flat views (``axes``: their strides); force, damping (when
    ``box.damped``), adv_prev and q_star have q's layout.

    ``adv_prev`` holds the advective term of the previous step on entry and this step's on exit.
    """
    i, j, k = wp.tid()
    a = axes.a
    if not reads_no_ghost(a, i, j, k, box.n) or near_solid_interior(a, i, j, k, box.flags):
        return
    lap, adv = advect_diffuse_interior(q, qb, qc, a, axes.b, axes.c, i, j, k, axes.strides_a, axes.strides_b,
                                       axes.strides_c)
    e = flat_index(i, j, k, axes.strides_a)
    kd = q.dtype(0.0)
    if box.damped != 0:
        kd = damping[e]
    value, adv = momentum_update(q[e], lap, adv, force[e], kd, box.damped, adv_prev[e], step)
    adv_prev[e] = adv
    q_star[e] = value


@wp.kernel
def momentum_predict_columns(
    q: wp.array(dtype=Any),
    qb: wp.array(dtype=Any),
    qc: wp.array(dtype=Any),
    axes: FaceAxes,
    box: Box,
    force: wp.array(dtype=Any),
    damping: wp.array(dtype=Any),
    adv_prev: wp.array(dtype=Any),
    step: FluidStep,
    q_star: wp.array(dtype=Any),
    depth: int,
):
    """``momentum_predict`` on the CPU, its statements a column of ``depth`` a-faces along z at a
    time: a CPU thread's 3-D index costs three 64-bit divisions, then paid a column, not a face
    (the GPU keeps ``momentum_predict``, one thread a face)."""
    i, j = wp.tid()
    a = axes.a
    for k in range(depth):
        if reads_no_ghost(a, i, j, k, box.n) and not near_solid_interior(a, i, j, k, box.flags):
            lap, adv = advect_diffuse_interior(q, qb, qc, a, axes.b, axes.c, i, j, k, axes.strides_a,
                                               axes.strides_b, axes.strides_c)
            e = flat_index(i, j, k, axes.strides_a)
            kd = q.dtype(0.0)
            if box.damped != 0:
                kd = damping[e]
            value, adv = momentum_update(q[e], lap, adv, force[e], kd, box.damped, adv_prev[e], step)
            adv_prev[e] = adv
            q_star[e] = value


@wp.kernel
def momentum_predict_ghost(
    faces: wp.array(dtype=wp.vec3i),
    q: wp.array3d(dtype=Any),
    qb: wp.array3d(dtype=Any),
    qc: wp.array3d(dtype=Any),
    axes: FaceAxes,
    box: Box,
    force: wp.array3d(dtype=Any),
    damping: wp.array3d(dtype=Any),
    adv_prev: wp.array3d(dtype=Any),
    step: FluidStep,
    q_star: wp.array3d(dtype=Any),
):
    """``momentum_predict`` at the a-faces whose stencil reads a ghost value or the solid (``faces``),
    0 at those that are not unknowns (walls, solid); one thread per listed face."""
    idx = faces[wp.tid()]
    i, j, k = idx[0], idx[1], idx[2]
    a = axes.a
    if not is_open_face(a, i, j, k, box.n, box.lumen_lo, box.lumen_hi, box.flags):
        q_star[i, j, k] = q.dtype(0.0)
        return
    lap, adv = advect_diffuse_boundary(q, qb, qc, a, axes.b, axes.c, idx, box.n, box.flags)
    kd = q.dtype(0.0)
    if box.damped != 0:
        kd = damping[i, j, k]
    value, adv = momentum_update(q[i, j, k], lap, adv, force[i, j, k], kd, box.damped, adv_prev[i, j, k], step)
    adv_prev[i, j, k] = adv
    q_star[i, j, k] = value


# a row of ``ghost_stencil_table``: the face; its +/- neighbours along x, y, z; the 4 b-faces and the 4
# c-faces of its transverse velocities; 1 where it is open (an unknown), else 0
TABLE_FACE = wp.constant(0)
TABLE_Q = wp.constant(1)
TABLE_B = wp.constant(7)
TABLE_C = wp.constant(11)
TABLE_OPEN = wp.constant(15)
TABLE_WIDTH = 16


@wp.func
def transverse_faces(index: wp.array3d(dtype=wp.float64), b: int, a: int, idx: wp.vec3i, n: wp.vec3i,
                     table: wp.array2d(dtype=wp.int32), row: int, first: int):
    """The four b-faces ``transverse_velocity`` samples, in its order, as table entries."""
    up = shifted(idx, b, 1)
    table[row, first] = int(sample(index, b, idx, n))
    table[row, first + 1] = int(sample(index, b, shifted(idx, a, -1), n))
    table[row, first + 2] = int(sample(index, b, up, n))
    table[row, first + 3] = int(sample(index, b, shifted(up, a, -1), n))


@wp.kernel
def ghost_stencil_table(
    faces: wp.array(dtype=wp.vec3i),
    index_q: wp.array3d(dtype=wp.float64),
    index_b: wp.array3d(dtype=wp.float64),
    index_c: wp.array3d(dtype=wp.float64),
    axes: FaceAxes,
    box: Box,
    table: wp.array2d(dtype=wp.int32),
):
    """Where the stencil of each listed a-face reads (``momentum_predict_listed``), found by
    ``momentum_predict_ghost``'s functions (``sample``, ``is_solid_face``, ``is_open_face``) applied
    to arrays holding each face's flat index + 1 (``index_q``, ``index_b``, ``index_c``: a-, b-, c-
    faces): an entry is +-(flat index + 1), its sign the sign the value is read with; a solid
    neighbour, read as minus the face itself, is -(the face's index + 1). One thread a listed face."""
    t = wp.tid()
    idx = faces[t]
    a = axes.a
    n = box.n
    centre = flat_index(idx[0], idx[1], idx[2], axes.strides_a)
    table[t, TABLE_FACE] = centre
    table[t, TABLE_OPEN] = wp.where(is_open_face(a, idx[0], idx[1], idx[2], n, box.lumen_lo, box.lumen_hi,
                                                 box.flags), 1, 0)
    for d in range(3):
        plus = int(sample(index_q, a, shifted(idx, d, 1), n))
        minus = int(sample(index_q, a, shifted(idx, d, -1), n))
        if d != a:
            if is_solid_face(a, idx[0] + unit(d, 0), idx[1] + unit(d, 1), idx[2] + unit(d, 2), n, box.flags):
                plus = -(centre + 1)
            if is_solid_face(a, idx[0] - unit(d, 0), idx[1] - unit(d, 1), idx[2] - unit(d, 2), n, box.flags):
                minus = -(centre + 1)
        table[t, TABLE_Q + 2 * d] = plus
        table[t, TABLE_Q + 2 * d + 1] = minus
    transverse_faces(index_b, axes.b, a, idx, n, table, t, TABLE_B)
    transverse_faces(index_c, axes.c, a, idx, n, table, t, TABLE_C)


@wp.func
def listed(q: wp.array(dtype=Any), entry: int):
    """The value a table entry names: sign * q[face], as ``sample`` forms it."""
    sign = q.dtype(1.0)
    if entry < 0:
        sign = -sign
    return sign * q[wp.abs(entry) - 1]


@wp.func
def listed_transverse(q: wp.array(dtype=Any), table: wp.array2d(dtype=wp.int32), row: int, first: int):
    """``transverse_velocity`` from the four entries from ``first``, in its order of additions."""
    s = listed(q, table[row, first]) + listed(q, table[row, first + 1])
    s = s + listed(q, table[row, first + 2]) + listed(q, table[row, first + 3])
    return s * type(s)(0.25)


@wp.kernel
def momentum_predict_listed(
    table: wp.array2d(dtype=wp.int32),
    q: wp.array(dtype=Any),
    qb: wp.array(dtype=Any),
    qc: wp.array(dtype=Any),
    axes: FaceAxes,
    box: Box,
    force: wp.array(dtype=Any),
    damping: wp.array(dtype=Any),
    adv_prev: wp.array(dtype=Any),
    step: FluidStep,
    q_star: wp.array(dtype=Any),
):
    """``momentum_predict_ghost`` at the faces of ``ghost_stencil_table``'s rows (the CPU's): the
    values its stencil reads from their entries, the same additions in the same order, so the same
    bits. Flat arrays of ``momentum_predict``'s layout; one thread a row."""
    t = wp.tid()
    e = table[t, TABLE_FACE]
    if table[t, TABLE_OPEN] == 0:
        q_star[e] = q.dtype(0.0)
        return
    q0 = q[e]
    lap = type(q0)(-6.0) * q0
    adv = type(q0)(0.0)
    vb = listed_transverse(qb, table, t, TABLE_B)
    vc = listed_transverse(qc, table, t, TABLE_C)
    for d in range(3):
        qp = listed(q, table[t, TABLE_Q + 2 * d])
        qm = listed(q, table[t, TABLE_Q + 2 * d + 1])
        lap = lap + qp + qm
        vel = q0
        if d == axes.b:
            vel = vb
        elif d == axes.c:
            vel = vc
        adv = adv + vel * (qp - qm)
    kd = q.dtype(0.0)
    if box.damped != 0:
        kd = damping[e]
    value, adv = momentum_update(q0, lap, adv, force[e], kd, box.damped, adv_prev[e], step)
    adv_prev[e] = adv
    q_star[e] = value


declare_real_overloads(momentum_predict, momentum_predict_columns, momentum_predict_ghost, momentum_predict_listed)
