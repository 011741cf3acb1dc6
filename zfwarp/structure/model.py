"""The FSI structure: one plain data structure of numpy arrays (CGS), with HDF5 and VTK (.vtp) I/O.

Any immersed structure is points, links, targets and beams, and what its builder adds
(``zfwarp.structure.builders``):
- ``point_data`` / ``link_data``: named arrays of a row per point / per link (the valve's leaflet
  layer, (j, k) grid indices, kind and link direction are the valve builder's);
- ``groups``: named sets of point indices;
- ``arrays``: any other named arrays (the valve's loaded configuration);
- ``metadata``: numbers and strings (the builder, hashes, versions).

Link laws: their codes and formulas are the one table ``zfwarp.kernels.laws``; ``link_tension`` is
the host's twin of the force kernel's tensions (the tension acts along the link, equal and opposite
on its two ends). Targets pull their point toward a fixed position: F = k (X_target - X). A beam
(IBAMR's) of points (previous, centre, next), rigidity K and rest curvature C bends with the energy
K |X_next + X_previous - 2 X_centre - C|^2 / 2.

model.h5 format 2 keeps the arrays of the structure at the top level, the tables as groups of the
same names and ``metadata`` as the attributes of a group; format 1 (the valve's fields as top-level
arrays) is read as the same structure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.kernels.laws import LAW_EXPONENTIAL, LAW_LINEAR, LAW_NAMES, LAW_SPRING  # noqa: F401  (the format's codes)

FORMAT_VERSION = 2
TABLES = ("point_data", "link_data", "groups", "arrays")
BEAM_FIELDS = ("beam_points", "beam_rigidity_dyn_cm", "beam_curvature_cm")


class MissingAttribute(ConfigError, AttributeError):
    """A builder's attribute that this structure lacks (``hasattr`` is False for it)."""


class BuilderAttribute:
    """A builder's attribute read as an attribute of the model: ``model.point_jk`` is
    ``model.point_data["jk"]``; a structure without it raises MissingAttribute, one line."""

    def __init__(self, table: str, key: str, builder: str):
        self.table, self.key, self.builder = table, key, builder

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, model, owner=None):
        if model is None:
            return self
        try:
            return getattr(model, self.table)[self.key]
        except KeyError:
            made_by = model.metadata.get("builder")
            raise MissingAttribute(
                f"the structure has no {self.name} ({self.table}[{self.key!r}], which the {self.builder} builder "
                f"adds){f'; it was made by the {made_by} builder' if made_by else ''}") from None

    def __set__(self, model, value) -> None:
        getattr(model, self.table)[self.key] = value


