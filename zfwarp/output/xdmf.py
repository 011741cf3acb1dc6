"""fields.xdmf: an XDMF description of fields.h5 that ParaView (its Xdmf3 and XDMF readers), VisIt
and pyvista (``pyvista.read``, VTK's vtkXdmfReader) open directly, written with h5py and plain XML, so
a run also where pyvista is not installed leaves a file ParaView opens while the run goes or after it
stopped early. (Runs before this name wrote it as fields.xmf, which pyvista does not take.)

Layout. fields.h5 keeps the solver's arrays as (s, nx, ny, nz) in C order, z varying fastest, and the
velocity on the faces. An XDMF structured mesh is read with its last index varying fastest along
ParaView's x, so those arrays would show z as x (a mirror image that the structure's .vtp would not
overlay), and faces are not cells. Each snapshot therefore also gets, in the group ``xdmf/NNNNN``,
the velocity averaged to the cell centres and the pressure transposed to (nz, ny, nx) (x fastest),
one dataset per snapshot so a reader loads only the instant it shows (an XDMF HyperSlab of the
(s, ...) datasets makes the Xdmf3 reader load every snapshot). This about doubles fields.h5.

The structure is one Mixed topology: a two-point polyline per link, then a quad per cell of each
leaflet layer's (j, k) grid (``structure.model.leaflet_quads``), in the order of the .vtp files, its
cells and point data written once, its points per snapshot.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zfwarp.output.vtk import cell_centred_velocity
from zfwarp.structure.leaflets import is_valve, leaflet_quads

GROUP = "xdmf"
NUMBER_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}  # numpy kind -> XDMF NumberType (UInt8: "UChar")
XDMF_POLYLINE, XDMF_QUADRILATERAL = 2, 5  # XDMF's cell type numbers in a Mixed topology


def _snapshot_name(index: int) -> str:
    return f"{GROUP}/{index:05d}"


@dataclass
class StructureCells:
    """The structure's cells, as the .vtp has them: ``links`` (m, 2) as lines, then ``quads`` (q, 4);
    ``point_data`` (n,) and ``cell_data`` (m + q,) arrays by name."""

    links: np.ndarray
    quads: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int64))
    point_data: dict = field(default_factory=dict)
    cell_data: dict = field(default_factory=dict)

    @classmethod
    def of(cls, structure) -> "StructureCells":
        """A valve (``structure.leaflets.is_valve``): links and leaflet quads, point data ``layer``
        (0-based, -1 tube) and ``kind`` (0 leaflet, 1 tube), cell data ``direction`` (the link's, -1 a
        quad); any other structure: its links alone."""
        if not is_valve(structure):
            return cls(np.asarray(structure.link_ends))
        quads = leaflet_quads(structure)
        return cls(structure.link_ends, quads,
                   {"layer": structure.point_layer, "kind": structure.point_kind},
                   {"direction": np.concatenate([structure.link_direction, np.full(len(quads), -1)])})

    def mixed_topology(self) -> np.ndarray:
        """XDMF's Mixed connectivity: per link ``2, 2, a, b`` (polyline of two points), per quad
        ``5, a, b, c, d``."""
        lines = np.hstack([np.full((len(self.links), 2), [XDMF_POLYLINE, 2]), self.links])
        quads = np.hstack([np.full((len(self.quads), 1), XDMF_QUADRILATERAL), self.quads])
        return np.concatenate([lines.ravel(), quads.ravel()]).astype(np.int64)


class XdmfFields:
    """The x-fastest copies in ``h5`` (the open fields.h5) and ``xdmf`` describing them: ``add`` per
    snapshot, before the snapshot's own arrays are appended (whose flush then covers both), and
    ``write`` after. ``solid`` (nx, ny, nz) bool, the cells outside the lumen, and ``structure``
    (StructureCells) are written once; a reopened file (a resumed run) drops the copies of
    snapshots it no longer holds, and the fields.xmf an older version wrote beside it."""

    def __init__(self, h5, xdmf: Path, grid, solid: np.ndarray | None = None,
                 structure: StructureCells | None = None):
        self.h5, self.xdmf, self.grid = h5, Path(xdmf), grid
        group = h5.require_group(GROUP)
        for name in [n for n in group if n.isdigit() and int(n) >= h5["t_s"].shape[0]]:
            del group[name]
        if solid is not None and "solid_cells" not in group:
            group.create_dataset("solid_cells", data=np.ascontiguousarray(solid.T, dtype=np.uint8))
        if structure is not None and "structure_cells" not in group:
            group.create_dataset("structure_cells", data=structure.mixed_topology())
            group.attrs["structure_cell_count"] = len(structure.links) + len(structure.quads)
            for kind, arrays in (("point", structure.point_data), ("cell", structure.cell_data)):
                for name, values in arrays.items():
                    group.create_dataset(f"{kind}_{name}", data=np.asarray(values, dtype=np.int32))
        self.xdmf.with_suffix(".xmf").unlink(missing_ok=True)
        self.write()

    def add(self, index: int, u, v, w, p, points_cm=None) -> None:
        group = self.h5.require_group(_snapshot_name(index))
        velocity = cell_centred_velocity(self.grid, u, v, w).transpose(2, 1, 0, 3)
        group.create_dataset("velocity_cm_s", data=np.ascontiguousarray(velocity, dtype=np.float32))
        group.create_dataset("pressure_dyn_cm2", data=np.ascontiguousarray(np.asarray(p).T, dtype=np.float32))
        if points_cm is not None:
            group.create_dataset("points_cm", data=np.asarray(points_cm, dtype=np.float32))

    def write(self) -> None:
        """Rewrite the .xdmf over every snapshot that has its copies (atomically, as the .pvd)."""
        h5, name = self.h5, Path(self.h5.filename).name
        times = h5["t_s"][()]
        snapshots = [s for s in range(len(times)) if _snapshot_name(s) in h5]
        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        fluid = ET.SubElement(domain, "Grid", Name="fluid", GridType="Collection", CollectionType="Temporal")
        shared = h5[GROUP]
        structure = (ET.SubElement(domain, "Grid", Name="structure", GridType="Collection", CollectionType="Temporal")
                     if "structure_cells" in shared else None)
        # XDMF lists dimensions, origin and spacing slowest axis first: (z, y, x) for the x-fastest copies
        nx, ny, nz = self.grid.shape
        origin = " ".join(repr(float(c)) for c in self.grid.origin_cm[::-1])
        for s in snapshots:
            group = h5[_snapshot_name(s)]
            grid = _uniform_grid(fluid, f"fluid_{s:05d}", times[s])
            ET.SubElement(grid, "Topology", TopologyType="3DCoRectMesh", Dimensions=f"{nz + 1} {ny + 1} {nx + 1}")
            geometry = ET.SubElement(grid, "Geometry", GeometryType="ORIGIN_DXDYDZ")
            _xml_item(geometry, "Origin", origin)
            _xml_item(geometry, "Spacing", " ".join([repr(float(self.grid.h_cm))] * 3))
            _attribute(grid, "velocity_cm_s", "Vector", group["velocity_cm_s"], name)
            _attribute(grid, "pressure_dyn_cm2", "Scalar", group["pressure_dyn_cm2"], name)
            if "solid_cells" in shared:
                _attribute(grid, "solid", "Scalar", shared["solid_cells"], name)
            if structure is not None and "points_cm" in group:
                cells = _uniform_grid(structure, f"structure_{s:05d}", times[s])
                topology = ET.SubElement(cells, "Topology", TopologyType="Mixed",
                                         NumberOfElements=str(int(shared.attrs["structure_cell_count"])))
                _hdf_item(topology, shared["structure_cells"], name)
                _hdf_item(ET.SubElement(cells, "Geometry", GeometryType="XYZ"), group["points_cm"], name)
                for data_name in sorted(n for n in shared if n.startswith(("point_", "cell_"))):
                    kind, _, label = data_name.partition("_")
                    _attribute(cells, label, "Scalar", shared[data_name], name, "Node" if kind == "point" else "Cell")
        tmp = self.xdmf.with_name(self.xdmf.name + ".tmp")
        ET.indent(root)
        ET.ElementTree(root).write(tmp, xml_declaration=True, encoding="utf-8")
        os.replace(tmp, self.xdmf)


def _uniform_grid(collection, name: str, time_s: float):
    grid = ET.SubElement(collection, "Grid", Name=name, GridType="Uniform")
    ET.SubElement(grid, "Time", Value=repr(float(time_s)))
    return grid


def _xml_item(parent, name: str, text: str) -> None:
    item = ET.SubElement(parent, "DataItem", Name=name, Dimensions="3", NumberType="Float", Precision="8",
                         Format="XML")
    item.text = text


def _hdf_item(parent, dataset, file_name: str) -> None:
    """A DataItem of the whole ``dataset``, its shape, number type and precision as stored."""
    dtype = dataset.dtype
    number = "UChar" if dtype == np.uint8 else NUMBER_TYPES[dtype.kind]
    item = ET.SubElement(parent, "DataItem", Dimensions=" ".join(str(n) for n in dataset.shape), NumberType=number,
                         Precision=str(dtype.itemsize), Format="HDF")
    item.text = f"{file_name}:{dataset.name}"


def _attribute(grid, name: str, kind: str, dataset, file_name: str, center: str = "Cell") -> None:
    _hdf_item(ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center=center), dataset, file_name)
