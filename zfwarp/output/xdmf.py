"""fields.xmf: an XDMF description of fields.h5 that ParaView (its Xdmf3 and XDMF readers) and VisIt
open directly, written with h5py and plain XML, so a run also where pyvista is not installed leaves
a file ParaView opens while the run goes or after it stopped early.

Layout. fields.h5 keeps the solver's arrays as (s, nx, ny, nz) in C order, z varying fastest, and the
velocity on the faces. An XDMF structured mesh is read with its last index varying fastest along
ParaView's x, so those arrays would show z as x (a mirror image that the structure's .vtp would not
overlay), and faces are not cells. Each snapshot therefore also gets, in the group ``xdmf/NNNNN``,
the velocity averaged to the cell centres and the pressure transposed to (nz, ny, nx) (x fastest),
one dataset per snapshot so a reader loads only the instant it shows (an XDMF HyperSlab of the
(s, ...) datasets makes the Xdmf3 reader load every snapshot). This about doubles fields.h5.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from zfwarp.output.vtk import cell_centred_velocity

GROUP = "xdmf"
NUMBER_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}  # numpy kind -> XDMF NumberType (UInt8: "UChar")


def _snapshot_name(index: int) -> str:
    return f"{GROUP}/{index:05d}"


class XdmfFields:
    """The x-fastest copies in ``h5`` (the open fields.h5) and ``xmf`` describing them: ``add`` per
    snapshot, before the snapshot's own arrays are appended (whose flush then covers both), and
    ``write`` after. ``solid`` (nx, ny, nz) bool, the cells outside the lumen, and ``links`` (m, 2),
    the structure's links, are written once; a reopened file (a resumed run) drops the copies of
    snapshots it no longer holds."""

    def __init__(self, h5, xmf: Path, grid, solid: np.ndarray | None = None, links: np.ndarray | None = None):
        self.h5, self.xmf, self.grid = h5, Path(xmf), grid
        group = h5.require_group(GROUP)
        for name in [n for n in group if n.isdigit() and int(n) >= h5["t_s"].shape[0]]:
            del group[name]
        if solid is not None and "solid_cells" not in group:
            group.create_dataset("solid_cells", data=np.ascontiguousarray(solid.T, dtype=np.uint8))
        if links is not None and "links" not in group:
            group.create_dataset("links", data=np.asarray(links, dtype=np.int64))
        self.write()

    def add(self, index: int, u, v, w, p, points_cm=None) -> None:
        group = self.h5.require_group(_snapshot_name(index))
        velocity = cell_centred_velocity(self.grid, u, v, w).transpose(2, 1, 0, 3)
        group.create_dataset("velocity_cm_s", data=np.ascontiguousarray(velocity, dtype=np.float32))
        group.create_dataset("pressure_dyn_cm2", data=np.ascontiguousarray(np.asarray(p).T, dtype=np.float32))
        if points_cm is not None:
            group.create_dataset("points_cm", data=np.asarray(points_cm, dtype=np.float32))

    def write(self) -> None:
        """Rewrite the .xmf over every snapshot that has its copies (atomically, as the .pvd)."""
        h5, name = self.h5, Path(self.h5.filename).name
        times = h5["t_s"][()]
        snapshots = [s for s in range(len(times)) if _snapshot_name(s) in h5]
        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        fluid = ET.SubElement(domain, "Grid", Name="fluid", GridType="Collection", CollectionType="Temporal")
        structure = (ET.SubElement(domain, "Grid", Name="structure", GridType="Collection", CollectionType="Temporal")
                     if f"{GROUP}/links" in h5 else None)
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
            if f"{GROUP}/solid_cells" in h5:
                _attribute(grid, "solid", "Scalar", h5[f"{GROUP}/solid_cells"], name)
            if structure is not None and "points_cm" in group:
                links, points = h5[f"{GROUP}/links"], group["points_cm"]
                lines = _uniform_grid(structure, f"structure_{s:05d}", times[s])
                topology = ET.SubElement(lines, "Topology", TopologyType="Polyline", NodesPerElement="2",
                                         NumberOfElements=str(links.shape[0]))
                _hdf_item(topology, links, name)
                _hdf_item(ET.SubElement(lines, "Geometry", GeometryType="XYZ"), points, name)
        tmp = self.xmf.with_name(self.xmf.name + ".tmp")
        ET.indent(root)
        ET.ElementTree(root).write(tmp, xml_declaration=True, encoding="utf-8")
        os.replace(tmp, self.xmf)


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


def _attribute(grid, name: str, kind: str, dataset, file_name: str) -> None:
    _hdf_item(ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center="Cell"), dataset, file_name)
