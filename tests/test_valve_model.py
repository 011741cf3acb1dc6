"""The built structure (N = 96): counts, laws, layers, splitting, the tube, and exact HDF5 / VTP I/O."""

import math

import numpy as np
import pytest

from zfwarp.structure.model import (
    DIRECTION_CIRC,
    DIRECTION_CROSS_LAYER,
    DIRECTION_RADIAL,
    DIRECTION_TUBE,
    KIND_LEAFLET,
    KIND_TUBE,
    LAW_LINEAR,
    load_h5,
    save_h5,
    write_vtp,
)
from zfwarp.valve.build import build_valve
from zfwarp.valve.config import TubeConfig, ValveConfig
from zfwarp.valve.tube import build_tube


@pytest.fixture(scope="module")
def built():
    return build_valve(ValveConfig(n_circumferential=96), TubeConfig())


def test_solves_converge_and_the_summary_has_its_keys(built):
    s = built.summary
    assert s["residual_loaded"] < 1e-3 and s["residual_open"] < 1e-3
    for key in ("free_edge_length_um", "leaflet_height_um", "mean_tangent_modulus_circ",
                "mean_tangent_modulus_radial", "mean_stress_circ", "mean_stress_radial", "newton_iterations_loaded",
                "newton_iterations_open", "n_points", "n_links", "n_targets", "stage_times_s"):
        assert key in s
    assert s["n_points"] == built.model.n_points


def test_loaded_valve_is_closed_and_bulges_toward_the_ventricle(built):
    grid = built.x_loaded.reshape(96, 17, 3)
    centre = grid[[24, 72], -1]                       # free-edge midpoints of the two leaflets
    # without contact in the design problem the closed leaflets overlap: each free edge reaches
    # past the centre plane y = 0 into the other leaflet's half (the coaptation region)
    assert centre[0, 1] < 0.0 < centre[1, 1]
    # the circumferential fibres, which carry the load, hang down between the commissures: each
    # row's middle lies below the mean of its points a quarter leaflet to either side
    for k in range(1, 17):
        assert grid[24, k, 2] < 0.5 * (grid[12, k, 2] + grid[36, k, 2])
    # and the pressure acts on the leaflet toward the ventricle (-z) in the belly
    n = np.cross(grid[25, 8] - grid[23, 8], grid[24, 9] - grid[24, 7])
    assert -n[2] < 0.0                                # force p0 (X_u x X_v) with p0 = -p


def test_open_valve_is_open(built):
    grid = built.x_open.reshape(96, 17, 3)
    # each free edge stays in its own half, and the orifice between them is wide at the centre
    assert grid[1:48, -1, 1].min() > 0.0 > grid[49:96, -1, 1].max()
    assert grid[24, -1, 1] - grid[72, -1, 1] > 181.5e-4


def test_layers_cross_layer_springs_and_targets(built):
    m = built.model
    leaflet = m.point_kind == KIND_LEAFLET
    grid_points = (m.point_jk[:, 0] >= 0) & leaflet
    assert np.bincount(m.point_layer[grid_points]).tolist() == [96 * 17] * 3
    cross = m.link_direction == DIRECTION_CROSS_LAYER
    assert (m.link_law[cross] == LAW_LINEAR).all()
    length = np.linalg.norm(np.diff(m.points_cm[m.link_ends[cross]], axis=1)[:, 0], axis=1)
    assert np.allclose(length, 6.389e-4 / 2, rtol=1e-9)             # at rest when built
    assert np.allclose(m.link_rest_length_cm[cross], 6.389e-4 / 2)
    k_spring = m.link_kappa_dyn[cross] / m.link_rest_length_cm[cross]
    assert np.allclose(k_spring, 78.90 / 3 * (384 / 96) ** 2)
    assert np.allclose(m.link_tension()[cross], 0.0, atol=1e-12)
    # targets sit on their points in the FSI initial configuration
    assert np.array_equal(m.target_position_cm, m.points_cm[m.target_point])
    layer0_targets = m.target_point[m.point_layer[m.target_point] == 0]
    assert np.array_equal(np.sort(layer0_targets), np.flatnonzero(built.mesh.fixed))


