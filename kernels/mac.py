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
CG that solves it (``cg.py``); ``projection.pressure_rhs`` puts the 2 P terms on the right-hand side.

Kernels: ``momentum.py`` (the predictor), ``projection.py`` (the Poisson right-hand side, the
projection, the divergence), ``fluxes.py``. Every kernel is generic over float32 / float64 (``Any``);
the step's scalars reach them in float64 (``FluidStep``) and each kernel rounds them to its arrays'
precision. This module holds what they share: the grid's geometry and the structs the host fills.
"""

from typing import Any

import warp as wp

from . import overloads  # noqa: F401  (Warp's options)

FLUID = 1
NEAR_SOLID = 2
face_strides6 = wp.types.vector(length=6, dtype=wp.int32)  # (i, j) strides of the u, v, w face arrays


@wp.struct
class Box:
    """The cells and their boundaries as the fluid kernels see them, filled once by the host."""

    n: wp.vec3i                           # cells along x, y, z
    face_strides: face_strides6           # the (i, j) strides of the flat u, v and w face arrays
    flags: wp.array3d(dtype=wp.uint8)     # per cell: FLUID, NEAR_SOLID
    flags_flat: wp.array(dtype=wp.uint8)  # the same cells, flat
    lumen_lo: wp.array2d(dtype=wp.int32)  # per (i, j): 1 where the z = 0 face is a lumen face
    lumen_hi: wp.array2d(dtype=wp.int32)  # the same for the top face
    damped: int                           # 1 where the momentum kernels read a damping array


@wp.struct
class FaceAxes:
    """One velocity component's faces: its axis a, the other two (b < c), and the (i, j) strides of
    the flat a-, b- and c-face arrays."""

    a: int
    b: int
    c: int
    strides_a: wp.vec2i
    strides_b: wp.vec2i
    strides_c: wp.vec2i


@wp.struct
class FluidStep:
    """The step's scalars, in float64; the host sets them when dt or the advection weights change."""

    dt: wp.float64                        # s
    inv_h: wp.float64                     # 1/cm
    nu: wp.float64                        # kinematic viscosity, cm^2/s
    inv_rho: wp.float64                   # cm^3/g
    adv_new_weight: wp.float64            # Adams-Bashforth 2: 1.5 (1 at the first step, 0 without advection)
    adv_old_weight: wp.float64            # -0.5 (0 at the first step)
    div_scale: wp.float64                 # rho h / dt: the Poisson right-hand side's scale
    grad_scale: wp.float64                # dt / (rho h): the projection's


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
