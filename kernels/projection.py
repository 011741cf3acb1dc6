"""The projection: the Poisson right-hand side from div u*, and u = u* - (dt / rho) G p; the divergence.

Flat face arrays throughout (their strides in ``Box.face_strides`` and ``FaceAxes``); on the CPU the
right-hand side and the projection run a column along z a thread (``*_columns``); lumen faces
take the pressure P of their lumen half a cell away (``lumen_pressure`` = (P at the z = 0 lumen, P at
the top one), read on the device so that a captured step takes each step's pressures without being
captured again). The CG between the two: ``cg.py``, ``multigrid.py``.
"""

from typing import Any

import warp as wp

from .overloads import declare_real_overloads
from .mac import (
    Box,
    FaceAxes,
    FluidStep,
    along,
    flat,
    flat_index,
    is_open_face_flat,
    lumen_faces,
    net_outflow,
    stride_along,
)


@wp.func
def net_outflow_of(u: wp.array(dtype=Any), v: wp.array(dtype=Any), w: wp.array(dtype=Any), i: int, j: int, k: int,
                   box: Box):
    """h times the divergence at cell (i, j, k) of the flat face arrays of ``box``'s layout."""
    s = box.face_strides
    return net_outflow(u, v, w, i, j, k, wp.vec2i(s[0], s[1]), wp.vec2i(s[2], s[3]), wp.vec2i(s[4], s[5]))


@wp.kernel
def pressure_rhs(
    u: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    w: wp.array(dtype=Any),
    box: Box,
    step: FluidStep,
    lumen_pressure: wp.array(dtype=Any),
    rhs: wp.array(dtype=Any),
):
    """rhs = -div_scale * h div(u*) + 2 P on lumen faces, div_scale = rho h / dt (flat cells)."""
    i, j, k = wp.tid()
    out = -rhs.dtype(step.div_scale) * net_outflow_of(u, v, w, i, j, k, box)
    lumen = lumen_faces(i, j, k, box.n, box.lumen_lo, box.lumen_hi)
    two = rhs.dtype(2.0)
    if lumen[0] != 0:
        out = out + two * lumen_pressure[0]
    if lumen[1] != 0:
        out = out + two * lumen_pressure[1]
    rhs[flat(i, j, k, box.n)] = out


@wp.kernel
def project(
    q_star: wp.array(dtype=Any),
    axes: FaceAxes,
    box: Box,
    p: wp.array(dtype=Any),
    lumen_pressure: wp.array(dtype=Any),
    step: FluidStep,
    keep_mean: int,
    q_mean: wp.array(dtype=Any),
    q: wp.array(dtype=Any),
):
    """q = q* - grad_scale * h (G p)_a, grad_scale = dt / (rho h). With ``keep_mean`` != 0 also
    q_mean = (q_old + q) / 2, the step's mean velocity, from the q it overwrites (the midpoint rule
    interpolates it). Flat arrays: the a-faces' (``axes.strides_a``), the cells' pressure and flags."""
    i, j, k = wp.tid()
    a = axes.a
    n = box.n
    grad_scale = q.dtype(step.grad_scale)
    e = flat_index(i, j, k, axes.strides_a)
    value = q.dtype(0.0)
    cells = wp.vec2i(n[1] * n[2], n[2])
    cell = flat_index(i, j, k, cells)
    face = along(a, i, j, k)
    last = along(a, n[0], n[1], n[2])
    step_a = stride_along(a, cells)
    if is_open_face_flat(a, i, j, face, last, cell, step_a, box.lumen_lo, box.lumen_hi, box.flags_flat):
        two = q.dtype(2.0)
        dp = q.dtype(0.0)
        if face == 0:
            dp = two * (p[cell] - lumen_pressure[0])
        elif face == last:  # the top lumen (the other walls are not open)
            dp = two * (lumen_pressure[1] - p[cell - 1])
        else:
            dp = p[cell] - p[cell - step_a]
        value = q_star[e] - grad_scale * dp
    if keep_mean != 0:
        q_mean[e] = q.dtype(0.5) * (q[e] + value)
    q[e] = value


@wp.kernel
def pressure_rhs_columns(
    u: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    w: wp.array(dtype=Any),
    box: Box,
    step: FluidStep,
    lumen_pressure: wp.array(dtype=Any),
    rhs: wp.array(dtype=Any),
    depth: int,
):
    """``pressure_rhs`` on the CPU, a column of ``depth`` cells along z a thread (as
    ``momentum.momentum_predict_columns``)."""
    i, j = wp.tid()
    two = rhs.dtype(2.0)
    for k in range(depth):
        out = -rhs.dtype(step.div_scale) * net_outflow_of(u, v, w, i, j, k, box)
        lumen = lumen_faces(i, j, k, box.n, box.lumen_lo, box.lumen_hi)
        if lumen[0] != 0:
            out = out + two * lumen_pressure[0]
        if lumen[1] != 0:
            out = out + two * lumen_pressure[1]
        rhs[flat(i, j, k, box.n)] = out


@wp.kernel
def project_columns(
    q_star: wp.array(dtype=Any),
    axes: FaceAxes,
    box: Box,
    p: wp.array(dtype=Any),
    lumen_pressure: wp.array(dtype=Any),
    step: FluidStep,
    keep_mean: int,
    q_mean: wp.array(dtype=Any),
    q: wp.array(dtype=Any),
    depth: int,
):
    """``project`` on the CPU, a column of ``depth`` a-faces along z a thread (as
    ``momentum.momentum_predict_columns``)."""
    i, j = wp.tid()
    a = axes.a
    n = box.n
    grad_scale = q.dtype(step.grad_scale)
    cells = wp.vec2i(n[1] * n[2], n[2])
    last = along(a, n[0], n[1], n[2])
    step_a = stride_along(a, cells)
    two = q.dtype(2.0)
    for k in range(depth):
        e = flat_index(i, j, k, axes.strides_a)
        value = q.dtype(0.0)
        cell = flat_index(i, j, k, cells)
        face = along(a, i, j, k)
        if is_open_face_flat(a, i, j, face, last, cell, step_a, box.lumen_lo, box.lumen_hi, box.flags_flat):
            dp = q.dtype(0.0)
            if face == 0:
                dp = two * (p[cell] - lumen_pressure[0])
            elif face == last:  # the top lumen (the other walls are not open)
                dp = two * (lumen_pressure[1] - p[cell - 1])
            else:
                dp = p[cell] - p[cell - step_a]
            value = q_star[e] - grad_scale * dp
        if keep_mean != 0:
            q_mean[e] = q.dtype(0.5) * (q[e] + value)
        q[e] = value


@wp.kernel
def divergence(u: wp.array(dtype=Any), v: wp.array(dtype=Any), w: wp.array(dtype=Any), box: Box,
               step: FluidStep, div: wp.array3d(dtype=Any)):
    """Cell-centred divergence of the face velocity field (flat face arrays of ``box``'s layout)."""
    i, j, k = wp.tid()
    div[i, j, k] = div.dtype(step.inv_h) * net_outflow_of(u, v, w, i, j, k, box)


declare_real_overloads(pressure_rhs, pressure_rhs_columns, project, project_columns, divergence)
