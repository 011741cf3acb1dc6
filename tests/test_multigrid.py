"""The multigrid-preconditioned pressure CG (zfwarp/fluid/multigrid.py, kernels/multigrid.py)
against a scipy assembly of the same system, built here from the cell masks, not from the codes."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import warp as wp

from zfwarp.fluid import multigrid
from zfwarp.fluid.boundary import cell_flags
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.poisson import PressureSolver

H_CM = 1.0e-3


def assemble(fluid: np.ndarray, lumen_lo: np.ndarray, lumen_hi: np.ndarray) -> sp.csr_matrix:
    """The h^2-scaled negative Laplacian: 1 per face between two fluid cells, 2 per lumen face of a
    fluid cell at z low / z high; solid cells have empty rows."""
    index = np.arange(fluid.size).reshape(fluid.shape)
    rows, cols, vals = [], [], []
    diag = np.zeros(fluid.size)
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        both = fluid[tuple(lo)] & fluid[tuple(hi)]
        a, b = index[tuple(lo)][both], index[tuple(hi)][both]
        rows += [a, b]
        cols += [b, a]
        vals += [-np.ones(a.size)] * 2
        np.add.at(diag, a, 1.0)
        np.add.at(diag, b, 1.0)
    diag[index[:, :, 0][lumen_lo & fluid[:, :, 0]]] += 2.0
    diag[index[:, :, -1][lumen_hi & fluid[:, :, -1]]] += 2.0
    rows.append(np.arange(fluid.size))
    cols.append(np.arange(fluid.size))
    vals.append(diag)
    n = fluid.size
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _disc(shape, radius):
    x = np.arange(shape[0]) + 0.5 - shape[0] / 2
    y = np.arange(shape[1]) + 0.5 - shape[1] / 2
    return x[:, None] ** 2 + y[None, :] ** 2 <= radius ** 2


def _case(name):
    """(fluid cells, lumen at z low, lumen at z high); odd sizes so that some aggregates are partial."""
    if name == "lumens":             # a box with a disc inlet and a full outlet
        shape = (19, 18, 24)
        return np.ones(shape, bool), _disc(shape, 6.0), np.ones(shape[:2], bool)
    if name == "solid":              # a tube of solid cells outside a cylinder, open at both ends
        shape = (17, 17, 26)
        inside = _disc(shape, 7.0)
        return np.broadcast_to(inside[:, :, None], shape).copy(), inside, inside
    if name == "singular":           # a closed box: all Neumann
        shape = (19, 16, 28)
        return np.ones(shape, bool), np.zeros(shape[:2], bool), np.zeros(shape[:2], bool)
    raise ValueError(name)


def _solver(device, fluid, lo, hi, real=wp.float64, preconditioner="multigrid", rtol=1e-10):
    as_int = lambda m: wp.array(m.astype(np.int32), dtype=wp.int32, device=device)  # noqa: E731
    return PressureSolver(Grid(fluid.shape, H_CM), as_int(lo), as_int(hi), real, device, rtol=rtol,
                          max_iterations=5000, singular=not (lo.any() or hi.any()),
                          flags=wp.array(cell_flags(fluid), dtype=wp.uint8, device=device),
                          preconditioner=preconditioner)


def _random_rhs(fluid, singular, seed):
    b = np.random.default_rng(seed).standard_normal(fluid.size) * fluid.ravel()
    return b - b.mean() if singular else b


def _aggregation(shape):
    """The piecewise-constant prolongation from the 2 x 2 x 2 aggregates of ``shape`` (scipy)."""
    nc = tuple((m + 1) // 2 for m in shape)
    i, j, k = np.meshgrid(*(np.arange(m) for m in shape), indexing="ij")
    parent = ((i // 2 * nc[1] + j // 2) * nc[2] + k // 2).ravel()
    size = int(np.prod(shape))
    return sp.csr_matrix((np.ones(size), (np.arange(size), parent)), shape=(size, int(np.prod(nc)))), nc


def test_coarse_operator_is_the_scaled_galerkin_product():
    """The host's face-weight coarsening equals scale P^T A P (piecewise-constant P, scipy), with
    solid cells, lumen faces and odd sizes."""
    fluid, lo, hi = _case("solid")
    fluid = fluid[:, :, :7].copy()
    fluid[3, 4, 2] = False
    shape = fluid.shape
    codes = np.zeros(shape, np.uint8)  # the bits of kernels/cg.py cell_codes, from the masks
    bit = 1
    for axis in range(3):
        for step in (-1, 1):
            neighbour = np.zeros(shape, bool)
            src = [slice(None)] * 3
            dst = [slice(None)] * 3
            src[axis], dst[axis] = (slice(1, None), slice(0, -1)) if step == -1 else (slice(0, -1), slice(1, None))
            neighbour[tuple(src)] = fluid[tuple(dst)]
            codes |= (bit * (neighbour & fluid)).astype(np.uint8)
            bit *= 2
    codes[:, :, 0] |= (64 * (lo & fluid[:, :, 0])).astype(np.uint8)
    codes[:, :, -1] |= (128 * (hi & fluid[:, :, -1])).astype(np.uint8)
    A = assemble(fluid, lo, hi)
    assert np.array_equal(multigrid.dense_operator(*multigrid.fine_operator(codes)), A.toarray())
    P, _ = _aggregation(shape)
    coarse = multigrid.coarsen(*multigrid.fine_operator(codes), scale=0.6)
    np.testing.assert_allclose(multigrid.dense_operator(*coarse), 0.6 * (P.T @ A @ P).toarray(), atol=1e-13)


def _v_cycle_model(A0, shape, r, coarsest_cells, omega=multigrid.OMEGA, scale=multigrid.COARSE_SCALE):
    """z = M r by the module docstring's V-cycle in float64 numpy: level 0 from the scipy assembly,
    each coarse level scale P^T A P, one damped Jacobi sweep before and after each correction, the
    first level of at most ``coarsest_cells`` by the pseudo-inverse."""
    operators, transfers, shapes = [A0.tocsr()], [], [shape]
    while True:
        P, nc = _aggregation(shapes[-1])
        transfers.append(P)
        operators.append((scale * (P.T @ operators[-1] @ P)).tocsr())
        shapes.append(nc)
        if int(np.prod(nc)) <= coarsest_cells:
            break

    def sweep(A, v):
        d = A.diagonal()
        return np.divide(omega * v, d, out=np.zeros_like(v), where=d > 0)

    def cycle(level, rhs):
        A = operators[level]
        if level == len(operators) - 1:
            return multigrid.pseudo_inverse(A.toarray()) @ rhs
        pre = sweep(A, rhs)
        v = pre + transfers[level] @ cycle(level + 1, transfers[level].T @ (rhs - A @ pre))
        if level == 0:  # the fine unknowns only: the solid cells (empty rows) keep z = 0
            v = np.where(A.diagonal() > 0, v, 0.0)
        return v + sweep(A, rhs - A @ v)

    return cycle(0, r), shapes


@pytest.mark.parametrize("cells_per_thread", [1, 3, 8])
@pytest.mark.parametrize("name", ["lumens", "solid", "singular"])
def test_the_v_cycle_equals_a_numpy_model_of_it(device, name, cells_per_thread):
    """One application of the preconditioner (restrictions, the coarsest solve, prolongations and
    sweeps on the device, float64) against the numpy model above, to 1e-12 of its size; with the
    fine cells' grid-stride loop at several cells a thread (its (i, j, k) stepped with carries)."""
    fluid, lo, hi = _case(name)
    solver = _solver(device, fluid, lo, hi)
    solver.set_cells_per_thread(cells_per_thread)
    r = _random_rhs(fluid, not (lo.any() or hi.any()), seed=6)
    z = wp.zeros(fluid.size, dtype=wp.float64, device=device)
    solver.precondition(wp.array(r, dtype=wp.float64, device=device), z)
    z_ref, shapes = _v_cycle_model(assemble(fluid, lo, hi), fluid.shape, r, solver.multigrid.coarsest_cells)
    assert solver.multigrid.shapes == shapes
    assert np.abs(z.numpy() - z_ref).max() <= 1e-12 * np.abs(z_ref).max()


