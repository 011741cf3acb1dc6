"""The ``sphere`` and ``ellipsoid`` builders: a closed membrane of points on the surface, on a
geodesic triangulation, its edges springs of IBAMR's default law at rest length 0.

Each spring's constant is set so that every link carries the same tension T at the built shape,
and T so that the membrane's isotropic tension there is ``tension_dyn_cm``: sum over the links of
T L = 2 sigma A, A the triangulated surface's area (the virial of a uniform surface tension). A
sphere of radius R at rest then holds a pressure jump of Laplace's 2 sigma / R (with the fluid's
incompressibility keeping its volume); an ellipsoid is released toward a sphere. The triangles
are kept as the structure's ``arrays["triangles"]`` (outward normals).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zfwarp.config.parse import option
from zfwarp.structure.builders import Builder, link_spacing_cm
from zfwarp.structure.model import LAW_SPRING, StructureModel

# the icosahedron: 12 vertices, 20 faces with outward normals
_T = (1.0 + 5 ** 0.5) / 2.0
ICOSAHEDRON_POINTS = np.array([(-1, _T, 0), (1, _T, 0), (-1, -_T, 0), (1, -_T, 0), (0, -1, _T), (0, 1, _T),
                               (0, -1, -_T), (0, 1, -_T), (_T, 0, -1), (_T, 0, 1), (-_T, 0, -1), (-_T, 0, 1)])
ICOSAHEDRON_FACES = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
                              (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
                              (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)])


def geodesic_sphere(frequency: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit sphere's geodesic triangulation of the given frequency: each face of the icosahedron
    cut into frequency^2 triangles, its points pushed out onto the sphere. (10 f^2 + 2 points,
    20 f^2 triangles with outward normals.)"""
    f = int(frequency)
    corners = ICOSAHEDRON_POINTS / np.linalg.norm(ICOSAHEDRON_POINTS, axis=1, keepdims=True)
    index, points, triangles = {}, [], []

    def point(a, b, c, i, j):
        # a lattice point is shared by the faces that meet there: keyed by its barycentric weights
        # over the icosahedron's vertices, the same from every face
        weights = {a: f - i - j, b: i, c: j}
        key = tuple(sorted((v, w) for v, w in weights.items() if w))
        if key not in index:
            index[key] = len(points)
            p = sum(w * corners[v] for v, w in key)
            points.append(p / np.linalg.norm(p))
        return index[key]

    for a, b, c in ICOSAHEDRON_FACES:
        for i in range(f):
            for j in range(f - i):
                triangles.append((point(a, b, c, i, j), point(a, b, c, i + 1, j), point(a, b, c, i, j + 1)))
                if i + j < f - 1:
                    triangles.append((point(a, b, c, i + 1, j), point(a, b, c, i + 1, j + 1),
                                      point(a, b, c, i, j + 1)))
    return np.array(points), np.array(triangles, dtype=np.int64)


def triangle_edges(triangles: np.ndarray) -> np.ndarray:
    """(e, 2) the distinct edges of a triangulation, each once, lower index first."""
    pairs = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return np.unique(np.sort(pairs, axis=1), axis=0)


def surface_area_cm2(points: np.ndarray, triangles: np.ndarray) -> float:
    a, b, c = (points[triangles[:, k]] for k in range(3))
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def enclosed_volume_cm3(points: np.ndarray, triangles: np.ndarray) -> float:
    """The volume inside a closed triangulation with outward normals."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def ellipsoid_membrane(center_cm, semi_axes_cm, tension_dyn_cm: float, spacing_cm: float,
                       builder: str = "ellipsoid") -> StructureModel:
    """The membrane on the ellipsoid of ``semi_axes_cm`` about ``center_cm`` with links at most
    ``spacing_cm`` long, at isotropic tension ``tension_dyn_cm`` (the module's docstring)."""
    axes = np.asarray(semi_axes_cm, dtype=float)
    frequency = max(1, math.ceil(1.0515 * axes.max() / spacing_cm))  # the icosahedron's edge is 1.0515 R
    while True:
        unit, triangles = geodesic_sphere(frequency)
        points = np.asarray(center_cm, dtype=float) + unit * axes
        edges = triangle_edges(triangles)
        length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
        if length.max() <= spacing_cm:
            break
        frequency += 1
    area = surface_area_cm2(points, triangles)
    tension = 2.0 * tension_dyn_cm * area / length.sum()
    m = len(edges)
    return StructureModel(points, edges, np.full(m, LAW_SPRING, dtype=np.int32), np.zeros(m), tension / length,
                          np.zeros(m), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)),
                          arrays={"triangles": triangles},
                          metadata={"builder": builder, "frequency": frequency, "tension_dyn_cm": tension_dyn_cm,
                                    "link_tension_dyn": tension, "area_cm2": area,
                                    "semi_axes_cm": axes, "center_cm": np.asarray(center_cm, dtype=float)})


@dataclass(frozen=True)
class SphereSettings:
    """Scene block ``[structure.sphere]``: a closed spherical membrane under tension."""

    center_cm: tuple[float, ...] = option(doc="the centre (cm)", length=3)
    radius_cm: float = option(doc="the radius R (cm)", gt=0.0)
    tension_dyn_cm: float = option(doc="the membrane's isotropic tension sigma at the built shape (dyn/cm): a "
                                   "pressure jump 2 sigma / R at rest", ge=0.0)
    spacing_cm: float | None = option(None, doc="the longest link (cm); default half the grid's h_cm", gt=0.0)


@dataclass(frozen=True)
class EllipsoidSettings:
    """Scene block ``[structure.ellipsoid]``: a closed membrane on an ellipsoid, released toward a sphere."""

    center_cm: tuple[float, ...] = option(doc="the centre (cm)", length=3)
    semi_axes_cm: tuple[float, ...] = option(doc="the semi-axes along x, y and z (cm)", length=3, gt=0.0)
    tension_dyn_cm: float = option(doc="the membrane's isotropic tension sigma at the built shape (dyn/cm)",
                                   ge=0.0)
    spacing_cm: float | None = option(None, doc="the longest link (cm); default half the grid's h_cm", gt=0.0)


def build_sphere(scene, settings: SphereSettings):
    model = ellipsoid_membrane(settings.center_cm, [settings.radius_cm] * 3, settings.tension_dyn_cm,
                               link_spacing_cm(settings, scene), "sphere")
    return model, (f"built by the sphere builder: R = {settings.radius_cm:g} cm, frequency "
                   f"{model.metadata['frequency']}")


def build_ellipsoid(scene, settings: EllipsoidSettings):
    model = ellipsoid_membrane(settings.center_cm, settings.semi_axes_cm, settings.tension_dyn_cm,
                               link_spacing_cm(settings, scene))
    axes = " x ".join(f"{a:g}" for a in settings.semi_axes_cm)
    return model, f"built by the ellipsoid builder: semi-axes {axes} cm, frequency {model.metadata['frequency']}"


SPHERE = Builder("sphere", "a closed spherical membrane under tension", SphereSettings, build_sphere)
ELLIPSOID = Builder("ellipsoid", "a closed membrane on an ellipsoid", EllipsoidSettings, build_ellipsoid)
