"""Immersed-boundary kernels against numpy references and exact invariants."""

import numpy as np
import pytest
import warp as wp

from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.grid import Grid
from zfwarp.structure.body import IBStructure, LagrangianBody
from zfwarp.structure.model import LAW_EXPONENTIAL, LAW_LINEAR
from zfwarp.verification.ib_problems import phi_values


def _ib4_reference(r):
    r = np.abs(r)
    inner = (3 - 2 * r + np.sqrt(np.maximum(1 + 4 * r - 4 * r * r, 0))) / 8
    outer = (5 - 2 * r - np.sqrt(np.maximum(-7 + 12 * r - 4 * r * r, 0))) / 8
    return np.where(r < 1, inner, np.where(r < 2, outer, 0.0))


def _ib5_reference(x):
    """IB_5 written independently from Bao et al.'s piecewise definition (numpy)."""
    K = (38 - np.sqrt(69)) / 60

    def core(r):
        disc = (3123 - 6840 * K + 3600 * K ** 2 - 12440 * r ** 2 + 25680 * K * r ** 2 - 12600 * K ** 2 * r ** 2
                + 8080 * r ** 4 - 8400 * K * r ** 4 - 1400 * r ** 6)
        return (136 - 40 * K - 40 * r ** 2 + np.sqrt(2) * np.sqrt(np.maximum(disc, 0))) / 280

    x = np.abs(x)
    r1, r2 = x - 1, x - 2
    return np.where(x < 0.5, core(x), np.where(
        x < 1.5, (4 - 4 * core(r1) - K - 4 * r1 + 3 * K * r1 - r1 ** 2 + r1 ** 3) / 6, np.where(
            x < 2.5, (-2 + 2 * core(r2) + 2 * K + r2 - 3 * K * r2 + 2 * r2 ** 2 - r2 ** 3) / 12, 0.0)))


def _bspline_reference(r):
    r = np.abs(r)
    return np.where(r < 1, 2 / 3 - r ** 2 + r ** 3 / 2, np.where(r < 2, (2 - r) ** 3 / 6, 0.0))


@pytest.mark.parametrize("kernel, reference", [("IB_4", _ib4_reference), ("IB_5", _ib5_reference),
                                               ("BSPLINE_3", _bspline_reference)])
def test_device_kernels_match_the_formulas(device, kernel, reference):
    r = np.linspace(-3.2, 3.2, 1281)
    np.testing.assert_allclose(phi_values(kernel, r, device), reference(r), rtol=0, atol=1e-14)


@pytest.mark.parametrize("kernel, reference", [("IB_4", _ib4_reference), ("IB_5", _ib5_reference),
                                               ("BSPLINE_3", _bspline_reference)])
def test_stored_stencils_match_the_formulas(device, kernel, reference):
    """The stencils the CPU's transfers read (``delta.point_weights``; IB_4's from one root a stencil):
    each point's first face and weights against the formula at every face's distance, to 1e-14 as
    ``test_device_kernels_match_the_formulas`` (the distances' own rounding is ~2e-15 here)."""
    grid = Grid((10, 11, 12), 1e-3, (-5e-3, -5.5e-3, 0.0))
    rng = np.random.default_rng(7)
    points = rng.uniform([-3e-3, -3e-3, 2e-3], [3e-3, 3e-3, 1e-2], size=(200, 3))
    coupling = IBCoupling(grid, kernel, device)
    stored = coupling.weigh(wp.array(points, dtype=wp.vec3d, device=device))
    starts, weights = stored.starts.numpy(), stored.weights.numpy()
    width = 5 if kernel == "IB_5" else 4
    for a in range(3):
        for axis in range(3):
            s = (points[:, axis] - grid.origin_cm[axis]) / grid.h_cm - (0.0 if axis == a else 0.5)
            faces = starts[:, a, axis][:, None] + np.arange(width)
            np.testing.assert_array_less(np.abs(s[:, None] - faces), width / 2 + 1e-12)  # the nearest faces
            np.testing.assert_allclose(weights[:, 3 * a + axis, :width], reference(s[:, None] - faces),
                                       rtol=0, atol=1e-14)
            assert np.all(weights[:, 3 * a + axis, width:] == 0.0)


def test_ib5_has_three_continuous_derivatives_at_the_joins():
    """One-sided polynomial fits on each side of |r| = 0.5, 1.5, 2.5 agree up to the third derivative."""
    for join in (0.5, 1.5, 2.5):
        left_r = join - np.linspace(1e-4, 0.04, 40)
        right_r = join + np.linspace(1e-4, 0.04, 40)
        left = np.polynomial.Polynomial.fit(left_r - join, _ib5_reference(left_r), 7)
        right = np.polynomial.Polynomial.fit(right_r - join, _ib5_reference(right_r), 7)
        for order in range(4):
            a, b = left.deriv(order)(0.0), right.deriv(order)(0.0)
            assert abs(a - b) <= 1e-4 * max(1.0, abs(a)), (join, order, a, b)
    assert _ib5_reference(np.array([2.5]))[0] == 0.0