def test_the_v_cycle_with_cudas_larger_coarsest_level_equals_the_numpy_model(device):
    """CUDA's coarsest level (up to COARSEST_CELLS_CUDA cells) on any device: a 16 x 16 x 30 box with
    disc lumens stops at 8 x 8 x 15 (960 cells, a 960 x 960 dense solve) instead of going on to
    4 x 4 x 8 as the CPU's choice does."""
    shape = (16, 16, 30)
    fluid, lumen = np.ones(shape, bool), _disc(shape, 5.0)
    solver = _solver(device, fluid, lumen, lumen)
    solver.multigrid = multigrid.MultigridPreconditioner(shape, solver._codes, wp.float64, device,
                                                         coarsest_cells=multigrid.COARSEST_CELLS_CUDA)
    r = _random_rhs(fluid, False, seed=8)
    z = wp.zeros(fluid.size, dtype=wp.float64, device=device)
    solver.precondition(wp.array(r, dtype=wp.float64, device=device), z)
    z_ref, shapes = _v_cycle_model(assemble(fluid, lumen, lumen), shape, r, multigrid.COARSEST_CELLS_CUDA)
    assert solver.multigrid.shapes == shapes == [shape, (8, 8, 15)]
    assert np.abs(z.numpy() - z_ref).max() <= 1e-12 * np.abs(z_ref).max()


