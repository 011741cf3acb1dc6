"""ParaView time series: one .vtp (structure) or .vti (fluid) file per snapshot and a .pvd collection
over them, rewritten after every snapshot so a run that stops early still opens in ParaView."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from zfwarp.analysis.mechanics import leaflet_mechanics
from zfwarp.structure.leaflets import is_valve, leaflet_quads

MECHANICS_POINT_FIELDS = ("stretch_circ", "stretch_radial", "stress_circ_dyn_cm2", "stress_radial_dyn_cm2",
                          "modulus_circ_dyn_cm2", "modulus_radial_dyn_cm2")


class VTKSeries:
    """``directory/name_00000.vtp`` (or .vti) per ``add`` and ``directory/name.pvd`` listing them with times.

    With ``resume``, an existing ``name.pvd`` is continued (a resumed run appends to its series);
    otherwise the series starts again at file 0.
    """

    def __init__(self, directory: str | Path, name: str, resume: bool = False):
        self.directory, self.name = Path(directory), name
        self.directory.mkdir(parents=True, exist_ok=True)
        self.pvd = self.directory / f"{name}.pvd"
        self.entries = read_pvd(self.pvd) if resume and self.pvd.exists() else []

    def add(self, time_s: float, dataset) -> Path:
        import pyvista as pv
        ext = {pv.PolyData: ".vtp", pv.ImageData: ".vti"}.get(type(dataset))
        if ext is None:
            raise TypeError(f"VTKSeries.add: expected a pyvista PolyData or ImageData, got {type(dataset).__name__}")
        path = self.directory / f"{self.name}_{len(self.entries):05d}{ext}"
        dataset.save(str(path))
        self.entries.append((float(time_s), path.name))
        self._write_pvd()
        return path

    def _write_pvd(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        collection = ET.SubElement(root, "Collection")
        for time_s, file in self.entries:
            ET.SubElement(collection, "DataSet", timestep=repr(time_s), group="", part="0", file=file)
        tmp = self.pvd.with_name(self.pvd.name + ".tmp")
        ET.ElementTree(root).write(tmp, xml_declaration=True, encoding="utf-8")
        os.replace(tmp, self.pvd)


def read_pvd(path: str | Path) -> list[tuple[float, str]]:
    """(time, file name relative to the .pvd) of every snapshot of a collection, in file order."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def structure_polydata(model, positions_cm: np.ndarray, layer: int = 0, thickness_cm: float | None = None):
    """The structure's links as lines and the leaflet layers' (j, k) grids as quads (``leaflet_quads``:
    N (K - 1) a layer, j periodic) at the given positions (cm).

    A structure that is not a valve (``structure.leaflets.is_valve``) is its links as lines, then its
    ``arrays["triangles"]`` where it has them, with its numeric ``point_data`` as point data and its
    links' ``link_data`` and tension_dyn as cell data (NaN on the triangles).

    Point data: layer, kind, jk (the leaflet grid indices, -1 elsewhere) and the leaflet mechanics of
    ``layer`` per grid point (NaN elsewhere and where undefined). Cell data per link: direction, tension_dyn,
    stretch (L / R), stress_dyn_cm2 and modulus_dyn_cm2 (NaN off the fibres of ``layer``), and per quad
    the same arrays as NaN (direction -1), since VTK keeps one cell-data array over lines and polygons.
    """
    import pyvista as pv
    x = np.asarray(positions_cm, dtype=float)
    if not is_valve(model):
        return _links_polydata(model, x)
    mech = leaflet_mechanics(model, x, layer=layer, thickness_cm=thickness_cm)
    lines = np.hstack([np.full((model.n_links, 1), 2), model.link_ends]).astype(np.int64).ravel()
    quads = leaflet_quads(model)
    faces = np.hstack([np.full((len(quads), 1), 4), quads]).astype(np.int64).ravel()
    mesh = pv.PolyData(x, lines=lines, faces=faces)
    mesh.point_data["layer"] = model.point_layer
    mesh.point_data["kind"] = model.point_kind
    mesh.point_data["jk"] = model.point_jk
    for name in MECHANICS_POINT_FIELDS:
        values = np.full(model.n_points, np.nan)
        values[mech["grid_points"].ravel()] = mech[name].ravel()
        mesh.point_data[name] = values
    # VTK numbers a PolyData's cells lines first, then polygons
    no_quads = np.full(len(quads), np.nan)
    mesh.cell_data["direction"] = np.concatenate([model.link_direction, np.full(len(quads), -1)])
    mesh.cell_data["tension_dyn"] = np.concatenate([model.link_tension(x), no_quads])
    mesh.cell_data["stretch"] = np.concatenate([mech["link_stretch"], no_quads])
    mesh.cell_data["stress_dyn_cm2"] = np.concatenate([mech["link_stress_dyn_cm2"], no_quads])
    mesh.cell_data["modulus_dyn_cm2"] = np.concatenate([mech["link_modulus_dyn_cm2"], no_quads])
    return mesh


