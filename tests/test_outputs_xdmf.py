"""fields.xdmf: the XDMF description the field writer leaves beside fields.h5, read as a reader would
(xml.etree and h5py; VTK's XDMF reader where installed), on a small run with solid cells."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

SCENE = """
name = "walled_ring"
precision = "float64"
[grid]
cells = [10, 9, 8]
h_cm = 4.0e-3
origin_cm = [-0.02, -0.018, -0.014]
[fluid]
[time]
dt_s = 2.0e-6
end_time_s = 1.0e-4
[pressure_solver]
rtol = 1e-10
[boundary]
wall_outside_radius_cm = 0.0165
wall_centre_cm = [0.001, -0.002]
[boundary.inlet]
shape = "disc"
radius_cm = 0.014
pressure_mmhg = 0.5
[boundary.outlet]
shape = "disc"
radius_cm = 0.014
[output]
sample_every_steps = 2
fields_every_s = 4.0e-6
pictures = false
"""
WALL_RADIUS_CM, WALL_CENTRE_CM = 0.0165, (0.001, -0.002)
NUMPY_TYPE = {("Float", "4"): np.float32, ("Float", "8"): np.float64, ("Int", "8"): np.int64,
              ("UChar", "1"): np.uint8}


def _run(tmp_path, with_ring: bool, steps: int = 6):
    """A few steps of a pressure-driven flow in a walled box (the ring of test_stability inside it,
    pulling the fluid, with ``with_ring``); the run directory."""
    from zfwarp.config.scene import load_scene
    from zfwarp.output.writers import scene_writers
    from zfwarp.structure.body import LagrangianBody
    from zfwarp.structure.model import LAW_LINEAR
    from zfwarp.timestepping import FSIModel, Simulation

    path = tmp_path / "scene.toml"
    path.write_text(SCENE + ('[ib]\nspreading = "atomic"\n' if with_ring else ""))
    body = None
    if with_ring:
        n = 40
        theta = 2 * np.pi * np.arange(n) / n
        points = np.stack([0.01 * np.cos(theta), 0.008 * np.sin(theta), np.full(n, 0.002)], 1)
        links = np.stack([np.arange(n), np.roll(np.arange(n), -1)], 1)
        rest = 0.5 * np.linalg.norm(points[links[:, 1]] - points[links[:, 0]], axis=1)
        body = LagrangianBody(points, links, np.full(n, LAW_LINEAR), rest, np.full(n, 50.0), np.zeros(n),
                              np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))
    scene = load_scene(path)
    model = FSIModel.from_scene(scene, device="cpu", structure=body)
    out = tmp_path / "run"
    out.mkdir()
    Simulation(model, stop_step=steps, writers=scene_writers(scene, model, out, steps)).run()
    return out


def _dataset(item, out, h5):
    """The fields.h5 dataset a DataItem names, checked against the item's shape, type and precision."""
    assert item.get("Format") == "HDF"
    file_name, _, name = item.text.strip().partition(":")
    assert file_name == "fields.h5" and (out / file_name).is_file()
    data = h5[name]
    assert data.shape == tuple(int(n) for n in item.get("Dimensions").split()), name
    assert data.dtype == NUMPY_TYPE[item.get("NumberType"), item.get("Precision")], name
    return data


def _numbers(item):
    return np.array([float(x) for x in item.text.split()])