def test_the_coarsest_product_summed_across_a_block_equals_numpy(device):
    """``mg_dense`` as CUDA runs it, a block of ``DENSE_BLOCK`` threads a row, each a strided part
    of the row, summed in the block: on the CPU through Warp's cooperative CPU blocks (otherwise a
    CPU block is one thread, which takes the whole row), against numpy's product, float64."""
    fluid, lo, hi = _case("lumens")
    mg = _solver(device, fluid, lo, hi).multigrid
    last = mg.levels[-1]
    rhs = wp.array(np.random.default_rng(7).standard_normal(last.rhs.shape[0]), dtype=wp.float64, device=device)
    out = wp.zeros_like(rhs)
    saved = wp.config.enable_cpu_blocks
    wp.config.enable_cpu_blocks = True
    try:
        wp.launch_tiled(multigrid.mg.mg_dense, dim=[rhs.shape[0]], inputs=[mg.inverse, rhs, out],
                        block_dim=multigrid.DENSE_BLOCK, device=device)
    finally:
        wp.config.enable_cpu_blocks = saved
    reference = mg.inverse.numpy() @ rhs.numpy()
    assert rhs.shape[0] > multigrid.DENSE_BLOCK  # several entries a thread
    assert np.abs(out.numpy() - reference).max() <= 1e-14 * np.abs(reference).max()


