"""Lagrangian bodies on the device: a structure's points, links and targets, and the elastic
force they exert (``IBStructure.compute_forces``, IBAMR's force generator)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from zfwarp.config.device import RecordedLaunches, real_types
from zfwarp.config.errors import ConfigError
from zfwarp.kernels import forces as force_kernels
from zfwarp.structure.model import load_h5


def load_body(path: str | Path) -> LagrangianBody:
    """Read a structure model file; a missing or malformed file is a one-line ConfigError naming the
    array that is wrong and what was expected."""
    path = Path(path)
    where = f"[ib] model_file = {str(path)!r}"
    if not path.is_file():
        raise ConfigError(f"{where}: no such file (python -m zfwarp.build_valve writes one)")
    try:
        body = LagrangianBody.from_model(load_h5(path))
    except (OSError, KeyError, TypeError, ValueError) as err:
        reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise ConfigError(f"{where}: not a zfwarp structure model ({reason})") from None
    # n points, m links, t targets: each count is set by the first array of its kind
    shapes = {"points_cm": ("n", 3), "link_ends": ("m", 2), "link_law": ("m",), "link_rest_length_cm": ("m",),
              "link_kappa_dyn": ("m",), "link_eta": ("m",), "target_point": ("t",),
              "target_stiffness_dyn_cm": ("t",), "target_position_cm": ("t", 3)}
    sizes = {}
    for name, shape in shapes.items():
        a = getattr(body, name)
        if a.dtype.kind not in "biuf" or a.ndim != len(shape) or a.shape[1:] != shape[1:]:
            dims = ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "")
            raise ConfigError(f"{where}: {name} of shape {a.shape} and dtype {a.dtype}: expected numbers of "
                              f"shape ({dims})")
        if a.shape[0] != sizes.setdefault(shape[0], a.shape[0]):
            raise ConfigError(f"{where}: {name} has {a.shape[0]} rows: expected {shape[0]} = {sizes[shape[0]]}, "
                              f"as in the other arrays of shape ({shape[0]}, ...)")
    for name in ("link_ends", "target_point"):
        a = getattr(body, name)
        if a.size and (a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= sizes["n"]):
            raise ConfigError(f"{where}: {name}: expected integer indices of the {sizes['n']} points")
    if not np.isfinite(body.points_cm).all():
        raise ConfigError(f"{where}: points_cm: expected finite positions")
    return body


@dataclass
class LagrangianBody:
    """The part of a structure model the FSI needs (CGS). ``zfwarp.valve``'s StructureModel has
    the same fields; tests build small bodies (rings, cylinders, tubes) directly."""

    points_cm: np.ndarray                 # (n, 3)
    link_ends: np.ndarray                 # (m, 2) int
    link_law: np.ndarray                  # (m,) LAW_EXPONENTIAL or LAW_LINEAR
    link_rest_length_cm: np.ndarray       # (m,)
    link_kappa_dyn: np.ndarray            # (m,)
    link_eta: np.ndarray                  # (m,)
    target_point: np.ndarray              # (t,) int
    target_stiffness_dyn_cm: np.ndarray   # (t,)
    target_position_cm: np.ndarray        # (t, 3)

    @classmethod
    def from_model(cls, model) -> "LagrangianBody":
        """Take the FSI fields of any model that has them (e.g. zfwarp.valve's StructureModel)."""
        return cls(**{f.name: np.asarray(getattr(model, f.name)) for f in dataclasses.fields(cls)})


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
        return self.forces
