"""Staggered (MAC) grid stencils for the incompressible Navier-Stokes step.

Layout (see zfwarp/grid.py): p[i, j, k] at cell centres; the component along axis a lives on the
a-faces, an array of shape (n + e_a). Boundaries:
- x and y faces: no-slip walls.
- z faces: a lumen mask per face (lumen_lo at k = 0, lumen_hi at k = nz). Inside the lumen the
  normal traction is -P (the pressure is P on the face) and the tangential velocity is zero; the
  boundary w-face is an unknown, updated like an interior face with dw/dz = 0 across the
  boundary. Outside the lumen: a no-slip wall.

Solid cells (``flags``, per cell: bit 0 fluid, bit 1 "a solid cell within one cell"): a rigid
wall as a mask on the grid. A face with a solid cell on either side is a wall: its velocity is
zero and it is not an unknown; the pressure of a solid cell is not an unknown either (cg.py). In
the momentum stencil a tangential neighbour face in the solid is replaced by the negated centre
value, which puts zero velocity on the cell face between the fluid and the solid (a staircase
wall, as the box's own walls).

Ghost values (``sample``): across a boundary along a component's own (normal) axis the value is
mirrored, which gives the zero normal gradient used on lumen faces; along a tangential axis the
ghost is the negated nearest value, which puts zero velocity on the wall halfway between.

The pressure system is scaled by h^2: A p = sum over faces of (p_c - p_n) for interior faces,
2 (p_c - P) on lumen faces (P moved to the right-hand side), nothing on walls. A is symmetric
positive (semi-)definite; it is singular only when no face is a lumen. Its stencil lives with the
CG that solves it (``cg.py``); ``pressure_rhs`` here puts the 2 P terms on the right-hand side.

Every kernel is generic over float32 / float64 (``Any``); the host passes scalars already typed
as the arrays' scalar type. Overloads for both are declared below so one module build serves both.
"""

from typing import Any

import warp as wp

from ._overloads import declare_real_overloads


@wp.func
def unit(a: int, d: int):
    return wp.where(a == d, 1, 0)


@wp.func
def shifted(idx: wp.vec3i, d: int, s: int):
    """idx moved by s along axis d (built component by component: a vector indexed by a run-time d
    lives in local memory on the GPU)."""
    return wp.vec3i(idx[0] + unit(d, 0) * s, idx[1] + unit(d, 1) * s, idx[2] + unit(d, 2) * s)


@wp.func
def sample(q: wp.array3d(dtype=Any), axis: int, idx: wp.vec3i, n: wp.vec3i):
    """Value of the face component stored in ``q`` (normal ``axis``) at face index ``idx``, with ghosts."""
    sign = q.dtype(1.0)
    out = idx
    for d in range(3):
        if d == axis:
            if out[d] < 0:
                out[d] = -out[d]
            elif out[d] > n[d]:
                out[d] = 2 * n[d] - out[d]
        else:
            if out[d] < 0:
                out[d] = -1 - out[d]
                sign = -sign
            elif out[d] >= n[d]:
                out[d] = 2 * n[d] - 1 - out[d]
                sign = -sign
    return sign * q[out[0], out[1], out[2]]


@wp.func
def transverse_velocity(qb: wp.array3d(dtype=Any), b: int, a: int, idx: wp.vec3i, n: wp.vec3i):
    """Component b (stored in qb) averaged to the a-face ``idx``: the four b-faces around it."""
    s = sample(qb, b, idx, n) + sample(qb, b, shifted(idx, a, -1), n)
    up = shifted(idx, b, 1)
    s = s + sample(qb, b, up, n) + sample(qb, b, shifted(up, a, -1), n)
    return s * type(s)(0.25)


@wp.func
def along(d: int, i: int, j: int, k: int):
    """The d-th of (i, j, k) for a run-time axis d, without indexing a vector (which the GPU keeps
    in local memory when the index is not known at compile time)."""
    return wp.where(d == 0, i, wp.where(d == 1, j, k))


@wp.func
def stride_along(d: int, strides: wp.vec2i):
    """The flat offset of the neighbour along axis d in a C-ordered 3-D array whose i and j strides
    (in elements) are ``strides``."""
    return wp.where(d == 0, strides[0], wp.where(d == 1, strides[1], 1))


@wp.func
def flat_index(i: int, j: int, k: int, strides: wp.vec2i):
    return i * strides[0] + j * strides[1] + k


@wp.func
def is_boundary_face(a: int, i: int, j: int, k: int, n: wp.vec3i):
    f = along(a, i, j, k)
    return f == 0 or f == along(a, n[0], n[1], n[2])


FLUID = 1
NEAR_SOLID = 2


