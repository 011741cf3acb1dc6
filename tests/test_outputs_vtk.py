"""zfwarp.output.vtk: a ParaView series of structure and fluid snapshots, read back exactly."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import pyvista as pv

from zfwarp.analysis.mechanics import leaflet_mechanics
from zfwarp.fluid.grid import Grid
from zfwarp.output.vtk import VTKSeries, fluid_image, read_pvd, structure_polydata
from zfwarp.valve.build import build_valve
from zfwarp.valve.config import ValveConfig


@pytest.fixture(scope="module")
def model():
    return build_valve(ValveConfig(n_circumferential=12), None).model


def fields(grid):
    """Face velocities equal to their face index along their own axis, so cell centres get i + 1/2."""
    nx, ny, nz = grid.shape
    u = np.broadcast_to(np.arange(nx + 1.0)[:, None, None], (nx + 1, ny, nz)).copy()
    v = np.broadcast_to(-2.0 * np.arange(ny + 1.0)[None, :, None], (nx, ny + 1, nz)).copy()
    w = np.broadcast_to(3.0 * np.arange(nz + 1.0)[None, None, :], (nx, ny, nz + 1)).copy()
    p = np.random.default_rng(1).normal(size=grid.shape)
    return u, v, w, p


def test_two_steps_round_trip(tmp_path, model):
    grid = Grid((3, 4, 5), 1e-3, (-1.5e-3, -2e-3, -1e-3))
    u, v, w, p = fields(grid)
    moved = model.points_cm * 1.01
    fluid, structure = VTKSeries(tmp_path, "fluid"), VTKSeries(tmp_path, "structure")
    for step, time_s in enumerate((0.0, 2.5e-4)):
        fluid.add(time_s, fluid_image(grid, u + step, v, w, p))
        structure.add(time_s, structure_polydata(model, model.points_cm if step == 0 else moved))

    # the collections: XML with both times and file names, in order
    root = ET.parse(tmp_path / "fluid.pvd").getroot()
    assert root.get("type") == "Collection"
    assert [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")] == \
        [(0.0, "fluid_00000.vti"), (2.5e-4, "fluid_00001.vti")]
    assert read_pvd(tmp_path / "structure.pvd") == [(0.0, "structure_00000.vtp"), (2.5e-4, "structure_00001.vtp")]
    assert not list(tmp_path.glob("*.tmp"))

    image = pv.read(tmp_path / "fluid_00001.vti")
    assert image.dimensions == (4, 5, 6)
    assert np.allclose(image.spacing, 1e-3) and np.allclose(image.origin, grid.origin_cm)
    vel = image.cell_data["velocity_cm_s"]
    # cell (i, j, k) is row i + nx (j + ny k): velocity (i + 1/2 + 1, -2 (j + 1/2), 3 (k + 1/2))
    i, j, k = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    expected = np.stack([i + 1.5, -2 * (j + 0.5), 3 * (k + 0.5)], axis=-1).reshape(-1, 3, order="F")
    assert np.array_equal(vel, expected)
    assert np.array_equal(image.cell_data["speed_cm_s"], np.linalg.norm(expected, axis=1))
    assert np.array_equal(image.cell_data["pressure_dyn_cm2"], p.ravel(order="F"))
    # the cell centres lie where the grid puts them
    centres = image.cell_centers().points
    for axis, index in enumerate((i, j, k)):
        assert np.allclose(centres[:, axis], grid.cell_centres(axis)[index.ravel(order="F")])

    poly = pv.read(tmp_path / "structure_00001.vtp")
    assert np.array_equal(poly.points, moved)
    assert np.array_equal(poly.lines.reshape(-1, 3)[:, 1:], model.link_ends)
    assert np.array_equal(poly.point_data["layer"], model.point_layer)
    assert np.array_equal(poly.point_data["jk"], model.point_jk)
    links = slice(model.n_links)  # the cells are the links, then the leaflet quads
    assert np.array_equal(poly.cell_data["direction"][links], model.link_direction)
    assert np.array_equal(poly.cell_data["tension_dyn"][links], model.link_tension(moved))
    mech = leaflet_mechanics(model, moved)
    assert np.array_equal(poly.cell_data["stretch"][links], mech["link_stretch"])
    assert np.array_equal(poly.cell_data["stress_dyn_cm2"][links], mech["link_stress_dyn_cm2"], equal_nan=True)
    assert (poly.cell_data["direction"][model.n_links:] == -1).all() and poly.n_lines == model.n_links
    grid_points = mech["grid_points"].ravel()
    assert np.array_equal(poly.point_data["modulus_circ_dyn_cm2"][grid_points], mech["modulus_circ_dyn_cm2"].ravel(),
                          equal_nan=True)
    assert np.isnan(np.delete(poly.point_data["stretch_radial"], grid_points)).all()


def test_a_series_continues_and_bad_input_is_refused(tmp_path, model):
    grid = Grid((2, 2, 2), 1.0)
    u, v, w, p = fields(grid)
    VTKSeries(tmp_path, "fluid").add(0.1, fluid_image(grid, u, v, w, p))
    resumed = VTKSeries(tmp_path, "fluid", resume=True)
    resumed.add(0.2, fluid_image(grid, u, v, w, p))
    assert read_pvd(tmp_path / "fluid.pvd") == [(0.1, "fluid_00000.vti"), (0.2, "fluid_00001.vti")]
    VTKSeries(tmp_path, "fluid").add(0.5, fluid_image(grid, u, v, w, p))        # a new run starts again
    assert read_pvd(tmp_path / "fluid.pvd") == [(0.5, "fluid_00000.vti")]
    with pytest.raises(ValueError, match="component w"):
        fluid_image(grid, u, v, w[..., :-1], p)
    with pytest.raises(TypeError, match="PolyData or ImageData"):
        resumed.add(0.3, np.zeros(3))


def test_the_leaflets_are_a_surface_of_quads_carrying_the_mechanics(tmp_path, model):
    """At the built (unloaded) state: N (K - 1) quads a layer, each the (j, k) grid's cell of one layer,
    none degenerate, with layer 0's stretch and stress on its corners. The area VTK measures (a quad's
    projection on its mean plane) is that of each layer's grid computed here from its (j, k) indices,
    and within 3% of the grid's area as triangles (which follow the warp of the quads beside the
    commissure posts: 1.4% less at N = 12); layer 0's is the tissue area the point masses use."""
    from zfwarp.structure.model import leaflet_tissue_volume_cm3

    path = VTKSeries(tmp_path, "structure").add(0.0, structure_polydata(model, model.points_cm))
    poly = pv.read(path)
    n, kk, layers = (int(model.metadata[key]) for key in ("n_circumferential", "n_radial", "n_layers"))
    quads = poly.regular_faces
    assert quads.shape == (layers * n * (kk - 1), 4) and poly.n_cells == model.n_links + len(quads)
    assert np.array_equal(poly.lines.reshape(-1, 3)[:, 1:], model.link_ends)  # the lines are kept
    layer = model.point_layer[quads]
    assert (layer == layer[:, :1]).all() and sorted(np.unique(layer)) == list(range(layers))
    jk = model.point_jk[quads]
    assert (jk >= 0).all() and (model.point_kind[quads] == 0).all()
    assert ((jk[..., 0] - jk[:, :1, 0]) % n == [0, 1, 1, 0]).all() and (jk[..., 1] - jk[:, :1, 1] == [0, 0, 1, 1]).all()

    surface = pv.PolyData(poly.points, faces=poly.faces)
    area = surface.compute_cell_sizes(length=False, volume=False).cell_data["Area"]
    normals = surface.compute_normals(cell_normals=True, point_normals=False, auto_orient_normals=False,
                                      consistent_normals=False, split_vertices=False).cell_data["Normals"]
    assert area.min() > 1e-2 * np.median(area) and np.allclose(np.linalg.norm(normals, axis=1), 1.0)

    x = model.points_cm
    for c in range(layers):
        on = (model.point_layer == c) & (model.point_jk[:, 0] >= 0) & (model.point_kind == 0)
        ids = np.flatnonzero(on)[np.lexsort(model.point_jk[on].T[::-1])]   # j-major: (N, K) grid order
        g = x[ids].reshape(n, kk, 3)
        a, b = g[:, :-1], np.roll(g, -1, axis=0)[:, :-1]
        d, e = np.roll(g, -1, axis=0)[:, 1:], g[:, 1:]
        projected = 0.5 * np.linalg.norm(np.cross(d - a, e - b), axis=-1).sum()
        triangles = 0.5 * (np.linalg.norm(np.cross(b - a, d - a), axis=-1)
                           + np.linalg.norm(np.cross(d - a, e - a), axis=-1)).sum()
        measured = area[layer[:, 0] == c].sum()
        assert measured == pytest.approx(projected, rel=1e-9) and measured == pytest.approx(triangles, rel=3e-2)
        if c == 0:
            assert leaflet_tissue_volume_cm3(model, 1.0) == pytest.approx(projected, rel=1e-9)

    mech = leaflet_mechanics(model, x)
    corners = np.unique(quads[layer[:, 0] == 0])
    assert np.array_equal(np.sort(corners), np.sort(mech["grid_points"].ravel()))
    for name in ("stretch_circ", "stress_circ_dyn_cm2", "stretch_radial", "stress_radial_dyn_cm2"):
        values = poly.point_data[name][mech["grid_points"]]
        assert np.array_equal(values, mech[name], equal_nan=True) and np.isfinite(values).mean() > 0.5, name
