"""Lagrangian bodies on the device: a structure's points, links, targets and beams, and the elastic
force they exert (``IBStructure.compute_forces``, IBAMR's force generator)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import warp as wp

from zfwarp.config.device import RecordedLaunches, real_types
from zfwarp.kernels import forces as force_kernels
from zfwarp.structure.model import read_model


def load_body(path: str | Path) -> LagrangianBody:
    """Read a structure model file; a missing or malformed file is a one-line ConfigError naming the
    array that is wrong and what was expected."""
    return LagrangianBody.from_model(read_model(path, f"[ib] model_file = {str(Path(path))!r}"))


@dataclass
class LagrangianBody:
    """The part of a structure model the FSI needs (CGS): a StructureModel has the same fields and
    more; tests build small bodies (rings, cylinders, tubes) directly."""

    points_cm: np.ndarray                 # (n, 3)
    link_ends: np.ndarray                 # (m, 2) int
    link_law: np.ndarray                  # (m,) a code of kernels.laws
    link_rest_length_cm: np.ndarray       # (m,)
    link_kappa_dyn: np.ndarray            # (m,)
    link_eta: np.ndarray                  # (m,)
    target_point: np.ndarray              # (t,) int
    target_stiffness_dyn_cm: np.ndarray   # (t,)
    target_position_cm: np.ndarray        # (t, 3)
    beam_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))  # (b, 3) int
    beam_rigidity_dyn_cm: np.ndarray = field(default_factory=lambda: np.zeros(0))        # (b,)
    beam_curvature_cm: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))      # (b, 3)

    @classmethod
    def from_model(cls, model) -> "LagrangianBody":
        """Take the FSI fields of any model that has them (a StructureModel; one without beams has none)."""
        return cls(**{f.name: np.asarray(getattr(model, f.name)) for f in dataclasses.fields(cls)
                      if hasattr(model, f.name)})


class IBStructure:
    """Device arrays of one Lagrangian body: positions, forces, and its links and targets."""

    def __init__(self, body: LagrangianBody, precision: str, device: str):
        self.device = device
        self.real, np_real = real_types(precision)
        self.vec = wp.vec3d if self.real == wp.float64 else wp.vec3f
        arr = lambda a, dtype: wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)  # noqa: E731
        n = len(body.points_cm)
        self.n_points = n
        self.positions = arr(body.points_cm.astype(np_real), self.vec)
        self.forces = wp.zeros(n, dtype=self.vec, device=device)
        self.link_ends = arr(body.link_ends.astype(np.int32), wp.vec2i)
        self.link_law = arr(body.link_law.astype(np.int32), wp.int32)
        self.link_rest = arr(body.link_rest_length_cm.astype(np_real), self.real)
        self.link_kappa = arr(body.link_kappa_dyn.astype(np_real), self.real)
        self.link_eta = arr(body.link_eta.astype(np_real), self.real)
        self.target_point = arr(body.target_point.astype(np.int32), wp.int32)
        self.target_stiffness = arr(body.target_stiffness_dyn_cm.astype(np_real), self.real)
        self.target_position = arr(np.asarray(body.target_position_cm, dtype=np_real).reshape(-1, 3), self.vec)
        self.beam_points = arr(np.asarray(body.beam_points).astype(np.int32).reshape(-1, 3), wp.vec3i)
        self.beam_rigidity = arr(np.asarray(body.beam_rigidity_dyn_cm, dtype=np_real), self.real)
        self.beam_curvature = arr(np.asarray(body.beam_curvature_cm, dtype=np_real).reshape(-1, 3), self.vec)
        self.launches = RecordedLaunches(device)

    def new_points(self) -> wp.array:
        return wp.zeros(self.n_points, dtype=self.vec, device=self.device)

    def compute_forces(self, positions: wp.array) -> wp.array:
        """Elastic force (dyn) on every point at ``positions``; returns ``self.forces``."""
        self.forces.zero_()
        if self.link_ends.shape[0]:
            self.launches.launch(force_kernels.link_forces, self.link_ends.shape[0],
                                 [positions, self.link_ends, self.link_law, self.link_rest, self.link_kappa,
                                  self.link_eta, self.forces])
        if self.target_point.shape[0]:
            self.launches.launch(force_kernels.target_forces, self.target_point.shape[0],
                                 [positions, self.target_point, self.target_stiffness, self.target_position,
                                  self.forces])
        if self.beam_points.shape[0]:
            self.launches.launch(force_kernels.beam_forces, self.beam_points.shape[0],
                                 [positions, self.beam_points, self.beam_rigidity, self.beam_curvature, self.forces])
        return self.forces