@dataclass(init=False, eq=False)
class StructureModel:
    points_cm: np.ndarray                # (n, 3) float64: the FSI's initial configuration
    link_ends: np.ndarray                # (m, 2) int
    link_law: np.ndarray                 # (m,) int: a code of kernels.laws
    link_rest_length_cm: np.ndarray      # (m,)
    link_kappa_dyn: np.ndarray           # (m,) dyn; dyn/cm for LAW_SPRING
    link_eta: np.ndarray                 # (m,) 0 where the law has no eta
    target_point: np.ndarray             # (t,) int
    target_stiffness_dyn_cm: np.ndarray  # (t,)
    target_position_cm: np.ndarray       # (t, 3)
    beam_points: np.ndarray              # (b, 3) int: previous, centre, next
    beam_rigidity_dyn_cm: np.ndarray     # (b,)
    beam_curvature_cm: np.ndarray        # (b, 3)
    point_data: dict = field(default_factory=dict)
    link_data: dict = field(default_factory=dict)
    groups: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)

    # the valve builder's attributes, by the names they had as fields of format 1
    point_layer = BuilderAttribute("point_data", "layer", "valve")      # (n,) 0-based leaflet layer, -1 tube
    point_jk = BuilderAttribute("point_data", "jk", "valve")            # (n, 2) leaflet grid (j, k), -1 elsewhere
    point_kind = BuilderAttribute("point_data", "kind", "valve")        # (n,) KIND_LEAFLET or KIND_TUBE
    point_fixed = BuilderAttribute("point_data", "fixed", "valve")      # (n,) bool: Dirichlet in the construction
    link_direction = BuilderAttribute("link_data", "direction", "valve")  # (m,) DIRECTION_*
    loaded_points_cm = BuilderAttribute("arrays", "loaded_points_cm", "valve")  # (N K, 3) closed single layer
    loaded_jk = BuilderAttribute("arrays", "loaded_jk", "valve")        # (N K, 2) its grid order

    def __init__(self, points_cm, link_ends, link_law, link_rest_length_cm, link_kappa_dyn, link_eta,
                 target_point, target_stiffness_dyn_cm, target_position_cm, beam_points=None,
                 beam_rigidity_dyn_cm=None, beam_curvature_cm=None, point_data=None, link_data=None,
                 groups=None, arrays=None, metadata=None, **builder_attributes):
        """The arrays as given (unchecked: ``check_structure`` says what is wrong); the builders'
        attributes also by their names (``point_jk=...``), as format 1's fields were given."""
        self.points_cm, self.link_ends, self.link_law = points_cm, link_ends, link_law
        self.link_rest_length_cm, self.link_kappa_dyn, self.link_eta = link_rest_length_cm, link_kappa_dyn, link_eta
        self.target_point, self.target_stiffness_dyn_cm = target_point, target_stiffness_dyn_cm
        self.target_position_cm = target_position_cm
        self.beam_points = np.zeros((0, 3), np.int64) if beam_points is None else beam_points
        self.beam_rigidity_dyn_cm = np.zeros(0) if beam_rigidity_dyn_cm is None else beam_rigidity_dyn_cm
        self.beam_curvature_cm = np.zeros((0, 3)) if beam_curvature_cm is None else beam_curvature_cm
        self.point_data, self.link_data = dict(point_data or {}), dict(link_data or {})
        self.groups, self.arrays, self.metadata = dict(groups or {}), dict(arrays or {}), dict(metadata or {})
        for name, value in builder_attributes.items():
            if not isinstance(getattr(type(self), name, None), BuilderAttribute):
                raise TypeError(f"StructureModel() got an unexpected keyword argument {name!r}")
            setattr(self, name, value)

    @property
    def n_points(self) -> int:
        return len(self.points_cm)

    @property
    def n_links(self) -> int:
        return len(self.link_ends)

    @property
    def n_targets(self) -> int:
        return len(self.target_point)

    @property
    def n_beams(self) -> int:
        return len(self.beam_points)

    def link_tension(self, x: np.ndarray | None = None) -> np.ndarray:
        """Tension (dyn) of every link at positions x (default: the model's points)."""
        x = self.points_cm if x is None else x
        length = np.linalg.norm(x[self.link_ends[:, 1]] - x[self.link_ends[:, 0]], axis=1)
        return link_tension(self.link_law, length, self.link_rest_length_cm, self.link_kappa_dyn, self.link_eta)


def link_tension(law, length, rest, kappa, eta) -> np.ndarray:
    """The tension (dyn) of links of the given laws (kernels.laws) at the given lengths: the host's
    twin of the force kernel ``kernels.forces.link_forces``."""
    law, length, rest, kappa, eta = np.broadcast_arrays(*(np.asarray(a) for a in (law, length, rest, kappa, eta)))
    unknown = sorted(set(np.unique(law).tolist()) - set(LAW_NAMES))
    if unknown:
        raise ValueError(f"link law codes {unknown}: expected one of {sorted(LAW_NAMES)} (kernels/laws.py)")
    ratio = length / np.where(law == LAW_SPRING, 1.0, rest)  # a spring's rest length may be 0
    strain = ratio - 1.0
    exponential = kappa * np.expm1(eta * np.maximum(strain, 0.0))
    return np.select([law == LAW_LINEAR, law == LAW_SPRING], [kappa * strain, kappa * (length - rest)], exponential)


def structure_shapes() -> dict[str, tuple]:
    """Each array's shape: n points, m links, t targets, b beams."""
    return {"points_cm": ("n", 3), "link_ends": ("m", 2), "link_law": ("m",), "link_rest_length_cm": ("m",),
            "link_kappa_dyn": ("m",), "link_eta": ("m",), "target_point": ("t",),
            "target_stiffness_dyn_cm": ("t",), "target_position_cm": ("t", 3), "beam_points": ("b", 3),
            "beam_rigidity_dyn_cm": ("b",), "beam_curvature_cm": ("b", 3)}