def _links_polydata(model, x: np.ndarray):
    import pyvista as pv
    lines = np.hstack([np.full((model.n_links, 1), 2), model.link_ends]).astype(np.int64).ravel()
    triangles = np.asarray(getattr(model, "arrays", {}).get("triangles", np.zeros((0, 3), np.int64)))
    faces = np.hstack([np.full((len(triangles), 1), 3), triangles]).astype(np.int64).ravel()
    mesh = pv.PolyData(x, lines=lines, faces=faces)
    for name, values in getattr(model, "point_data", {}).items():
        if np.asarray(values).dtype.kind in "biuf":
            mesh.point_data[name] = np.asarray(values)
    no_triangles = np.full(len(triangles), np.nan)
    cells = {**{k: v for k, v in getattr(model, "link_data", {}).items() if np.asarray(v).ndim == 1},
             "tension_dyn": model.link_tension(x)}
    for name, values in cells.items():
        if np.asarray(values).dtype.kind in "biuf":
            mesh.cell_data[name] = np.concatenate([np.asarray(values, dtype=float), no_triangles])
    return mesh


def cell_centred_velocity(grid, u, v, w) -> np.ndarray:
    """(nx, ny, nz, 3) velocity at the cell centres: the mean of each component's two faces."""
    for axis, face in enumerate((u, v, w)):
        if face.shape != grid.face_shape(axis):
            raise ValueError(f"velocity component {'uvw'[axis]}: shape {face.shape}, expected {grid.face_shape(axis)}")
    return np.stack([0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1]), 0.5 * (w[..., 1:] + w[..., :-1])],
                    axis=-1)


def fluid_image(grid, u, v, w, p, solid=None):
    """The fluid as ImageData over the grid's cells: cell data velocity_cm_s (faces averaged to the
    centres), speed_cm_s and pressure_dyn_cm2, and with ``solid`` ((nx, ny, nz), nonzero outside the
    lumen) the uint8 mask solid (1 solid, 0 fluid)."""
    import pyvista as pv
    if p.shape != grid.shape:
        raise ValueError(f"pressure: shape {p.shape}, expected {grid.shape}")
    velocity = cell_centred_velocity(grid, u, v, w)
    image = pv.ImageData(dimensions=tuple(n + 1 for n in grid.shape), spacing=(grid.h_cm,) * 3,
                         origin=tuple(grid.origin_cm))
    # VTK orders cells with x fastest: Fortran order of the (i, j, k) arrays
    image.cell_data["velocity_cm_s"] = velocity.reshape(-1, 3, order="F")
    image.cell_data["speed_cm_s"] = np.linalg.norm(velocity, axis=-1).ravel(order="F")
    image.cell_data["pressure_dyn_cm2"] = np.asarray(p, dtype=float).ravel(order="F")
    if solid is not None:
        if np.shape(solid) != grid.shape:
            raise ValueError(f"solid: shape {np.shape(solid)}, expected {grid.shape}")
        image.cell_data["solid"] = (np.asarray(solid) != 0).astype(np.uint8).ravel(order="F")
    return image