@wp.func
def is_fluid(flags: wp.array3d(dtype=wp.uint8), i: int, j: int, k: int, n: wp.vec3i):
    """True for a fluid cell; cells outside the box count as fluid (the box walls are handled apart)."""
    if i < 0 or j < 0 or k < 0 or i >= n[0] or j >= n[1] or k >= n[2]:
        return True
    return (int(flags[i, j, k]) & FLUID) != 0


@wp.func
def is_solid_face(a: int, i: int, j: int, k: int, n: wp.vec3i, flags: wp.array3d(dtype=wp.uint8)):
    """True for an a-face with a solid cell on either side."""
    return not (is_fluid(flags, i, j, k, n) and is_fluid(flags, i - unit(a, 0), j - unit(a, 1), k - unit(a, 2), n))


@wp.func
def is_lumen_face(a: int, i: int, j: int, f: int,
                  lumen_lo: wp.array2d(dtype=wp.int32), lumen_hi: wp.array2d(dtype=wp.int32)):
    """For a boundary a-face at index f along a: True where it is a lumen face (only z faces can be)."""
    if a != 2:
        return False
    if f == 0:
        return lumen_lo[i, j] != 0
    return lumen_hi[i, j] != 0


@wp.func
def is_open_face(a: int, i: int, j: int, k: int, n: wp.vec3i,
                 lumen_lo: wp.array2d(dtype=wp.int32), lumen_hi: wp.array2d(dtype=wp.int32),
                 flags: wp.array3d(dtype=wp.uint8)):
    """True for the faces whose velocity is an unknown: interior faces and lumen faces, off the solid."""
    if is_solid_face(a, i, j, k, n, flags):
        return False
    if not is_boundary_face(a, i, j, k, n):
        return True
    return is_lumen_face(a, i, j, k, lumen_lo, lumen_hi)


@wp.func
def is_open_face_flat(a: int, i: int, j: int, f: int, na: int, cell: int, step: int,
                      lumen_lo: wp.array2d(dtype=wp.int32), lumen_hi: wp.array2d(dtype=wp.int32),
                      flags: wp.array(dtype=wp.uint8)):
    """``is_open_face`` with the face's index ``f`` along a (of ``na`` cells), the flat index ``cell``
    of the cell above it and the flat ``step`` to the one below, on the flat flags: two byte loads
    beside the pressure's, instead of two 3-D accesses (their index products and wrap checks were
    the projection's integer cost)."""
    if f > 0 and (int(flags[cell - step]) & FLUID) == 0:
        return False
    if f < na and (int(flags[cell]) & FLUID) == 0:
        return False
    if f > 0 and f < na:
        return True
    return is_lumen_face(a, i, j, f, lumen_lo, lumen_hi)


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
def momentum_update(q0: Any, lap: Any, adv: Any, f: Any, damping: Any, use_damping: int, adv_old: Any,
                    adv_new_weight: Any, adv_old_weight: Any, dt: Any, inv_h: Any, nu: Any, inv_rho: Any):
    """(q* at an open face, this step's advective term) from the face's q, (h^2 lap q, 2 h (u . grad) q),
    force density, damping and previous advective term."""
    adv = adv * type(dt)(0.5) * inv_h
    rhs = -(adv_new_weight * adv + adv_old_weight * adv_old) + nu * lap * inv_h * inv_h + f * inv_rho
    value = q0 + dt * rhs
    if use_damping != 0:
        value = value / (type(dt)(1.0) + dt * damping * inv_rho)
    return value, adv


# The momentum predictor is two kernels: the interior faces, whose stencil reads no ghost value (all
# but a layer at the box's walls and the faces near the solid), one thread a face of the whole array;
# and the other faces, one thread an entry of their list (``ghost_faces`` in zfwarp/fluid/solver.py).
# One kernel with both paths needed 145 registers a thread (float32, sm_90; the ghost path's), which
# let the GPU keep one block of 256 threads an SM resident.
@wp.kernel
def momentum_predict(
    q: wp.array(dtype=Any),
    qb: wp.array(dtype=Any),
    qc: wp.array(dtype=Any),
    a: int,
    b: int,
    c: int,
    n: wp.vec3i,
    strides_q: wp.vec2i,
    strides_b: wp.vec2i,
    strides_c: wp.vec2i,
    flags: wp.array3d(dtype=wp.uint8),
    force: wp.array(dtype=Any),
    damping: wp.array(dtype=Any),
    use_damping: int,
    adv_prev: wp.array(dtype=Any),
    adv_new_weight: Any,
    adv_old_weight: Any,
    dt: Any,
    inv_h: Any,
    nu: Any,
    inv_rho: Any,
    q_star: wp.array(dtype=Any),
):
    """q* = q + dt (-AB2 advection + nu lap q + f / rho), damped implicitly, at the interior a-faces;
    one thread per a-face (the others return: ``momentum_predict_ghost`` has them). The face arrays
    are flat views (``strides_*``: the i and j strides of q, qb, qc); force, damping (when used),
    adv_prev and q_star have q's layout.

    ``adv_prev`` holds the advective term of the previous step on entry and this step's on exit.
    """
    i, j, k = wp.tid()
    if not reads_no_ghost(a, i, j, k, n) or near_solid_interior(a, i, j, k, flags):
        return
    lap, adv = advect_diffuse_interior(q, qb, qc, a, b, c, i, j, k, strides_q, strides_b, strides_c)
    e = flat_index(i, j, k, strides_q)
    kd = type(dt)(0.0)
    if use_damping != 0:
        kd = damping[e]
    value, adv = momentum_update(q[e], lap, adv, force[e], kd, use_damping, adv_prev[e], adv_new_weight,
                                 adv_old_weight, dt, inv_h, nu, inv_rho)
    adv_prev[e] = adv
    q_star[e] = value