def test_split_links_keep_the_strain_and_no_link_is_long(built):
    m = built.model
    ds = 2 * math.pi * 181.5e-4 / 96
    length = np.linalg.norm(np.diff(m.points_cm[m.link_ends], axis=1)[:, 0], axis=1)
    assert length.max() < 2 * ds
    leaflet_links = m.point_kind[m.link_ends[:, 0]] == KIND_LEAFLET
    law = built.law
    kept = law.has_law
    fibres = leaflet_links & (m.link_direction < DIRECTION_CROSS_LAYER)
    layer = m.point_layer[m.link_ends[:, 0]]
    # in layer 1 the rest lengths of the pieces add up to the original links'
    assert m.link_rest_length_cm[fibres & (layer == 0)].sum() == pytest.approx(law.rest[kept].sum(), rel=1e-12)
    # the moved layers start in layer 1's state: no link stretched beyond layer 1's range, also
    # across the commissures, where the cusps move apart
    strain = length / m.link_rest_length_cm - 1.0
    for direction in (DIRECTION_CIRC, DIRECTION_RADIAL):
        family = fibres & (m.link_direction == direction)
        first = strain[family & (layer == 0)]
        for c in (1, 2):
            assert first.min() - 1e-9 <= strain[family & (layer == c)].min()
            assert strain[family & (layer == c)].max() <= first.max() + 1e-9


def test_tube_counts_springs_and_targets(built):
    m = built.model
    tube = m.point_kind == KIND_TUBE
    n_z = math.ceil((0.0975 + 0.03) / (2 * math.pi * 181.5e-4 / 96))
    assert tube.sum() == 96 * 3 * n_z
    links = m.link_direction == DIRECTION_TUBE
    assert links.sum() == 96 * 3 * n_z + 96 * 2 * n_z + 96 * 3 * (n_z - 1)
    assert np.allclose(m.link_tension()[links], 0.0)
    assert np.isin(np.flatnonzero(tube), m.target_point).all()
    r = np.hypot(m.points_cm[tube, 0], m.points_cm[tube, 1])
    z = m.points_cm[tube, 2]
    inner = r[np.isclose(z, z.min())].min()
    assert inner == pytest.approx(181.5e-4 + 50e-4)                  # the inlet extender
    assert r[z > -0.03 + 150e-4].min() == pytest.approx(181.5e-4)


def test_full_resolution_tube_has_the_papers_point_count():
    parts = build_tube(TubeConfig(), ValveConfig())
    assert len(parts.points) == 495_360


def test_hdf5_round_trip_is_exact(built, tmp_path):
    save_h5(built.model, tmp_path / "model.h5")
    back = load_h5(tmp_path / "model.h5")
    for name in ("points_cm", "point_layer", "point_jk", "point_kind", "point_fixed", "link_ends", "link_law",
                 "link_rest_length_cm", "link_kappa_dyn", "link_eta", "link_direction", "target_point",
                 "target_stiffness_dyn_cm", "target_position_cm", "loaded_points_cm", "loaded_jk"):
        a, b = getattr(built.model, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
    assert back.metadata == built.model.metadata


def test_vtp_holds_the_points_and_links(built, tmp_path):
    pv = pytest.importorskip("pyvista")
    links = built.law.links[built.law.has_law]
    write_vtp(tmp_path / "open.vtp", built.x_open, links, {"j": built.mesh.jk[:, 0]})
    back = pv.read(tmp_path / "open.vtp")
    assert np.array_equal(back.points, built.x_open)
    assert np.array_equal(back.lines.reshape(-1, 3)[:, 1:], links)