def _two_point_body(law, rest, kappa, eta):
    points = np.array([[0.0, 0.0, 0.0], [3e-4, 4e-4, 0.0]])
    return LagrangianBody(points, np.array([[0, 1]]), np.array([law]), np.array([rest]), np.array([kappa]),
                          np.array([eta]), np.array([0]), np.array([2.0]), np.array([[1e-4, 0.0, 0.0]]))


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_link_and_target_forces_match_the_laws(device, precision):
    length = 5e-4
    for law, rest, kappa, eta, tension in [
        (LAW_EXPONENTIAL, 4e-4, 2.0, 10.0, 2.0 * np.expm1(10.0 * 0.25)),
        (LAW_EXPONENTIAL, 6e-4, 2.0, 10.0, 0.0),             # slack: no compression
        (LAW_LINEAR, 6e-4, 3.0, 0.0, 3.0 * (length / 6e-4 - 1)),  # linear: pushes in compression
    ]:
        body = _two_point_body(law, rest, kappa, eta)
        structure = IBStructure(body, precision, device)
        f = structure.compute_forces(structure.positions).numpy().astype(np.float64)
        direction = (body.points_cm[1] - body.points_cm[0]) / length
        target = 2.0 * (np.array([1e-4, 0, 0]) - body.points_cm[0])
        rtol = 1e-12 if precision == "float64" else 1e-5
        np.testing.assert_allclose(f[0], tension * direction + target, rtol=rtol, atol=1e-12)
        np.testing.assert_allclose(f[1], -tension * direction, rtol=rtol, atol=1e-12)


def test_internal_forces_sum_to_zero(device):
    rng = np.random.default_rng(2)
    points = rng.random((50, 3)) * 1e-3
    links = rng.integers(0, 50, (200, 2))
    links = links[links[:, 0] != links[:, 1]]
    m = len(links)
    body = LagrangianBody(points, links, rng.integers(0, 2, m), rng.random(m) * 5e-4 + 1e-4, rng.random(m),
                          rng.random(m) * 20, np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))
    f = IBStructure(body, "float64", device).compute_forces(IBStructure(body, "float64", device).positions)
    total = f.numpy().sum(0)
    assert np.abs(total).max() < 1e-12 * np.abs(f.numpy()).max()


def test_spread_conserves_total_force_and_interpolation_reproduces_constants(device):
    grid = Grid((10, 11, 12), 1e-3, (-5e-3, -5.5e-3, 0.0))
    rng = np.random.default_rng(4)
    points = np.array(grid.origin_cm) + (3 + rng.random((30, 3)) * (np.array(grid.shape) - 6)) * grid.h_cm
    forces = rng.standard_normal((30, 3))
    for kernel in ("IB_4", "IB_5", "BSPLINE_3"):
        coupling = IBCoupling(grid, kernel, device)
        field = [wp.zeros(grid.face_shape(a), dtype=wp.float64, device=device) for a in range(3)]
        x = wp.array(points, dtype=wp.vec3d, device=device)
        coupling.spread(x, wp.array(forces, dtype=wp.vec3d, device=device), field)
        totals = [f.numpy().sum() * grid.h_cm ** 3 for f in field]
        np.testing.assert_allclose(totals, forces.sum(0), rtol=1e-12)
        const = [wp.full(grid.face_shape(a), float(a + 1), dtype=wp.float64, device=device) for a in range(3)]
        out = wp.zeros(30, dtype=wp.vec3d, device=device)
        coupling.interpolate(x, const, out)
        np.testing.assert_allclose(out.numpy(), np.tile([1.0, 2.0, 3.0], (30, 1)), rtol=1e-13)


def test_monitor_stops_a_blown_up_run_with_the_step_time_and_a_smaller_dt():
    from zfwarp.config.errors import InstabilityError
    from zfwarp.timestepping.stability import StabilityMonitor

    monitor = StabilityMonitor(max_speed_cm_s=10.0, every=5)
    ok = [wp.full(4, 1.0, dtype=wp.float64), wp.zeros(4, dtype=wp.float64)]
    assert monitor.check(5, 1e-5, 2e-6, ok) == 1.0
    fast = [wp.full(4, 50.0, dtype=wp.float64)]
    with pytest.raises(InstabilityError, match=r"step 10, t = 2e-05 s: the largest speed 50 cm/s.*dt = 1e-06 s"):
        monitor.check(10, 2e-5, 2e-6, fast)
    nan = [wp.array([0.0, float("nan")], dtype=wp.float64)]
    with pytest.raises(InstabilityError, match="no longer finite"):
        monitor.check(15, 3e-5, 2e-6, nan)
    assert InstabilityError.exit_code == 3


