"""Elastic forces on the Lagrangian points, and the points' update.

Links pull along themselves, equal and opposite on their two ends, by the laws of ``laws.py``;
targets pull their point toward a fixed position, F = k (X_target - X); beams (IBAMR's) bend a
point against its two neighbours.
"""

from typing import Any

import warp as wp

from .overloads import declare_point_overloads
from .laws import LAW_EXPONENTIAL, LAW_SPRING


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
    LAW_SPRING:      T = kappa (L - R) (R may be 0: the strain above is then not used).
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
    if law[e] == LAW_SPRING:
        tension = kappa[e] * (length - rest_length[e])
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
def beam_forces(
    points: wp.array(dtype=Any),
    beams: wp.array(dtype=wp.vec3i),
    rigidity: wp.array(dtype=Any),
    curvature: wp.array(dtype=Any),
    forces: wp.array(dtype=Any),
):
    """IBAMR's beam on each (previous, centre, next) triple of points: with
    D = X_next + X_previous - 2 X_centre - C (C the rest curvature), the centre gets 2 K D and each
    neighbour -K D, the forces of the energy K |D|^2 / 2; one thread per beam."""
    b = wp.tid()
    centre = beams[b][1]
    k = rigidity[b]
    d = (points[beams[b][2]] + points[beams[b][0]] - points[centre] * type(k)(2.0) - curvature[b]) * k
    wp.atomic_add(forces, centre, d * type(k)(2.0))
    wp.atomic_sub(forces, beams[b][0], d)
    wp.atomic_sub(forces, beams[b][2], d)


@wp.kernel
def axpy_points(x: wp.array(dtype=Any), y: wp.array(dtype=Any), a: Any, out: wp.array(dtype=Any)):
    """out = x + a y for arrays of 3-vectors (point updates)."""
    i = wp.tid()
    out[i] = x[i] + y[i] * a

declare_point_overloads(link_forces, "points", "forces")
declare_point_overloads(target_forces, "points", "target_position", "forces")
declare_point_overloads(beam_forces, "points", "curvature", "forces")
declare_point_overloads(axpy_points, "x", "y", "out")
