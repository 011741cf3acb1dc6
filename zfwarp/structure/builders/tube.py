"""The ``tube`` builder: a straight circular tube wall, rings of points along an axis, every point
a target (a rigid wall where the targets are stiff), with springs around and along the wall
where ``spring_stiffness_dyn_cm`` is not 0 (IBAMR's default law at the built lengths). The point
of ring r, angle a is ``r * points_per_ring + a``; ``groups["inlet_ring"]`` and
``groups["outlet_ring"]`` are the rings at ``start_cm`` and ``end_cm``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zfwarp.config.parse import option
from zfwarp.structure.builders import Builder, link_spacing_cm
from zfwarp.structure.model import LAW_SPRING, StructureModel


@dataclass(frozen=True)
class TubeSettings:
    """Scene block ``[structure.tube]``: a straight tube wall of target points."""

    start_cm: tuple[float, ...] = option(doc="the axis's first end (cm)", length=3)
    end_cm: tuple[float, ...] = option(doc="the axis's other end (cm)", length=3)
    radius_cm: float = option(doc="the wall's radius (cm)", gt=0.0)
    target_stiffness_dyn_cm: float = option(doc="every point's target stiffness (dyn/cm)", gt=0.0)
    spring_stiffness_dyn_cm: float = option(0.0, doc="the wall's springs around and along it (dyn/cm); 0: no "
                                            "springs", ge=0.0)
    spacing_cm: float | None = option(None, doc="the largest distance between neighbouring points (cm); default "
                                      "half the grid's h_cm", gt=0.0)

    def __post_init__(self):
        if np.allclose(self.start_cm, self.end_cm):
            raise ValueError(f"end_cm = {list(self.end_cm)!r}: expected a point other than start_cm")


def tube_wall(start_cm, end_cm, radius_cm: float, spacing_cm: float, target_stiffness_dyn_cm: float,
              spring_stiffness_dyn_cm: float = 0.0) -> StructureModel:
    start, end = np.asarray(start_cm, dtype=float), np.asarray(end_cm, dtype=float)
    axis = end - start
    length = float(np.linalg.norm(axis))
    axis /= length
    # two unit vectors across the axis
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    around = math.ceil(2 * math.pi * radius_cm / spacing_cm)
    rings = math.ceil(length / spacing_cm) + 1
    theta = 2 * math.pi * np.arange(around) / around
    s = np.linspace(0.0, length, rings)
    points = (start + s[:, None, None] * axis + radius_cm * (np.cos(theta)[None, :, None] * u
                                                             + np.sin(theta)[None, :, None] * v)).reshape(-1, 3)
    index = np.arange(len(points)).reshape(rings, around)
    ends = np.zeros((0, 2), np.int64)
    if spring_stiffness_dyn_cm > 0:
        ends = np.concatenate([np.stack([index.ravel(), np.roll(index, -1, axis=1).ravel()], axis=1),
                               np.stack([index[:-1].ravel(), index[1:].ravel()], axis=1)])
    m, n = len(ends), len(points)
    rest = np.linalg.norm(points[ends[:, 1]] - points[ends[:, 0]], axis=1)
    return StructureModel(points, ends, np.full(m, LAW_SPRING, dtype=np.int32), rest,
                          np.full(m, spring_stiffness_dyn_cm), np.zeros(m), np.arange(n),
                          np.full(n, target_stiffness_dyn_cm), points.copy(),
                          groups={"inlet_ring": index[0], "outlet_ring": index[-1]},
                          metadata={"builder": "tube", "radius_cm": radius_cm, "length_cm": length,
                                    "points_per_ring": around, "rings": rings})


def build(scene, settings: TubeSettings):
    model = tube_wall(settings.start_cm, settings.end_cm, settings.radius_cm, link_spacing_cm(settings, scene),
                      settings.target_stiffness_dyn_cm, settings.spring_stiffness_dyn_cm)
    return model, (f"built by the tube builder: R = {settings.radius_cm:g} cm, {model.metadata['rings']} rings of "
                   f"{model.metadata['points_per_ring']} points")


BUILDER = Builder("tube", "a straight tube wall of target points", TubeSettings, build)