@wp.kernel
def momentum_predict_ghost(
    faces: wp.array(dtype=wp.vec3i),
    q: wp.array3d(dtype=Any),
    qb: wp.array3d(dtype=Any),
    qc: wp.array3d(dtype=Any),
    a: int,
    b: int,
    c: int,
    n: wp.vec3i,
    lumen_lo: wp.array2d(dtype=wp.int32),
    lumen_hi: wp.array2d(dtype=wp.int32),
    flags: wp.array3d(dtype=wp.uint8),
    force: wp.array3d(dtype=Any),
    damping: wp.array3d(dtype=Any),
    use_damping: int,
    adv_prev: wp.array3d(dtype=Any),
    adv_new_weight: Any,
    adv_old_weight: Any,
    dt: Any,
    inv_h: Any,
    nu: Any,
    inv_rho: Any,
    q_star: wp.array3d(dtype=Any),
):
    """``momentum_predict`` at the a-faces whose stencil reads a ghost value or the solid (``faces``),
    0 at those that are not unknowns (walls, solid); one thread per listed face."""
    idx = faces[wp.tid()]
    i, j, k = idx[0], idx[1], idx[2]
    if not is_open_face(a, i, j, k, n, lumen_lo, lumen_hi, flags):
        q_star[i, j, k] = type(dt)(0.0)
        return
    lap, adv = advect_diffuse_boundary(q, qb, qc, a, b, c, idx, n, flags)
    kd = type(dt)(0.0)
    if use_damping != 0:
        kd = damping[i, j, k]
    value, adv = momentum_update(q[i, j, k], lap, adv, force[i, j, k], kd, use_damping, adv_prev[i, j, k],
                                 adv_new_weight, adv_old_weight, dt, inv_h, nu, inv_rho)
    adv_prev[i, j, k] = adv
    q_star[i, j, k] = value


@wp.func
def lumen_faces(i: int, j: int, k: int, n: wp.vec3i,
                lumen_lo: wp.array2d(dtype=wp.int32), lumen_hi: wp.array2d(dtype=wp.int32)):
    """(is the cell's low z face a lumen face, is its high z face one) as 0/1."""
    lo = 0
    hi = 0
    if k == 0:
        lo = lumen_lo[i, j]
    if k == n[2] - 1:
        hi = lumen_hi[i, j]
    return wp.vec2i(wp.min(lo, 1), wp.min(hi, 1))


face_strides6 = wp.types.vector(length=6, dtype=wp.int32)  # (i, j) strides of the u, v, w face arrays


@wp.func
def flat(i: int, j: int, k: int, n: wp.vec3i):
    """The flat index of cell (i, j, k) of an n-cell box."""
    return (i * n[1] + j) * n[2] + k


@wp.func
def net_outflow(u: wp.array(dtype=Any), v: wp.array(dtype=Any), w: wp.array(dtype=Any), i: int, j: int, k: int,
                strides_u: wp.vec2i, strides_v: wp.vec2i, strides_w: wp.vec2i):
    """h times the divergence of the face velocities at cell (i, j, k) (flat face arrays)."""
    eu = flat_index(i, j, k, strides_u)
    ev = flat_index(i, j, k, strides_v)
    ew = flat_index(i, j, k, strides_w)
    return (u[eu + strides_u[0]] - u[eu]) + (v[ev + strides_v[1]] - v[ev]) + (w[ew + 1] - w[ew])


