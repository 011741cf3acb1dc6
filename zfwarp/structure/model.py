"""The FSI structure: one plain data structure of numpy arrays (CGS), with HDF5 and VTK (.vtp) I/O.

Link laws (the tension acts along the link, equal and opposite on its two ends; their codes are
the one table in ``zfwarp.kernels.laws``, plain Python that the force kernel reads too):
  LAW_EXPONENTIAL: tension = kappa (exp(eta (L/R - 1)) - 1) for L > R, else 0;
  LAW_LINEAR:      tension = kappa (L/R - 1), kappa = k_rel (dyn) = spring constant (dyn/cm) x R.
Targets pull their point toward a fixed position: F = k (X_target - X).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zfwarp.kernels.laws import LAW_EXPONENTIAL, LAW_LINEAR  # noqa: F401  (the structure format's codes)

DIRECTION_CIRC, DIRECTION_RADIAL, DIRECTION_CROSS_LAYER, DIRECTION_TUBE = 0, 1, 2, 3
KIND_LEAFLET, KIND_TUBE = 0, 1
FORMAT_VERSION = 1


@dataclass
class StructureModel:
    points_cm: np.ndarray             # (n, 3) float64: the open, p = 0 FSI initial configuration
    point_layer: np.ndarray           # (n,) int: 0-based leaflet layer, -1 for tube points
    point_jk: np.ndarray              # (n, 2) int: parameter indices (j, k), -1 where not applicable
    point_kind: np.ndarray            # (n,) int: KIND_LEAFLET or KIND_TUBE
    point_fixed: np.ndarray           # (n,) bool: Dirichlet in the construction
    link_ends: np.ndarray             # (m, 2) int
    link_law: np.ndarray              # (m,) int: LAW_EXPONENTIAL or LAW_LINEAR
    link_rest_length_cm: np.ndarray   # (m,)
    link_kappa_dyn: np.ndarray        # (m,)
    link_eta: np.ndarray              # (m,) 0 for linear links
    link_direction: np.ndarray        # (m,) int: DIRECTION_*
    target_point: np.ndarray          # (t,) int
    target_stiffness_dyn_cm: np.ndarray  # (t,)
    target_position_cm: np.ndarray    # (t, 3)
    loaded_points_cm: np.ndarray      # (N K, 3): the single-layer closed valve under p, grid order j K + k
    loaded_jk: np.ndarray             # (N K, 2)
    metadata: dict = field(default_factory=dict)   # config hash, zfwarp version, scalars

    @property
    def n_points(self) -> int:
        return len(self.points_cm)

    @property
    def n_links(self) -> int:
        return len(self.link_ends)

    @property
    def n_targets(self) -> int:
        return len(self.target_point)

    def link_tension(self, x: np.ndarray | None = None) -> np.ndarray:
        """Tension (dyn) of every link at positions x (default: the model's points)."""
        x = self.points_cm if x is None else x
        length = np.linalg.norm(x[self.link_ends[:, 1]] - x[self.link_ends[:, 0]], axis=1)
        strain = length / self.link_rest_length_cm - 1.0
        expo = self.link_kappa_dyn * np.expm1(self.link_eta * np.maximum(strain, 0.0))
        return np.where(self.link_law == LAW_LINEAR, self.link_kappa_dyn * strain, expo)


def leaflet_layer_grid(model: StructureModel, layer: int) -> np.ndarray:
    """(N, K) point ids of the (j, k) grid points of one leaflet layer."""
    jk = model.point_jk
    on = (model.point_layer == layer) & (model.point_kind == KIND_LEAFLET) & (jk[:, 0] >= 0)
    if not on.any():
        raise ValueError(f"the structure has no leaflet grid points in layer {layer}")
    ids = np.flatnonzero(on)
    n, kk = jk[ids, 0].max() + 1, jk[ids, 1].max() + 1
    if len(ids) != n * kk:
        raise ValueError(f"layer {layer}: {len(ids)} grid points do not fill an {n} x {kk} grid")
    grid = np.empty((n, kk), dtype=np.int64)
    grid[jk[ids, 0], jk[ids, 1]] = ids
    return grid


def leaflet_quads(model: StructureModel) -> np.ndarray:
    """(q, 4) point ids: the quads of every leaflet layer's (j, k) grid, (j, k), (j + 1, k), (j + 1, k + 1),
    (j, k + 1) with j periodic around the annulus, layer by layer; N (K - 1) a layer."""
    on_grid = (model.point_kind == KIND_LEAFLET) & (model.point_jk[:, 0] >= 0)
    quads = []
    for layer in np.unique(model.point_layer[on_grid]):
        grid = leaflet_layer_grid(model, layer)
        after = np.roll(grid, -1, axis=0)
        quads.append(np.stack([grid[:, :-1], after[:, :-1], after[:, 1:], grid[:, 1:]], axis=-1).reshape(-1, 4))
    return np.concatenate(quads) if quads else np.zeros((0, 4), dtype=np.int64)


def leaflet_tissue_volume_cm3(model: StructureModel, thickness_cm: float) -> float:
    """Leaflet area (the quads of layer 0's (j, k) grid at the open configuration) x thickness."""
    quads = leaflet_quads(model)
    q = quads[model.point_layer[quads[:, 0]] == 0]
    x = model.points_cm
    # half the diagonals' cross product: a warped quad's area projected on its mean plane (as VTK measures it)
    area = 0.5 * np.linalg.norm(np.cross(x[q[:, 2]] - x[q[:, 0]], x[q[:, 3]] - x[q[:, 1]]), axis=1).sum()
    return float(area) * thickness_cm


def _array_fields():
    return [f.name for f in dataclasses.fields(StructureModel) if f.name != "metadata"]


def save_h5(model: StructureModel, path: str | Path) -> None:
    import h5py
    with h5py.File(path, "w") as h5:
        h5.attrs["format_version"] = FORMAT_VERSION
        for name in _array_fields():
            h5.create_dataset(name, data=getattr(model, name), compression="gzip", compression_opts=1)
        meta = h5.create_group("metadata")
        for key, value in model.metadata.items():
            meta.attrs[key] = value


def load_h5(path: str | Path) -> StructureModel:
    import h5py
    with h5py.File(path, "r") as h5:
        arrays = {name: h5[name][()] for name in _array_fields()}
        metadata = {key: _plain(value) for key, value in h5["metadata"].attrs.items()}
    return StructureModel(**arrays, metadata=metadata)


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