@pytest.fixture(scope="module")
def coarse_valve():
    """The valve of configs/zebrafish.toml at N = 48, without the tube (a few seconds)."""
    import dataclasses
    from pathlib import Path

    from zfwarp.config.scene import load_scene
    from zfwarp.valve.build import build_valve

    scene = load_scene(Path(__file__).resolve().parent.parent / "configs" / "zebrafish.toml")
    return build_valve(dataclasses.replace(scene.valve, n_circumferential=48), None).model


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_device_forces_on_the_valve_model_match_its_own_numpy_tensions(coarse_valve, device, precision):
    """The FSI reads the valve model directly; its link and target forces on the device equal the
    model's numpy link law (StructureModel.link_tension), summed per point, at a deformed state."""
    model = coarse_valve
    body = LagrangianBody.from_model(model)
    rng = np.random.default_rng(8)
    real = np.float64 if precision == "float64" else np.float32
    # stretch some links; compare at the positions as the device holds them
    moved = (model.points_cm + 2e-5 * rng.standard_normal(model.points_cm.shape)).astype(real).astype(np.float64)
    structure = IBStructure(body, precision, device)
    structure.positions.assign(moved.astype(real))
    f = structure.compute_forces(structure.positions).numpy().astype(np.float64)
    d = moved[model.link_ends[:, 1]] - moved[model.link_ends[:, 0]]
    pull = (model.link_tension(moved) / np.linalg.norm(d, axis=1))[:, None] * d
    expected = np.zeros_like(moved)
    np.add.at(expected, model.link_ends[:, 0], pull)
    np.add.at(expected, model.link_ends[:, 1], -pull)
    np.add.at(expected, model.target_point, model.target_stiffness_dyn_cm[:, None]
              * (model.target_position_cm - moved[model.target_point]))
    scale = np.abs(expected).max()
    # float32 arithmetic on lengths of ~3 um from coordinates of ~200 um (measured: 9e-7 of the scale)
    np.testing.assert_allclose(f, expected, rtol=0, atol=(1e-11 if precision == "float64" else 1e-5) * scale)


def _interpolate_reference(grid, points, faces):
    """J u in numpy float64 with IB_5 (_ib5_reference): sum over every face of u phi phi phi; faces
    outside the grid count as 0."""
    out = np.zeros_like(points)
    for a, u in enumerate(faces):
        w = []
        for d in range(3):
            s = (points[:, d] - grid.origin_cm[d]) / grid.h_cm - (0.0 if d == a else 0.5)
            w.append(_ib5_reference(s[:, None] - np.arange(u.shape[d])[None, :]))
        out[:, a] = np.einsum("pi,pj,pk,ijk->p", *w, u)
    return out


@pytest.mark.parametrize("spreading", ["atomic", "chunked"])
def test_the_midpoint_rule_moves_the_points_by_the_mean_velocity_at_the_half_step(tmp_path, spreading):
    """X^{n+1} = X^n + dt J(X^{n+1/2}) (u^n + u^{n+1}) / 2 with X^{n+1/2} = X^n + dt/2 J(X^n) u^n, the
    interpolations in numpy from the step's own u^n and u^{n+1} (float64; a ring that pulls the fluid,
    after 3 steps, so that u^n and u^{n+1} differ)."""
    from test_stability import _ring_simulation

    sim = _ring_simulation(tmp_path, spreading=spreading)
    for _ in range(3):
        sim.step()
    grid, dt = sim.fluid.grid, sim.dt_s
    x0, u0 = sim.positions_numpy(), sim.fluid.velocity_numpy()
    sim.step()
    x1, u1 = sim.positions_numpy(), sim.fluid.velocity_numpy()
    half = x0 + 0.5 * dt * _interpolate_reference(grid, x0, u0)
    mean = [0.5 * (a + b) for a, b in zip(u0, u1)]
    expected = x0 + dt * _interpolate_reference(grid, half, mean)
    moved = np.abs(expected - x0).max()
    # u^{n+1} alone would move the points by more than the tolerance: the test tells the mean from it
    late = x0 + dt * _interpolate_reference(grid, half, u1)
    assert np.abs(late - expected).max() > 1e-6 * moved
    assert np.abs(x1 - expected).max() <= 1e-12 * moved
    np.testing.assert_allclose(sim.point_velocities_numpy(), (expected - x0) / dt, rtol=0, atol=1e-12 * moved / dt)
