"""Single kernels against numpy / scipy references."""

import numpy as np
import pytest
import warp as wp

from zfwarp.fluid.boundary import FluidBoundary, lumen_mask
from zfwarp.fluid.config import LumenConfig, PressureSolverConfig
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.poisson import PressureSolver
from zfwarp.fluid.solver import FluidSolver
from zfwarp.verification.fluid_problems import reference_pressure_matrix

GRID = Grid((6, 7, 9), 2.0e-3, (-6.0e-3, -7.0e-3, 0.0))


def _lumens():
    disc = lumen_mask(GRID, LumenConfig(shape="disc", radius_cm=5.0e-3))
    return disc, np.ones(GRID.shape[:2], bool)


def test_disc_lumen_is_the_cells_inside_the_circle():
    disc, _ = _lumens()
    x, y = GRID.cell_centres(0), GRID.cell_centres(1)
    inside = np.hypot(*np.meshgrid(x, y, indexing="ij")) <= 5.0e-3
    assert np.array_equal(disc, inside) and 0 < disc.sum() < disc.size


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_pressure_operator_matches_scipy_assembly(device, precision):
    lo, hi = _lumens()
    real = wp.float64 if precision == "float64" else wp.float32
    x = np.random.default_rng(0).standard_normal(GRID.n_cells)
    out = wp.zeros(GRID.n_cells, dtype=real, device=device)
    # the operator the CG solves with: its per-cell stencil codes and its stencil
    solver = PressureSolver(GRID, wp.array(lo.astype(np.int32), dtype=wp.int32, device=device),
                            wp.array(hi.astype(np.int32), dtype=wp.int32, device=device), real, device,
                            rtol=1e-6)
    solver.apply(wp.array(x, dtype=real, device=device), out)
    expected = reference_pressure_matrix(GRID.shape, lo, hi) @ x
    tol = 1e-12 if precision == "float64" else 1e-5
    np.testing.assert_allclose(out.numpy(), expected, rtol=0, atol=tol * np.abs(expected).max())


def test_divergence_matches_numpy(device):
    lo, hi = _lumens()
    solver = FluidSolver(GRID, FluidBoundary(lo, hi), 1.0, 0.04, "float64", device, PressureSolverConfig())
    rng = np.random.default_rng(1)
    fields = [rng.standard_normal(GRID.face_shape(a)) for a in range(3)]
    for q, f in zip(solver.state.velocity, fields):
        q.assign(f)
    expected = (np.diff(fields[0], axis=0) + np.diff(fields[1], axis=1) + np.diff(fields[2], axis=2)) / GRID.h_cm
    np.testing.assert_allclose(solver.divergence_numpy(), expected, rtol=1e-12, atol=1e-9)


def test_force_on_fluid_at_rest_gives_dt_f_over_rho_before_projection(device):
    """With u = 0 the predictor is u* = dt f / rho on open faces and 0 on walls (checked via the
    projected field of a gradient-free force: a uniform w force in a duct open at both ends)."""
    full = np.ones(GRID.shape[:2], bool)
    solver = FluidSolver(GRID, FluidBoundary(full, full), 2.0, 0.0, "float64", device,
                         PressureSolverConfig(rtol=1e-12))
    solver.state.force[2].fill_(3.0)
    solver.step(1e-4, 0.0, 0.0)
    u, v, w = solver.velocity_numpy()
    np.testing.assert_allclose(w, 1e-4 * 3.0 / 2.0, rtol=1e-12)
    assert np.abs(u).max() < 1e-14 and np.abs(v).max() < 1e-14


def test_the_force_components_are_disjoint_views_that_one_zeroing_clears(device):
    """The three force components share one allocation (one memset a coupled step): each view has
    its face array's shape, writing one leaves the others as they were, and ``zero_force`` clears
    all three."""
    lo, hi = _lumens()
    solver = FluidSolver(GRID, FluidBoundary(lo, hi), 1.0, 0.04, "float32", device, PressureSolverConfig(rtol=1e-5))
    rng = np.random.default_rng(4)
    fields = [rng.standard_normal(GRID.face_shape(a)).astype(np.float32) for a in range(3)]
    for f, values in zip(solver.state.force, fields):
        f.assign(values)
    for a, f in enumerate(solver.state.force):
        assert f.shape == GRID.face_shape(a) and (f.ptr - solver.state.force[0].ptr) % 256 == 0
        np.testing.assert_array_equal(f.numpy(), fields[a])
    solver.zero_force()
    assert all(not f.numpy().any() for f in solver.state.force)