@pytest.mark.parametrize("precision", [wp.float32, wp.float64])
def test_the_cpu_coarsest_product_is_the_one_lane_sum_bit_for_bit(precision):
    """``mg_dense_rows`` (the CPU's, rows in step) gives the bits of ``mg_dense`` as the CPU runs it
    (one lane a row), on a level whose size is no multiple of DENSE_ROWS_CPU (the tail rows too)."""
    fluid, lo, hi = _case("lumens")
    mg = _solver("cpu", fluid, lo, hi, real=precision, rtol=1e-5).multigrid
    n = mg.levels[-1].rhs.shape[0]
    assert n % multigrid.mg.DENSE_ROWS_CPU != 0
    rhs = wp.array(np.random.default_rng(3).standard_normal(n), dtype=precision, device="cpu")
    rows, lanes = wp.zeros_like(rhs), wp.zeros_like(rhs)
    wp.launch(multigrid.mg.mg_dense_rows, dim=-(-n // multigrid.mg.DENSE_ROWS_CPU), inputs=[mg.inverse, rhs, rows],
              device="cpu")
    wp.launch_tiled(multigrid.mg.mg_dense, dim=[n], inputs=[mg.inverse, rhs, lanes], block_dim=multigrid.DENSE_BLOCK,
                    device="cpu")
    assert rows.numpy().tobytes() == lanes.numpy().tobytes()
    reference = mg.inverse.numpy().astype(np.float64) @ rhs.numpy().astype(np.float64)
    assert np.abs(rows.numpy() - reference).max() <= (1e-14 if precision == wp.float64 else 1e-5) * np.abs(reference).max()


@pytest.mark.parametrize("name", ["lumens", "solid", "singular"])
def test_multigrid_cg_equals_the_direct_solve(device, name):
    fluid, lo, hi = _case(name)
    singular = not (lo.any() or hi.any())
    solver = _solver(device, fluid, lo, hi)
    assert len(solver.multigrid.shapes) >= 3  # at least two coarse levels
    b = _random_rhs(fluid, singular, seed=1)
    solver.rhs.assign(b)
    iterations = solver.solve()
    x = solver.solution.numpy()
    live = fluid.ravel()
    A = assemble(fluid, lo, hi)[live][:, live].tocsc()
    if singular:  # the solution of zero mean: the bordered system [[A, 1], [1^T, 0]]
        ones = sp.csr_matrix(np.ones((A.shape[0], 1)))
        x_ref = spla.spsolve(sp.bmat([[A, ones], [ones.T, None]]).tocsc(), np.append(b[live], 0.0))[:-1]
    else:
        x_ref = spla.spsolve(A, b[live])
    assert np.linalg.norm(x[live] - x_ref) <= 1e-8 * np.linalg.norm(x_ref), iterations
    assert np.all(x[~live] == 0.0)  # the solid cells keep no pressure
    assert iterations <= 30


def test_float32_multigrid_cg_reaches_its_tolerance(device):
    fluid, lo, hi = _case("solid")
    solver = _solver(device, fluid, lo, hi, real=wp.float32, rtol=1e-6)
    b = _random_rhs(fluid, False, seed=2)
    solver.rhs.assign(b.astype(np.float32))
    solver.solve()
    live = fluid.ravel()
    x_ref = spla.spsolve(assemble(fluid, lo, hi)[live][:, live].tocsc(), b[live])
    assert np.linalg.norm(solver.solution.numpy()[live] - x_ref) <= 1e-4 * np.linalg.norm(x_ref)


@pytest.mark.parametrize("name", ["lumens", "solid", "singular"])
def test_the_preconditioner_is_symmetric_positive_definite(device, name):
    """<M a, b> = <a, M b> to round-off and <M a, a> > 0, for random a, b on the fluid cells."""
    fluid, lo, hi = _case(name)
    solver = _solver(device, fluid, lo, hi)
    rng = np.random.default_rng(3)

    def apply(v):
        out = wp.zeros(fluid.size, dtype=wp.float64, device=device)
        solver.precondition(wp.array(v, dtype=wp.float64, device=device), out)
        return out.numpy()

    a, b = (rng.standard_normal(fluid.size) * fluid.ravel() for _ in range(2))
    ma, mb = apply(a), apply(b)
    assert abs(ma @ b - a @ mb) <= 1e-12 * abs(ma @ b)
    assert ma @ a > 0.0 and mb @ b > 0.0
    assert np.all(ma[~fluid.ravel()] == 0.0)


def test_multigrid_needs_at_least_3x_fewer_iterations_than_jacobi():
    """32 x 32 x 32, disc inlet and outlet, random b, zero start, rtol 1e-6, float64 (CPU).
    Measured: Jacobi 186 iterations, multigrid 14 (the numpy model of the module docstring: 14)."""
    shape = (32, 32, 32)
    disc = _disc(shape, 11.2)
    fluid = np.ones(shape, bool)
    b = _random_rhs(fluid, False, seed=4)
    counts = {}
    for preconditioner in ("jacobi", "multigrid"):
        solver = _solver("cpu", fluid, disc, disc, preconditioner=preconditioner, rtol=1e-6)
        solver.rhs.assign(b)
        counts[preconditioner] = solver.solve()
    assert counts["jacobi"] >= 3 * counts["multigrid"], counts
    assert counts["multigrid"] <= 20, counts


def test_a_multigrid_solve_on_cuda_replays_its_captured_blocks():
    """On CUDA the V-cycle is captured with the CG block (no host sync inside it): the first solve
    captures the graph, the second replays it, and both give the direct solve's answer (not bit
    for bit: the block reductions add in float64 atomics, in no fixed order)."""
    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    fluid, lo, hi = _case("lumens")
    solver = _solver("cuda", fluid, lo, hi)
    b = _random_rhs(fluid, False, seed=5)
    x_ref = spla.spsolve(assemble(fluid, lo, hi).tocsc(), b)
    for _ in range(2):
        solver.solution.zero_()
        solver.rhs.assign(b)
        solver.solve()
        assert solver._graph is not None
        assert np.linalg.norm(solver.solution.numpy() - x_ref) <= 1e-8 * np.linalg.norm(x_ref)


def test_the_fluid_solver_with_multigrid_matches_jacobi_in_the_duct_and_the_solid_tube(device):
    """The duct of the Poiseuille check (8 cells across, started from rest) and the same duct cut
    out of a bigger box by solid cells, 40 steps each: the multigrid pressure solve gives the
    Jacobi one's velocities to the CG tolerance, and the cut duct equals the plain one."""
    from zfwarp.fluid.boundary import FluidBoundary
    from zfwarp.fluid.config import PressureSolverConfig
    from zfwarp.fluid.solver import FluidSolver
    from zfwarp.verification.fluid_problems import DUCT_WIDTH_CM, duct_scene, run_scene

    scene = duct_scene(8, "float64", 0.02 * DUCT_WIDTH_CM ** 2 / 0.04)
    mg_scene = dataclasses.replace(scene, pressure_solver=dataclasses.replace(scene.pressure_solver,
                                                                               preconditioner="multigrid"))
    w_jacobi = run_scene(scene, device, steps=40).velocity_numpy()[2]
    duct = run_scene(mg_scene, device, steps=40)
    assert duct.poisson.multigrid is not None
    w_mg = duct.velocity_numpy()[2]
    assert np.abs(w_mg).max() > 0.0
    np.testing.assert_allclose(w_mg, w_jacobi, rtol=0, atol=1e-9 * np.abs(w_jacobi).max())

    h, nz = 1.0e-3, 6
    fluid = np.zeros((10, 8, nz), bool)
    fluid[2:8, 3:7] = True
    config = PressureSolverConfig(rtol=1e-13, preconditioner="multigrid")
    box = FluidSolver(Grid((6, 4, nz), h), FluidBoundary(np.ones((6, 4), bool), np.ones((6, 4), bool)), 1.0, 0.04,
                      "float64", device, config)
    cut = FluidSolver(Grid((10, 8, nz), h), FluidBoundary(fluid[:, :, 0], fluid[:, :, -1], flags=cell_flags(fluid)),
                      1.0, 0.04, "float64", device, config)
    dt = 0.2 * h * h / (6 * 0.04)
    for _ in range(40):
        box.step(dt, 200.0, 0.0)
        cut.step(dt, 200.0, 0.0)
    w0, w1 = box.velocity_numpy()[2], cut.velocity_numpy()[2]
    np.testing.assert_allclose(w1[2:8, 3:7], w0, rtol=0, atol=1e-10 * np.abs(w0).max())
    np.testing.assert_allclose(cut.pressure_numpy()[2:8, 3:7], box.pressure_numpy(), rtol=1e-9)


def test_bench_only_poisson_times_both_preconditioners_on_a_scene(tmp_path):
    """``--only poisson --scene``: the pressure rows of both preconditioners on that scene's
    grid (here the default CPU scene, 20 x 20 x 40 with the tube as solid cells)."""
    import json
    import re
    from pathlib import Path

    from zfwarp.bench import main

    path = tmp_path / "bench.json"
    scene = Path(__file__).resolve().parents[1] / "configs" / "zebrafish_small.toml"
    assert main(["--only", "poisson", "--scene", str(scene), "--repeat", "1", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    rows = {r["name"]: r for r in report["rows"]}
    assert report["cells"] == [20, 20, 40]
    launches = sorted(name for name in rows if name.startswith("cg_iteration_mg_launch"))
    assert set(rows) - set(launches) == {"copy", "cg_iteration", "pressure_solve", "cg_iteration_mg",
                                         "pressure_solve_mg"}
    # each launch of a multigrid iteration timed alone: 20 x 20 x 40 > 10 x 10 x 20 > 5 x 5 x 10
    dense = "mg_dense" if report["device"] != "CPU" else "mg_dense_rows"
    assert [rows[name]["note"].split()[0] for name in launches] == [
        "cg_apply", "mg_cg_update", "mg_restrict_fine", "mg_restrict", dense, "mg_prolong_smooth",
        "mg_prolong_smooth_fine", "mg_cg_direction"]
    assert all(rows[name]["ms"] > 0.0 for name in launches)
    iterations = {name: int(re.search(r"(\d+) iterations$", rows[name]["note"])[1])
                  for name in ("pressure_solve", "pressure_solve_mg")}
    assert iterations["pressure_solve"] >= 3 * iterations["pressure_solve_mg"], iterations
