"""The generic structure: every link law's kernel against its numpy twin, IBAMR's beams, model.h5
of format 2 and of format 1 (the valve's fields), the valve's attributes asked for by name, the
builders and the scene's [structure] block."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from zfwarp.config.errors import ConfigError
from zfwarp.config.scene import scene_from_dict
from zfwarp.kernels.laws import LAW_EXPONENTIAL, LAW_LINEAR, LAW_NAMES, LAW_SPRING
from zfwarp.structure.body import IBStructure, LagrangianBody
from zfwarp.structure.builders import build_structure
from zfwarp.structure.builders.membrane import (
    ellipsoid_membrane,
    enclosed_volume_cm3,
    geodesic_sphere,
    surface_area_cm2,
    triangle_edges,
)
from zfwarp.structure.builders.tube import tube_wall
from zfwarp.structure.leaflets import is_valve, require_valve
from zfwarp.structure.model import (
    FORMAT_1_VALVE_ARRAYS,
    MissingAttribute,
    StructureModel,
    check_structure,
    link_tension,
    load_h5,
    save_h5,
)


def _random_links(law: int, m: int, rng):
    points = rng.random((40, 3)) * 1e-3
    ends = rng.integers(0, 40, (m, 2))
    ends = ends[ends[:, 0] != ends[:, 1]]
    length = np.linalg.norm(points[ends[:, 1]] - points[ends[:, 0]], axis=1)
    # rest lengths around the lengths (slack and taut links); springs include zero rest lengths
    rest = length * rng.uniform(0.7, 1.3, len(ends))
    if law == LAW_SPRING:
        rest[::3] = 0.0
    n = len(ends)
    return LagrangianBody(points, ends, np.full(n, law), rest, rng.uniform(0.5, 2.0, n),
                          rng.uniform(0.0, 20.0, n) if law == LAW_EXPONENTIAL else np.zeros(n),
                          np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))


@pytest.mark.parametrize("law", sorted(LAW_NAMES))
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_each_laws_kernel_matches_its_numpy_twin(device, precision, law):
    """link_forces on the device against link_tension (the host's twin), summed per point."""
    body = _random_links(law, 120, np.random.default_rng(law))
    structure = IBStructure(body, precision, device)
    f = structure.compute_forces(structure.positions).numpy().astype(np.float64)
    x = structure.positions.numpy().astype(np.float64)  # the positions as the device holds them
    d = x[body.link_ends[:, 1]] - x[body.link_ends[:, 0]]
    length = np.linalg.norm(d, axis=1)
    tension = link_tension(body.link_law, length, body.link_rest_length_cm, body.link_kappa_dyn, body.link_eta)
    assert (tension > 0).any() and ((tension < 0).any() or law == LAW_EXPONENTIAL)
    pull = (tension / length)[:, None] * d
    expected = np.zeros_like(x)
    np.add.at(expected, body.link_ends[:, 0], pull)
    np.add.at(expected, body.link_ends[:, 1], -pull)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(f, expected, rtol=0, atol=(1e-12 if precision == "float64" else 2e-5) * scale)


def test_the_spring_law_is_hookes_and_the_twin_refuses_an_unknown_code():
    np.testing.assert_allclose(link_tension([LAW_SPRING, LAW_SPRING], [2.0, 0.5], [0.0, 1.0], [3.0, 3.0], [0.0, 0.0]),
                               [6.0, -1.5])
    np.testing.assert_allclose(link_tension([LAW_LINEAR], [2.0], [1.0], [3.0], [0.0]), [3.0])
    with pytest.raises(ValueError, match="link law codes \\[7\\]"):
        link_tension([7], [1.0], [1.0], [1.0], [0.0])


def _beam_body(curvature):
    points = np.array([[0.0, 0.0, 0.0], [1e-3, 2e-4, 0.0], [2e-3, -1e-4, 3e-4], [3e-3, 0.0, 0.0]])
    return LagrangianBody(points, np.zeros((0, 2), int), np.zeros(0, int), np.zeros(0), np.zeros(0), np.zeros(0),
                          np.zeros(0, int), np.zeros(0), np.zeros((0, 3)), np.array([[0, 1, 2], [1, 2, 3]]),
                          np.array([5.0, 2.0]), np.asarray(curvature, dtype=float))


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_beam_forces_are_ibamrs(device, precision):
    """K (X_next + X_prev - 2 X_centre - C): 2 K D on the centre, -K D on each neighbour; they sum to 0."""
    curvature = [[1e-4, 0.0, -2e-4], [0.0, 0.0, 0.0]]
    body = _beam_body(curvature)
    f = IBStructure(body, precision, device).compute_forces(IBStructure(body, precision, device).positions)
    f = f.numpy().astype(np.float64)
    x = body.points_cm
    expected = np.zeros_like(x)
    for (a, b, c), k, c0 in zip(body.beam_points, body.beam_rigidity_dyn_cm, np.asarray(curvature)):
        d = k * (x[c] + x[a] - 2 * x[b] - c0)
        expected[b] += 2 * d
        expected[a] -= d
        expected[c] -= d
    rtol = 1e-12 if precision == "float64" else 1e-5
    np.testing.assert_allclose(f, expected, rtol=rtol, atol=rtol * np.abs(expected).max())
    assert np.abs(f.sum(axis=0)).max() <= rtol * np.abs(f).max()
    # at its rest curvature a beam pulls on nothing
    x = body.points_cm
    rest = [x[2] + x[0] - 2 * x[1], x[3] + x[1] - 2 * x[2]]
    still = IBStructure(_beam_body(rest), "float64", device)
    assert np.abs(still.compute_forces(still.positions).numpy()).max() < 1e-15


def _ring_model(**extra):
    theta = 2 * np.pi * np.arange(6) / 6
    x = np.stack([np.cos(theta), np.sin(theta), np.zeros(6)], 1) * 1e-2
    ends = np.stack([np.arange(6), np.roll(np.arange(6), -1)], 1)
    return StructureModel(x, ends, np.full(6, LAW_SPRING), np.zeros(6), np.full(6, 2.0), np.zeros(6),
                          np.array([0]), np.array([3.0]), x[[0]], **extra)


def test_format_2_keeps_the_tables_beams_and_metadata(tmp_path):
    model = _ring_model(beam_points=np.array([[5, 0, 1]]), beam_rigidity_dyn_cm=np.array([4.0]),
                        beam_curvature_cm=np.array([[1e-3, 0.0, 0.0]]),
                        point_data={"label": np.arange(6) % 2}, link_data={"weight": np.linspace(0, 1, 6)},
                        groups={"top": np.array([1, 2])}, arrays={"triangles": np.array([[0, 1, 2]])},
                        metadata={"builder": "test", "radius_cm": 1e-2})
    save_h5(model, tmp_path / "model.h5")
    back = load_h5(tmp_path / "model.h5")
    for name in ("points_cm", "link_ends", "link_law", "beam_points", "beam_rigidity_dyn_cm", "beam_curvature_cm"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    for table in ("point_data", "link_data", "groups", "arrays"):
        assert set(getattr(back, table)) == set(getattr(model, table))
        for key, value in getattr(model, table).items():
            np.testing.assert_array_equal(getattr(back, table)[key], value)
    assert back.metadata == {"builder": "test", "radius_cm": 1e-2}
    assert not is_valve(back)


def test_a_format_1_valve_file_loads_with_its_fields_as_the_valves_attributes(tmp_path):
    """The layout zfwarp wrote before the generic structure: every field a top-level array."""
    n, m = 3, 2
    old = dict(points_cm=np.eye(3), point_layer=np.array([0, 0, -1]), point_jk=np.array([[0, 0], [0, 1], [-1, -1]]),
               point_kind=np.array([0, 0, 1]), point_fixed=np.array([True, False, False]),
               link_ends=np.array([[0, 1], [1, 2]]), link_law=np.array([LAW_EXPONENTIAL, LAW_LINEAR]),
               link_rest_length_cm=np.ones(m), link_kappa_dyn=np.ones(m), link_eta=np.array([20.0, 0.0]),
               link_direction=np.array([0, 3]), target_point=np.array([2]), target_stiffness_dyn_cm=np.ones(1),
               target_position_cm=np.eye(3)[[2]], loaded_points_cm=np.eye(3)[:2], loaded_jk=np.array([[0, 0], [0, 1]]))
    with h5py.File(tmp_path / "old.h5", "w") as h5:
        h5.attrs["format_version"] = 1
        for name, value in old.items():
            h5.create_dataset(name, data=value)
        h5.create_group("metadata").attrs["n_layers"] = 1
    back = load_h5(tmp_path / "old.h5")
    assert set(FORMAT_1_VALVE_ARRAYS) < set(old)
    for name, value in old.items():
        np.testing.assert_array_equal(getattr(back, name), value)
    assert back.point_data["jk"] is back.point_jk and back.link_data["direction"] is back.link_direction
    assert back.n_beams == 0 and back.metadata == {"n_layers": 1} and is_valve(back)
    check_structure(back, "old.h5")


def test_a_structure_without_the_valves_attributes_says_so_in_one_line():
    from zfwarp.analysis.mechanics import leaflet_mechanics
    from zfwarp.output.xdmf import StructureCells

    model = _ring_model(metadata={"builder": "sphere"})
    assert not hasattr(model, "point_jk")
    with pytest.raises(MissingAttribute, match=r"no point_jk \(point_data\['jk'\], which the valve builder adds\); "
                                               r"it was made by the sphere builder$"):
        model.point_jk
    for ask in (lambda: require_valve(model, "the closure"), lambda: leaflet_mechanics(model, model.points_cm)):
        with pytest.raises(ConfigError) as err:
            ask()
        assert ": for a valve only: " in str(err.value) and "sphere builder" in str(err.value) and "\n" not in str(err.value)
    cells = StructureCells.of(model)
    assert len(cells.quads) == 0 and np.array_equal(cells.links, model.link_ends)


def test_check_structure_names_a_table_of_the_wrong_length_and_an_unknown_law():
    with pytest.raises(ConfigError, match=r"^here: point_data\['label'\] has \(4,\) rows: expected n = 6$"):
        check_structure(_ring_model(point_data={"label": np.zeros(4)}), "here")
    with pytest.raises(ConfigError, match=r"^here: groups\['top'\]: expected integer indices of the 6 points$"):
        check_structure(_ring_model(groups={"top": np.array([9])}), "here")
    bad = _ring_model()
    bad.link_law = np.full(6, 9)
    with pytest.raises(ConfigError, match=r"link_law codes \[9\]: expected 0 \(exponential\), 1 \(linear\), 2 "):
        check_structure(bad, "here")


@pytest.mark.parametrize("frequency", [1, 2, 6])
def test_the_geodesic_sphere_has_ibamrs_counts_and_outward_triangles(frequency):
    points, triangles = geodesic_sphere(frequency)
    edges = triangle_edges(triangles)
    f2 = frequency ** 2
    assert (len(points), len(edges), len(triangles)) == (10 * f2 + 2, 30 * f2, 20 * f2)  # 6: 362, 1080 as ex1's
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 1.0, rtol=1e-15)
    assert 0 < enclosed_volume_cm3(points, triangles) < 4 / 3 * np.pi
    assert np.all(np.bincount(edges.ravel()) >= 5)  # a closed surface: 12 points of 5 links, the rest 6


def test_a_membrane_carries_one_tension_on_every_link_and_its_sigma():
    model = ellipsoid_membrane([1.0, 2.0, 3.0], [0.3, 0.2, 0.1], tension_dyn_cm=10.0, spacing_cm=0.05)
    tension = model.link_tension()
    length = np.linalg.norm(np.diff(model.points_cm[model.link_ends], axis=1)[:, 0], axis=1)
    assert length.max() <= 0.05 and np.all(model.link_law == LAW_SPRING) and np.all(model.link_rest_length_cm == 0)
    np.testing.assert_allclose(tension, tension[0], rtol=1e-13)
    area = surface_area_cm2(model.points_cm, model.arrays["triangles"])
    assert np.sum(tension * length) == pytest.approx(2 * 10.0 * area, rel=1e-12)
    np.testing.assert_allclose(model.points_cm.max(0) - model.points_cm.min(0), [0.6, 0.4, 0.2], rtol=1e-12)


def test_the_tube_is_rings_of_targets_at_their_points():
    wall = tube_wall([0, 0, 0], [0, 0, 1.0], 0.2, 0.1, 5.0, spring_stiffness_dyn_cm=2.0)
    around, rings = wall.metadata["points_per_ring"], wall.metadata["rings"]
    assert (around, rings) == (13, 11) and wall.n_points == around * rings == wall.n_targets
    np.testing.assert_allclose(np.hypot(*wall.points_cm[:, :2].T), 0.2, rtol=1e-14)
    np.testing.assert_array_equal(wall.target_position_cm, wall.points_cm)
    assert wall.n_links == 2 * around * rings - around and np.abs(wall.link_tension()).max() < 1e-14
    np.testing.assert_allclose(wall.points_cm[wall.groups["outlet_ring"], 2], 1.0)


SPHERE = {"name": "sphere", "grid": {"cells": [8, 8, 8], "h_cm": 1e-3}, "fluid": {}, "time": {"dt_s": 1e-6, "end_time_s": 1e-5},
          "ib": {}, "structure": {"builder": "sphere",
                                  "sphere": {"center_cm": [4e-3] * 3, "radius_cm": 2e-3, "tension_dyn_cm": 5.0}}}


def test_a_scene_chooses_its_builder_and_the_spacing_defaults_to_half_h():
    model, source = build_structure(scene_from_dict(SPHERE))
    assert model.metadata["builder"] == "sphere" and source.startswith("built by the sphere builder")
    length = np.linalg.norm(np.diff(model.points_cm[model.link_ends], axis=1)[:, 0], axis=1)
    assert 0.4e-3 < length.max() <= 0.5e-3


@pytest.mark.parametrize("change, words", [
    ({"structure": {"builder": "sphere"}},
     "[structure]: builder = 'sphere': expected a [structure.sphere] block (with center_cm, radius_cm, tension_dyn_cm)"),
    ({"structure": {**SPHERE["structure"], "builder": "tube"}},
     "[structure]: [structure.sphere] is the sphere builder's, and builder = 'tube': expected builder = 'sphere'"),
    ({"structure": {"builder": "cube"}}, "[structure] builder = 'cube': expected one of 'file', 'ibamr', 'sphere'"),
])
def test_a_structure_block_that_does_not_fit_its_builder_is_refused(change, words):
    with pytest.raises(ConfigError) as err:
        scene_from_dict({**SPHERE, **change})
    assert words in str(err.value)


def test_a_structure_needs_ib_and_is_not_also_an_ib_model_file(tmp_path):
    no_ib = scene_from_dict({k: v for k, v in SPHERE.items() if k != "ib"})
    with pytest.raises(ConfigError, match=r"\[structure\]: expected an \[ib\] block too"):
        build_structure(no_ib)
    both = scene_from_dict({**SPHERE, "ib": {"model_file": "model.h5"}})
    with pytest.raises(ConfigError, match="model_file and \\[structure\\] both name the structure"):
        build_structure(both)


def test_a_resumed_run_reads_its_own_model_file_for_any_builder_but_a_files(tmp_path):
    saved = _ring_model(metadata={"builder": "sphere"})
    save_h5(saved, tmp_path / "model.h5")
    model, source = build_structure(scene_from_dict(SPHERE), built=tmp_path / "model.h5")
    assert model.n_points == 6 and source.endswith("built by the run resumed")


def test_scenes_without_the_structure_block_keep_their_hash():
    """The hash the version before [structure] gave this scene."""
    assert scene_from_dict({"name": "pinned", "grid": {"cells": [4, 4, 4], "h_cm": 0.01}}).hash == "32836fea8595f55a"
    without = {k: v for k, v in SPHERE.items() if k != "structure"}
    assert scene_from_dict(SPHERE).hash != scene_from_dict(without).hash