def test_solid_cells_make_the_same_duct_as_the_box_walls(device):
    """A 6 x 4 duct cut out of a 10 x 8 box by solid cells (the tube mask) is the 6 x 4 box:
    pressure-driven flow from rest, 30 steps with advection, equal to round-off (float64)."""
    from zfwarp.fluid.boundary import cell_flags

    h, nz, steps = 1.0e-3, 6, 30
    small = Grid((6, 4, nz), h)
    big = Grid((10, 8, nz), h)
    fluid = np.zeros(big.shape, dtype=bool)
    fluid[2:8, 3:7] = True
    config = PressureSolverConfig(rtol=1e-13)
    box = FluidSolver(small, FluidBoundary(np.ones((6, 4), bool), np.ones((6, 4), bool)), 1.0, 0.04,
                      "float64", device, config)
    cut = FluidSolver(big, FluidBoundary(fluid[:, :, 0], fluid[:, :, -1], flags=cell_flags(fluid)), 1.0, 0.04,
                      "float64", device, config)
    dt = 0.2 * h * h / (6 * 0.04)
    for _ in range(steps):
        box.step(dt, 200.0, 0.0)
        cut.step(dt, 200.0, 0.0)
    (u0, v0, w0), (u1, v1, w1) = box.velocity_numpy(), cut.velocity_numpy()
    scale = np.abs(w0).max()
    assert scale > 0.1  # the flow has started
    np.testing.assert_allclose(w1[2:8, 3:7], w0, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(u1[2:9, 3:7], u0, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(v1[2:8, 3:8], v0, rtol=0, atol=1e-10 * scale)
    outside = np.ones(w1.shape, bool)
    outside[2:8, 3:7] = False
    assert np.abs(w1[outside]).max() == 0.0
    np.testing.assert_allclose(cut.pressure_numpy()[2:8, 3:7], box.pressure_numpy(), rtol=1e-9)


def test_the_ghost_faces_are_those_whose_stencil_leaves_the_arrays_or_nears_the_solid():
    """``ghost_faces`` (numpy, for the ghost-aware momentum kernel) against the stencil's own reach,
    face by face: the 7 values of the component and the 4 + 4 transverse ones it reads all in the
    stored arrays, and no cell on either side within one of a solid cell; less the faces with a
    solid cell on either side (u* = 0 there, never written)."""
    from scipy.ndimage import binary_dilation

    from zfwarp.fluid.boundary import cell_flags
    from zfwarp.fluid.solver import ghost_faces

    n = np.array((6, 5, 7))
    fluid = np.ones(tuple(n), bool)
    fluid[3, 1:3, 2:6] = False
    near = binary_dilation(~fluid, structure=np.ones((3, 3, 3), bool))
    unit = np.eye(3, dtype=int)
    for a in range(3):
        expected = set()
        for face in np.ndindex(*(n + unit[a])):
            face = np.array(face)
            reads = [(a, face + s * unit[d]) for d in range(3) for s in (-1, 1)]
            reads += [(b, face + t) for b in range(3) if b != a for t in (0 * unit[a], -unit[a], unit[b],
                                                                          unit[b] - unit[a])]
            stored = all(np.all(r >= 0) and np.all(r < n + unit[b]) for b, r in reads)
            cells = [c for c in (face, face - unit[a]) if np.all(c >= 0) and np.all(c < n)]
            if any(not fluid[tuple(c)] for c in cells):
                continue
            if not stored or any(near[tuple(c)] for c in cells):
                expected.add(tuple(face))
        assert {tuple(f) for f in ghost_faces(cell_flags(fluid), a)} == expected, a


def _solver_with_solids_lumens_and_damping(precision, seed):
    """A CPU fluid solver in GRID with solid cells, disc lumens at both ends and random damping, and
    the generator that drew the damping (to draw the fields from next)."""
    from zfwarp.fluid.boundary import cell_flags

    fluid = np.ones(GRID.shape, dtype=bool)
    fluid[0, :3] = fluid[4:, 5:, 2:6] = False
    lo, hi = _lumens()
    rng = np.random.default_rng(seed)
    damping = tuple(rng.uniform(0.0, 50.0, GRID.face_shape(a)) for a in range(3))
    solver = FluidSolver(GRID, FluidBoundary(lo & fluid[:, :, 0], hi & fluid[:, :, -1], flags=cell_flags(fluid),
                                             damping=damping), 1.0, 0.04, precision, "cpu",
                         PressureSolverConfig(rtol=1e-6))
    return solver, rng


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_cpu_listed_momentum_faces_are_the_ghost_kernel_bit_for_bit(precision):
    """``momentum_predict_listed`` (the CPU's, from ``ghost_stencil_table``) gives the bits of
    ``momentum_predict_ghost`` at every listed face, in a box with solid cells, disc lumens at both
    ends and damping, from a random velocity field (the first step's weights and a later one's)."""
    from zfwarp.fluid.solver import AXES
    from zfwarp.kernels import momentum

    solver, rng = _solver_with_solids_lumens_and_damping(precision, seed=5)
    assert solver._ghost_tables is not None
    for a, q in enumerate(solver.state.velocity):
        q.assign(rng.standard_normal(q.shape).astype(solver.np_real))
        solver.state.force[a].assign(rng.standard_normal(q.shape).astype(solver.np_real))
        solver._adv_prev[a].assign(rng.standard_normal(q.shape).astype(solver.np_real))
    q = solver.state.velocity
    for weights in ((1.0, 0.0), (1.5, -0.5)):
        step = solver.fluid_step(1.0e-5, weights)
        for a, b, c in AXES:
            outputs = {}
            for name in ("ghost", "listed"):
                adv, q_star = wp.clone(solver._adv_prev[a]), wp.full(q[a].shape, 7.0, dtype=solver.real, device="cpu")
                if name == "ghost":
                    faces = solver._ghost_faces[a]
                    wp.launch(momentum.momentum_predict_ghost, dim=faces.shape[0], device="cpu",
                              inputs=[faces, q[a], q[b], q[c], solver._face_axes(a, b, c), solver.box,
                                      solver.state.force[a], solver._damping[a], adv, step, q_star])
                else:
                    table = solver._ghost_tables[a]
                    wp.launch(momentum.momentum_predict_listed, dim=table.shape[0], device="cpu",
                              inputs=[table, q[a].flatten(), q[b].flatten(), q[c].flatten(),
                                      solver._face_axes(a, b, c), solver.box, solver.state.force[a].flatten(),
                                      solver._damping[a].flatten(), adv.flatten(), step, q_star.flatten()])
                outputs[name] = (adv.numpy(), q_star.numpy())
            (adv_g, star_g), (adv_l, star_l) = outputs["ghost"], outputs["listed"]
            assert (star_g != 7.0).sum() == solver._ghost_faces[a].shape[0] > 0  # every listed face written
            assert star_g.tobytes() == star_l.tobytes() and adv_g.tobytes() == adv_l.tobytes(), (a, weights)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_cpu_column_kernels_are_the_per_face_kernels_bit_for_bit(precision):
    """The CPU's ``*_columns`` kernels (a column along z a thread) give the bits of the kernels the
    GPU runs (a face or cell a thread): the predictor (with damping), the Poisson right-hand side
    and the projection (keeping the step's mean), from random fields in a box with solid cells and
    lumens."""
    from zfwarp.fluid.solver import AXES
    from zfwarp.kernels import momentum, projection

    solver, rng = _solver_with_solids_lumens_and_damping(precision, seed=6)
    random = lambda shape: wp.array(rng.standard_normal(shape).astype(solver.np_real), device="cpu")  # noqa: E731
    q = [random(GRID.face_shape(a)).flatten() for a in range(3)]
    step = solver.fluid_step(1.0e-5, (1.5, -0.5))
    lumen_pressure = wp.array(np.array([3.0, -2.0], dtype=solver.np_real), device="cpu")
    p = random(GRID.n_cells)

    def both(kernel, columns, shape, inputs, outputs):
        """The outputs (indices into ``inputs``) of the two kernels, each from copies of them."""
        results = []
        for which, dim, extra in ((kernel, shape, []), (columns, shape[:2], [shape[2]])):
            args = [wp.clone(x) if n in outputs else x for n, x in enumerate(inputs)]
            wp.launch(which, dim=dim, device="cpu", inputs=args + extra)
            results.append([args[n].numpy().tobytes() for n in outputs])
        return results

    for a, b, c in AXES:
        axes = solver._face_axes(a, b, c)
        force, adv_prev = random(q[a].shape), random(q[a].shape)
        per_face, per_column = both(momentum.momentum_predict, momentum.momentum_predict_columns, GRID.face_shape(a),
                                    [q[a], q[b], q[c], axes, solver.box, force, solver._damping[a].flatten(), adv_prev,
                                     step, wp.zeros_like(q[a])], outputs=(7, 9))
        assert per_face == per_column, a
        per_face, per_column = both(projection.project, projection.project_columns, GRID.face_shape(a),
                                    [random(q[a].shape), axes, solver.box, p, lumen_pressure, step, 1,
                                     wp.zeros_like(q[a]), q[a]], outputs=(7, 8))
        assert per_face == per_column, a
    per_cell, per_column = both(projection.pressure_rhs, projection.pressure_rhs_columns, GRID.shape,
                                [*q, solver.box, step, lumen_pressure, wp.zeros_like(p)], outputs=(6,))
    assert per_cell == per_column


@pytest.mark.parametrize("block, blocks", [(1, 1), (64, 1), (16, 3)])
def test_plane_fluxes_are_the_masked_sums_of_w_added_to_the_running_sums(block, blocks):
    """kernels/fluxes.py z_plane_fluxes against numpy (float64): three planes and masks, each thread of a
    plane's blocks summing its share (blocks of 16 or 64 as Warp runs them on the CPU when asked, one
    or several a plane), added to what the sums already hold."""
    from zfwarp.kernels import fluxes

    rng = np.random.default_rng(4)
    w = rng.standard_normal((7, 5, 9))
    masks = rng.integers(0, 2, (3, 7, 5)).astype(np.int32)
    planes = (0, 4, 8)
    out = wp.array([1.0, -2.0, 3.0], dtype=wp.float64)
    wp.config.enable_cpu_blocks = block > 1
    try:
        wp.launch(fluxes.z_plane_fluxes, dim=(3, blocks * block), block_dim=block, inputs=[
            wp.array(w, dtype=wp.float64), wp.vec3i(*planes), wp.array(masks, dtype=wp.int32), wp.float64(0.25),
            blocks * block, out])
    finally:
        wp.config.enable_cpu_blocks = False
    expected = [start + 0.25 * float((w[:, :, k] * m).sum()) for start, k, m in zip((1.0, -2.0, 3.0), planes, masks)]
    # to rounding of the sums' terms (the blocks' partial sums add in another order)
    scale = max(abs(start) + 0.25 * float(np.abs(w[:, :, k] * m).sum())
                for start, k, m in zip((1.0, -2.0, 3.0), planes, masks))
    np.testing.assert_allclose(out.numpy(), expected, rtol=0, atol=1e-14 * scale)


def test_a_kept_step_mean_is_the_mean_of_the_velocities_before_and_after_each_step(device):
    """FluidSolver.keep_step_mean_velocity: after each step, (u^n + u^{n+1}) / 2 on every face (walls,
    lumens, interior), in float64 exactly as numpy forms it; the step itself unchanged by keeping it."""
    lo, hi = _lumens()
    make = lambda: FluidSolver(GRID, FluidBoundary(lo, hi), 1.0, 0.04, "float64", device,  # noqa: E731
                               PressureSolverConfig(rtol=1e-12))
    plain, kept = make(), make()
    mean = kept.keep_step_mean_velocity()
    assert kept.keep_step_mean_velocity() is mean  # asked again: the same arrays
    dt = 0.2 * GRID.h_cm ** 2 / (6 * 0.04)
    for step in range(3):
        before = kept.velocity_numpy()
        plain.step(dt, 300.0 * (step + 1), 0.0)
        kept.step(dt, 300.0 * (step + 1), 0.0)
        after = kept.velocity_numpy()
        assert np.abs(after[2]).max() > 0  # the flow has started
        for a in range(3):
            np.testing.assert_array_equal(mean[a].numpy(), 0.5 * (before[a] + after[a]))
            np.testing.assert_array_equal(after[a], plain.velocity_numpy()[a])