@wp.kernel
def pressure_rhs(
    u: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    w: wp.array(dtype=Any),
    n: wp.vec3i,
    strides: face_strides6,
    lumen_lo: wp.array2d(dtype=wp.int32),
    lumen_hi: wp.array2d(dtype=wp.int32),
    div_scale: Any,
    lumen_pressure: wp.array(dtype=Any),
    rhs: wp.array(dtype=Any),
):
    """rhs = -div_scale * h div(u*) + 2 P on lumen faces, div_scale = rho h / dt (flat cells);
    ``lumen_pressure`` = (P at the z = 0 lumen, P at the top one), read on the device so that a
    captured step takes each step's pressures without being captured again. ``strides``: the i and
    j strides of the u, v and w faces' flat arrays."""
    i, j, k = wp.tid()
    out = -div_scale * net_outflow(u, v, w, i, j, k, wp.vec2i(strides[0], strides[1]),
                                   wp.vec2i(strides[2], strides[3]), wp.vec2i(strides[4], strides[5]))
    lumen = lumen_faces(i, j, k, n, lumen_lo, lumen_hi)
    two = type(div_scale)(2.0)
    if lumen[0] != 0:
        out = out + two * lumen_pressure[0]
    if lumen[1] != 0:
        out = out + two * lumen_pressure[1]
    rhs[flat(i, j, k, n)] = out


@wp.kernel
def project(
    q_star: wp.array(dtype=Any),
    a: int,
    n: wp.vec3i,
    strides_q: wp.vec2i,
    lumen_lo: wp.array2d(dtype=wp.int32),
    lumen_hi: wp.array2d(dtype=wp.int32),
    flags: wp.array(dtype=wp.uint8),
    p: wp.array(dtype=Any),
    lumen_pressure: wp.array(dtype=Any),
    grad_scale: Any,
    keep_mean: int,
    q_mean: wp.array(dtype=Any),
    q: wp.array(dtype=Any),
):
    """q = q* - grad_scale * h (G p)_a, grad_scale = dt / (rho h); lumen faces use the half cell to P
    (``lumen_pressure`` as in ``pressure_rhs``). With ``keep_mean`` != 0 also q_mean = (q_old + q) / 2,
    the step's mean velocity, from the q it overwrites (the midpoint rule interpolates it). Flat
    arrays: the a-faces' (``strides_q``), the cells' pressure and flags."""
    i, j, k = wp.tid()
    e = flat_index(i, j, k, strides_q)
    value = type(grad_scale)(0.0)
    cells = wp.vec2i(n[1] * n[2], n[2])
    cell = flat_index(i, j, k, cells)
    face = along(a, i, j, k)
    last = along(a, n[0], n[1], n[2])
    step = stride_along(a, cells)
    if is_open_face_flat(a, i, j, face, last, cell, step, lumen_lo, lumen_hi, flags):
        two = type(grad_scale)(2.0)
        dp = type(grad_scale)(0.0)
        if face == 0:
            dp = two * (p[cell] - lumen_pressure[0])
        elif face == last:  # the top lumen (the other walls are not open)
            dp = two * (lumen_pressure[1] - p[cell - 1])
        else:
            dp = p[cell] - p[cell - step]
        value = q_star[e] - grad_scale * dp
    if keep_mean != 0:
        q_mean[e] = type(grad_scale)(0.5) * (q[e] + value)
    q[e] = value


@wp.kernel
def divergence(
    u: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    w: wp.array(dtype=Any),
    strides: face_strides6,
    inv_h: Any,
    div: wp.array3d(dtype=Any),
):
    """Cell-centred divergence of the face velocity field (flat face arrays, ``strides`` as in
    ``pressure_rhs``)."""
    i, j, k = wp.tid()
    div[i, j, k] = inv_h * net_outflow(u, v, w, i, j, k, wp.vec2i(strides[0], strides[1]),
                                       wp.vec2i(strides[2], strides[3]), wp.vec2i(strides[4], strides[5]))


@wp.kernel
def z_plane_fluxes(w: wp.array3d(dtype=Any), planes: wp.vec3i, masks: wp.array3d(dtype=wp.int32), area: wp.float64,
                   threads: int, out: wp.array(dtype=wp.float64)):
    """out[n] += the volume flux through the z-faces of plane planes[n] where masks[n] is set, for
    n = 0, 1, 2 (float64); dim (3, threads), ``threads`` a multiple of the block size: each thread
    sums its share of a plane's faces, each block adds its threads' sums, one atomic add a block
    (one thread a face and one add each took 10 us a plane on the GPU, one block a plane 13 us)."""
    n, lane = wp.tid()
    k = along(n, planes[0], planes[1], planes[2])
    ny = masks.shape[2]
    total = wp.float64(0.0)
    for e in range(lane, masks.shape[1] * ny, threads):
        if masks[n, e / ny, e % ny] != 0:
            total += wp.float64(w[e / ny, e % ny, k]) * area
    block_total = wp.tile_sum(wp.tile(total))
    if lane % wp.block_dim() == 0:
        wp.atomic_add(out, n, block_total[0])


declare_real_overloads(momentum_predict, momentum_predict_ghost, pressure_rhs, project, divergence, z_plane_fluxes)