def test_fields_xdmf_describes_fields_h5_with_physical_x_y_z(tmp_path):
    from zfwarp.fluid.grid import Grid

    out = _run(tmp_path, with_ring=True)
    root = ET.parse(out / "fields.xdmf").getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    collections = {g.get("Name"): g for g in root.find("Domain").findall("Grid")}
    assert set(collections) == {"fluid", "structure"}
    assert all(c.get("GridType") == "Collection" and c.get("CollectionType") == "Temporal"
               for c in collections.values())
    with h5py.File(out / "fields.h5", "r") as h5:
        grid = Grid(tuple(int(n) for n in h5.attrs["cells"]), float(h5.attrs["h_cm"]),
                    tuple(float(x) for x in h5.attrs["origin_cm"]))
        times = h5["t_s"][()]
        fluid = collections["fluid"].findall("Grid")
        assert len(times) == len(fluid) == 3
        xdmf_times = [float(g.find("Time").get("Value")) for g in fluid]
        assert np.all(np.diff(xdmf_times) > 0) and xdmf_times == times.tolist()
        nx, ny, nz = grid.shape
        # x varies fastest in the data, so ParaView's x is the physical x: dims and geometry list z, y, x
        point = np.array([0.0043, -0.0071, 0.0029])  # x != y != z, inside the lumen
        i, j, k = ((point - grid.origin_cm) // grid.h_cm).astype(int)
        for s, g in enumerate(fluid):
            topology = g.find("Topology")
            assert topology.get("TopologyType") == "3DCoRectMesh"
            assert [int(n) for n in topology.get("Dimensions").split()] == [nz + 1, ny + 1, nx + 1]
            geometry = g.find("Geometry")
            assert geometry.get("GeometryType") == "ORIGIN_DXDYDZ"
            origin_zyx, spacing_zyx = (_numbers(geometry.find(f"DataItem[@Name='{n}']")) for n in ("Origin", "Spacing"))
            attributes = {a.get("Name"): a for a in g.findall("Attribute")}
            assert set(attributes) == {"velocity_cm_s", "pressure_dyn_cm2", "solid"}
            assert all(a.get("Center") == "Cell" for a in attributes.values())
            assert attributes["velocity_cm_s"].get("AttributeType") == "Vector"
            data = {name: _dataset(a.find("DataItem"), out, h5)[()] for name, a in attributes.items()}
            assert data["pressure_dyn_cm2"].shape == (nz, ny, nx) and data["velocity_cm_s"].shape == (nz, ny, nx, 3)

            # the cell of the known point, located through the XDMF geometry alone
            a_z, a_y, a_x = ((point[::-1] - origin_zyx) // spacing_zyx).astype(int)
            p, u, v, w = (h5[name][s] for name in ("p_dyn_cm2", "u_cm_s", "v_cm_s", "w_cm_s"))
            assert data["pressure_dyn_cm2"][a_z, a_y, a_x] == p[i, j, k]
            np.testing.assert_allclose(data["velocity_cm_s"][a_z, a_y, a_x],
                                       [0.5 * (u[i, j, k] + u[i + 1, j, k]), 0.5 * (v[i, j, k] + v[i, j + 1, k]),
                                        0.5 * (w[i, j, k] + w[i, j, k + 1])], rtol=1e-6)
            # every cell: the centre XDMF gives it lies in the grid cell whose pressure it carries
            za, ya, xa = np.meshgrid(*(np.arange(n) for n in (nz, ny, nx)), indexing="ij")
            centres = origin_zyx[::-1] + (np.stack([xa, ya, za], -1) + 0.5) * spacing_zyx[::-1]
            cells = ((centres - grid.origin_cm) // grid.h_cm).astype(int)
            assert np.array_equal(data["pressure_dyn_cm2"], p[cells[..., 0], cells[..., 1], cells[..., 2]])
        assert len(np.unique(p)) > p.size // 2  # the flow is not symmetric: a swapped mapping would show

        # the solid mask: the cells whose centre lies outside the wall radius
        x, y = grid.cell_centres(0)[:, None] - WALL_CENTRE_CM[0], grid.cell_centres(1)[None, :] - WALL_CENTRE_CM[1]
        outside = int(np.count_nonzero(x * x + y * y > WALL_RADIUS_CM ** 2)) * nz
        assert 0 < outside < grid.n_cells
        assert int(data["solid"].sum()) == int(h5["solid_cells"][()].sum()) == outside

        structure = collections["structure"].findall("Grid")
        assert [float(g.find("Time").get("Value")) for g in structure] == times.tolist()
        last = structure[-1]
        topology = last.find("Topology")
        assert topology.get("TopologyType") == "Mixed" and int(topology.get("NumberOfElements")) == 40
        # each link a polyline (XDMF's cell type 2) of 2 points; the ring has no leaflet quads
        cells = _dataset(topology.find("DataItem"), out, h5)[()].reshape(40, 4)
        assert (cells[:, :2] == 2).all()
        np.testing.assert_array_equal(cells[:, 2:], np.stack([np.arange(40), np.roll(np.arange(40), -1)], 1))
        points = _dataset(last.find("Geometry/DataItem"), out, h5)
        np.testing.assert_array_equal(points[()], h5["points_cm"][-1])


def test_vtk_reads_fields_xdmf_and_the_fluid_image_carries_the_solid_cells(tmp_path):
    """The run without a structure: export_vtk's .vti has the solid mask of the solver, and VTK's XDMF
    reader (ParaView's) puts the last snapshot's pressure at its physical cell."""
    pv = pytest.importorskip("pyvista")
    from zfwarp.output.export import export_vtk
    from zfwarp.output.vtk import read_pvd

    out = _run(tmp_path, with_ring=False)
    assert not (out / "fields.xdmf.tmp").exists() and not (out / "fields.xmf").exists()
    with h5py.File(out / "fields.h5", "r") as h5:
        p, w, solid = h5["p_dyn_cm2"][-1], h5["w_cm_s"][-1], h5["solid_cells"][()]
        cells, origin, h = h5.attrs["cells"], h5.attrs["origin_cm"], float(h5.attrs["h_cm"])
    assert export_vtk(out) == 3
    image = pv.read(out / "vtk" / read_pvd(out / "vtk" / "fluid.pvd")[-1][1])
    assert image.cell_data["solid"].dtype == np.uint8
    assert int(image.cell_data["solid"].sum()) == int(solid.sum()) > 0
    np.testing.assert_array_equal(image.cell_data["solid"], solid.ravel(order="F"))

    vtk = pytest.importorskip("vtkmodules.all")
    reader = vtk.vtkXdmfReader()
    reader.SetFileName(str(out / "fields.xdmf"))
    reader.UpdateInformation()
    reader.UpdateTimeStep(reader.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())[-1])
    read = pv.wrap(reader.GetOutputDataObject(0))
    read = read[0] if isinstance(read, pv.MultiBlock) else read
    assert tuple(read.dimensions) == tuple(int(n) + 1 for n in cells)
    np.testing.assert_allclose(read.origin, origin)
    np.testing.assert_allclose(read.spacing, h)
    point = np.array([0.0043, -0.0071, 0.0029])
    i, j, k = ((point - origin) // h).astype(int)
    cell = read.find_containing_cell(point)
    assert read.cell_data["pressure_dyn_cm2"][cell] == np.float32(p[i, j, k])
    assert read.cell_data["velocity_cm_s"][cell][2] == pytest.approx(0.5 * (w[i, j, k] + w[i, j, k + 1]), rel=1e-6)
    assert int(read.cell_data["solid"].sum()) == int(solid.sum())