def check_structure(model, where: str) -> None:
    """A ConfigError, one line beginning with ``where``, for the first array of the wrong shape or
    type, an index that is not one of the points, a law that is not one of kernels.laws, a
    position that is not finite, or a table row count that is not its points' or links'."""
    sizes = {}
    for name, shape in structure_shapes().items():
        a = np.asarray(getattr(model, name))
        if a.dtype.kind not in "biuf" or a.ndim != len(shape) or a.shape[1:] != shape[1:]:
            dims = ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "")
            raise ConfigError(f"{where}: {name} of shape {a.shape} and dtype {a.dtype}: expected numbers of "
                              f"shape ({dims})")
        if a.shape[0] != sizes.setdefault(shape[0], a.shape[0]):
            raise ConfigError(f"{where}: {name} has {a.shape[0]} rows: expected {shape[0]} = {sizes[shape[0]]}, "
                              f"as in the other arrays of shape ({shape[0]}, ...)")
    for name in ("link_ends", "target_point", "beam_points"):
        a = np.asarray(getattr(model, name))
        if a.size and (a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= sizes["n"]):
            raise ConfigError(f"{where}: {name}: expected integer indices of the {sizes['n']} points")
    unknown = sorted(set(np.unique(np.asarray(model.link_law)).tolist()) - set(LAW_NAMES))
    if unknown:
        raise ConfigError(f"{where}: link_law codes {unknown}: expected "
                          + ", ".join(f"{code} ({name})" for code, name in LAW_NAMES.items()))
    if not np.isfinite(np.asarray(model.points_cm)).all():
        raise ConfigError(f"{where}: points_cm: expected finite positions")
    for table, rows in (("point_data", "n"), ("link_data", "m")):
        for key, values in getattr(model, table, {}).items():
            if np.ndim(values) == 0 or len(values) != sizes[rows]:
                raise ConfigError(f"{where}: {table}[{key!r}] has {np.shape(values)[:1] or 'no'} rows: expected "
                                  f"{rows} = {sizes[rows]}")
    for key, ids in getattr(model, "groups", {}).items():
        ids = np.asarray(ids)
        if ids.size and (ids.dtype.kind not in "iu" or ids.min() < 0 or ids.max() >= sizes["n"]):
            raise ConfigError(f"{where}: groups[{key!r}]: expected integer indices of the {sizes['n']} points")


def save_h5(model: StructureModel, path: str | Path) -> None:
    import h5py
    with h5py.File(path, "w") as h5:
        h5.attrs["format_version"] = FORMAT_VERSION
        for name in structure_shapes():
            h5.create_dataset(name, data=getattr(model, name), compression="gzip", compression_opts=1)
        for table in TABLES:
            group = h5.create_group(table)
            for key, value in getattr(model, table).items():
                if not key or "/" in key:
                    raise ValueError(f"{table} key {key!r}: expected a name without '/'")
                group.create_dataset(key, data=value, compression="gzip", compression_opts=1)
        meta = h5.create_group("metadata")
        for key, value in model.metadata.items():
            meta.attrs[key] = value


# format 1's top-level arrays of the valve, by the model attribute each became
FORMAT_1_VALVE_ARRAYS = ("point_layer", "point_jk", "point_kind", "point_fixed", "link_direction",
                         "loaded_points_cm", "loaded_jk")


def load_h5(path: str | Path) -> StructureModel:
    """A model.h5 of format 2, or of format 1 (the valve's arrays become its attributes)."""
    import h5py
    with h5py.File(path, "r") as h5:
        version = int(h5.attrs.get("format_version", 1))
        if version > FORMAT_VERSION:
            raise ValueError(f"format version {version}: this zfwarp reads versions up to {FORMAT_VERSION}")
        arrays = {name: h5[name][()] for name in structure_shapes() if name not in BEAM_FIELDS or name in h5}
        tables = {table: {key: h5[table][key][()] for key in h5[table]} for table in TABLES if table in h5}
        metadata = {key: _plain(value) for key, value in h5["metadata"].attrs.items()}
        valve = {name: h5[name][()] for name in FORMAT_1_VALVE_ARRAYS if version == 1 and name in h5}
    return StructureModel(**arrays, **tables, metadata=metadata, **valve)


def read_model(path: str | Path, where: str) -> StructureModel:
    """A structure model file, checked (``check_structure``); a missing or malformed file is a
    one-line ConfigError beginning with ``where`` and naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{where}: no such file (zfwarp build-valve and zfwarp import-ibamr write one)")
    try:
        model = load_h5(path)
    except (OSError, KeyError, TypeError, ValueError) as err:
        reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise ConfigError(f"{where}: not a zfwarp structure model ({reason})") from None
    check_structure(model, where)
    return model


def _plain(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_vtp(path: str | Path, points: np.ndarray, links: np.ndarray, point_data=None, cell_data=None) -> None:
    """Points and links as a PolyData of lines, readable by ParaView."""
    import pyvista as pv
    lines = np.hstack([np.full((len(links), 1), 2), links]).astype(np.int64).ravel()
    mesh = pv.PolyData(np.asarray(points, dtype=float), lines=lines)
    for name, values in (point_data or {}).items():
        mesh.point_data[name] = values
    for name, values in (cell_data or {}).items():
        mesh.cell_data[name] = values
    mesh.save(str(path))


# the valve's names, where they were before the valve builder's own module (``leaflets``) held them
from zfwarp.structure.leaflets import (  # noqa: E402, F401
    DIRECTION_CIRC,
    DIRECTION_CROSS_LAYER,
    DIRECTION_RADIAL,
    DIRECTION_TUBE,
    KIND_LEAFLET,
    KIND_TUBE,
    leaflet_layer_grid,
    leaflet_quads,
    leaflet_tissue_volume_cm3,
)
