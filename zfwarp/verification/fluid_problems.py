"""Verification of the fluid solver against exact answers (see docs/fluid.md for the equations)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import warp as wp

from zfwarp.config.device import real_types
from zfwarp.config.parse import parse_section
from zfwarp.config.scene import Scene
from zfwarp.config.units import mmhg_to_dyn_cm2
from zfwarp.fluid.boundary import lumen_mask
from zfwarp.fluid.config import LumenConfig
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.poisson import PressureSolver
from zfwarp.fluid.solver import FluidSolver
from zfwarp.analysis import exact
from zfwarp.verification.registry import bounds_of, judged
from zfwarp.verification.rows import Row, convergence

DUCT_WIDTH_CM = 0.01  # a 100 um square duct, the scale of the zebrafish outflow tract
DUCT_CELLS_ALONG = 8
DUCT_PRESSURE_MMHG = 0.1
MU_POISE = 0.04
TIGHT_RTOL = {"float64": 1e-12, "float32": 1e-6}


def _dt_for(t_end_s: float, h_cm: float, nu: float, fraction: float = 0.9) -> tuple[float, int]:
    """A time step of at most ``fraction`` of the viscous limit that divides ``t_end_s`` evenly."""
    steps = int(np.ceil(t_end_s / (fraction * h_cm * h_cm / (6.0 * nu))))
    return t_end_s / steps, steps


def duct_scene(cells_across: int, precision: str, t_end_s: float, rtol: float | None = None) -> Scene:
    """A square duct, full lumens on both z faces, inlet pressure DUCT_PRESSURE_MMHG, outlet 0."""
    h = DUCT_WIDTH_CM / cells_across
    dt, _ = _dt_for(t_end_s, h, MU_POISE)
    table = {
        "name": f"duct_{cells_across}",
        "precision": precision,
        "grid": {"cells": [cells_across, cells_across, DUCT_CELLS_ALONG], "h_cm": h,
                 "origin_cm": [-DUCT_WIDTH_CM / 2, -DUCT_WIDTH_CM / 2, 0.0]},
        "fluid": {"density_g_cm3": 1.0, "viscosity_poise": MU_POISE},
        "time": {"dt_s": dt, "end_time_s": t_end_s},
        "pressure_solver": {"rtol": rtol or TIGHT_RTOL[precision]},
        "boundary": {"inlet": {"pressure_mmhg": DUCT_PRESSURE_MMHG}, "outlet": {"pressure_mmhg": 0.0}},
    }
    return parse_section(Scene, table, "<duct>")


def run_scene(scene: Scene, device: str, steps: int | None = None) -> FluidSolver:
    """Run a fluid scene with constant lumen pressures to its end time (or ``steps`` steps)."""
    solver = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
    n_steps = steps if steps is not None else int(round(scene.time.end_time_s / scene.time.dt_s))
    p_lo = mmhg_to_dyn_cm2(scene.boundary.inlet.pressure_mmhg)
    p_hi = mmhg_to_dyn_cm2(scene.boundary.outlet.pressure_mmhg)
    for _ in range(n_steps):
        solver.step(scene.time.dt_s, p_lo, p_hi)
    return solver


def _duct_pressure_drop_dyn_cm2() -> float:
    return mmhg_to_dyn_cm2(DUCT_PRESSURE_MMHG)


def duct_poiseuille(device: str, precision: str, quick: bool) -> list[Row]:
    """Steady duct flow against the series solution: the relative L2 error of w, second order in h."""
    sizes = [8, 12, 16] if quick else [8, 12, 16, 24, 32]
    nu = MU_POISE
    t_end = 0.6 * DUCT_WIDTH_CM ** 2 / nu  # slowest mode decayed by exp(-0.6 * 2 pi^2) = 7e-6
    errors = []
    for n in sizes:
        solver = run_scene(duct_scene(n, precision, t_end), device)
        grid = solver.grid
        G = _duct_pressure_drop_dyn_cm2() / (grid.shape[2] * grid.h_cm)
        x, y = grid.cell_centres(0)[:, None], grid.cell_centres(1)[None, :]
        w_exact = exact.duct_velocity(x, y, DUCT_WIDTH_CM / 2, DUCT_WIDTH_CM / 2, G, MU_POISE)
        w = solver.velocity_numpy()[2][:, :, grid.shape[2] // 2]
        errors.append(float(np.sqrt(np.sum((w - w_exact) ** 2) / np.sum(w_exact ** 2))))
    labels = [f"{n}x{n}x{DUCT_CELLS_ALONG}" for n in sizes]
    return convergence("duct_poiseuille", device, precision, "relative L2 error of w", labels, sizes, errors,
                       ["relative L2 of w against the series"] * len(sizes), bounds_of("duct_poiseuille", precision))


def duct_startup(device: str, precision: str, quick: bool) -> list[Row]:
    """Flow rate of the duct started from rest, at two times, against the eigen-series.

    At t = 0.05 and 0.1 W^2/nu the flow is at about 60% and 85% of its steady value. The time step
    is 0.3 of the viscous limit, so dt ~ h^2 and the first-order time error converges with the
    spatial one: second order in h, each time a study of its own.
    """
    sizes = [8, 12, 16] if quick else [8, 12, 16, 24, 32]
    nu = MU_POISE
    fractions = (0.05, 0.1)
    errors = {f: [] for f in fractions}
    for n in sizes:
        scene = duct_scene(n, precision, fractions[-1] * DUCT_WIDTH_CM ** 2 / nu)
        solver = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
        grid = solver.grid
        G = _duct_pressure_drop_dyn_cm2() / (grid.shape[2] * grid.h_cm)
        for f in fractions:
            dt, steps = _dt_for(f * DUCT_WIDTH_CM ** 2 / nu - solver.state.time_s, grid.h_cm, nu, fraction=0.3)
            for _ in range(steps):
                solver.step(dt, _duct_pressure_drop_dyn_cm2(), 0.0)
            q = solver.flux_z(grid.shape[2] // 2)
            q_exact = float(exact.duct_startup_flow_rate(solver.state.time_s, DUCT_WIDTH_CM / 2, DUCT_WIDTH_CM / 2,
                                                         G, MU_POISE, nu)[0])
            errors[f].append(abs(q - q_exact) / q_exact)
    rows = []
    for f in fractions:
        tag = f"t = {f:g} W^2/nu"
        labels = [f"{n}x{n}x{DUCT_CELLS_ALONG} {tag}" for n in sizes]
        rows += convergence("duct_startup", device, precision, f"relative error of Q at {tag}", labels, sizes,
                            errors[f], [f"Q at t = {f * DUCT_WIDTH_CM ** 2 / nu:.3e} s ({tag})"] * len(sizes),
                            bounds_of("duct_startup", precision), tag)
    return rows


def duct_laplacian(cells_across: int, h_cm: float) -> sp.csr_matrix:
    """The solver's viscous operator on the duct's w in the cross-section, where the flow does not
    vary along z: the 5-point Laplacian whose ghost across a no-slip wall is -w (``mac.sample``),
    so the cell next to a wall has -3 on the diagonal of each 1-D part."""
    second = sp.diags([1.0, -2.0, 1.0], [-1, 0, 1], shape=(cells_across, cells_across)).tolil()
    second[0, 0] = second[-1, -1] = -3.0
    eye = sp.identity(cells_across)
    return (sp.kron(second, eye) + sp.kron(eye, second)).tocsr() / (h_cm * h_cm)


def fluid_time_order(device: str, precision: str, quick: bool) -> list[Row]:
    """The duct started from rest, on one grid at three time steps, against the exact solution of
    the spatially discrete system dw/dt = nu L_h w + G/rho, w(0) = 0, so only the time error is
    left: w(t) = (nu L_h)^-1 (exp(nu L_h t) - I) G/rho, by L_h's eigen-decomposition. The viscosity is
    explicit (forward Euler) and nothing else acts on this flow (no advection, the pressure
    gradient is exact and constant), so the expected order is 1. A first row checks that the
    solver is exactly forward Euler on this L_h (its recurrence, with scipy), which validates the
    reference operator."""
    n = 8 if quick else 16
    nu = MU_POISE
    t_end = 0.05 * DUCT_WIDTH_CM ** 2 / nu  # the flow at about 60% of its steady value
    scene = duct_scene(n, precision, t_end)
    h = scene.grid.h_cm
    G = _duct_pressure_drop_dyn_cm2() / (DUCT_CELLS_ALONG * h)
    lap = duct_laplacian(n, h)
    lam, vec = np.linalg.eigh(lap.toarray())
    g = np.full(n * n, G / scene.fluid.density_g_cm3)
    w_exact = vec @ (np.expm1(nu * lam * t_end) / (nu * lam) * (vec.T @ g))
    dt0, steps0 = _dt_for(t_end, h, nu)
    errors, recurrence = [], 0.0
    for halvings in range(3):
        steps = steps0 * 2 ** halvings
        dt = t_end / steps
        solver = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
        for _ in range(steps):
            solver.step(dt, _duct_pressure_drop_dyn_cm2(), 0.0)
        w = solver.velocity_numpy()[2][:, :, DUCT_CELLS_ALONG // 2].ravel()
        errors.append(float(np.abs(w - w_exact).max() / np.abs(w_exact).max()))
        if halvings == 0:
            w_euler = np.zeros_like(g)
            for _ in range(steps):
                w_euler += dt * (nu * (lap @ w_euler) + g)
            recurrence = float(np.abs(w - w_euler).max() / np.abs(w_euler).max())
    res = f"{n}x{n}x{DUCT_CELLS_ALONG}"
    rows = [judged("fluid_time_order", device, precision, f"{res} scheme", recurrence,
                   f"w after {steps0} steps against w += dt (nu L_h w + G/rho) in scipy: forward Euler on L_h")]
    labels = [f"{res} dt/{2 ** k}" for k in range(3)]
    notes = [f"max |w - w_semi-discrete| / max w at t = {t_end:.3e} s, dt = {dt0 / 2 ** k:.3e} s "
             f"({steps0 * 2 ** k} steps)" for k in range(3)]
    return rows + convergence("fluid_time_order", device, precision, "time error (forward Euler: order 1)", labels,
                              [2 ** k for k in range(3)], errors, notes, bounds_of("fluid_time_order", precision), res)


def reference_pressure_matrix(shape, lumen_lo: np.ndarray, lumen_hi: np.ndarray) -> sp.csr_matrix:
    """The h^2-scaled pressure operator assembled with scipy, independently of the kernels."""
    nx, ny, nz = shape
    index = np.arange(nx * ny * nz).reshape(shape)
    rows, cols, vals = [], [], []
    diag = np.zeros(shape)
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        a, b = index[tuple(lo)].ravel(), index[tuple(hi)].ravel()
        rows += [a, b]
        cols += [b, a]
        vals += [-np.ones(a.size), -np.ones(a.size)]
        diag[tuple(lo)] += 1.0
        diag[tuple(hi)] += 1.0
    diag[:, :, 0] += 2.0 * lumen_lo
    diag[:, :, -1] += 2.0 * lumen_hi
    rows.append(index.ravel())
    cols.append(index.ravel())
    vals.append(diag.ravel())
    n = nx * ny * nz
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _poisson_case(device: str, precision: str, lumen_lo: np.ndarray, lumen_hi: np.ndarray, grid: Grid, seed: int,
                  preconditioner: str = "jacobi"):
    real, np_real = real_types(precision)
    rng = np.random.default_rng(seed)
    b = rng.standard_normal(grid.n_cells)
    singular = not (lumen_lo.any() or lumen_hi.any())
    solver = PressureSolver(grid, wp.array(lumen_lo.astype(np.int32), dtype=wp.int32, device=device),
                            wp.array(lumen_hi.astype(np.int32), dtype=wp.int32, device=device), real, device,
                            rtol=TIGHT_RTOL[precision], max_iterations=5000, singular=singular,
                            preconditioner=preconditioner)
    solver.rhs.assign(b.astype(np_real))
    iterations = solver.solve()
    x = solver.solution.numpy().astype(np.float64)
    A = reference_pressure_matrix(grid.shape, lumen_lo, lumen_hi)
    if singular:  # the solution of zero mean: bordered system [[A, 1], [1^T, 0]]
        ones = np.ones((grid.n_cells, 1))
        bordered = sp.bmat([[A, sp.csr_matrix(ones)], [sp.csr_matrix(ones.T), None]]).tocsc()
        x_ref = spla.spsolve(bordered, np.append(b - b.mean(), 0.0))[:-1]
    else:
        x_ref = spla.spsolve(A.tocsc(), b)
    return float(np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref)), iterations


def poisson(device: str, precision: str, quick: bool) -> list[Row]:
    """CG on the solver's own pressure system against scipy's sparse direct solve, random b, with
    each preconditioner."""
    grid = Grid((10, 12, 14), 1.0e-3, (-5.0e-3, -6.0e-3, 0.0))
    disc = lumen_mask(grid, LumenConfig(shape="disc", radius_cm=4.0e-3))
    full = np.ones(grid.shape[:2], bool)
    none = np.zeros(grid.shape[:2], bool)
    rows = []
    for preconditioner in ("jacobi", "multigrid"):
        for label, lo, hi in (("disc inlet", disc, full), ("closed box", none, none)):
            err, its = _poisson_case(device, precision, lo, hi, grid, seed=len(rows) % 2, preconditioner=preconditioner)
            rows.append(judged("poisson", device, precision, f"10x12x14 {label}, {preconditioner}", err,
                               f"{'full outlet' if lo is disc else 'singular'}: {its} CG iterations, "
                               f"rtol {TIGHT_RTOL[precision]:g}"))
    return rows


def _tube_scene(precision: str) -> Scene:
    """A box with disc lumens, damping outside the disc radius, random forcing: every boundary kind."""
    n = 12
    h = 1.0e-3
    r = 0.4 * n * h
    lumen = {"shape": "disc", "radius_cm": r}
    table = {
        "name": "divergence", "precision": precision,
        "grid": {"cells": [n, n, 16], "h_cm": h, "origin_cm": [-n * h / 2, -n * h / 2, 0.0]},
        "fluid": {"density_g_cm3": 1.0, "viscosity_poise": MU_POISE},
        "time": {"dt_s": 0.1 * h * h / (6 * MU_POISE), "end_time_s": 1.0},
        "pressure_solver": {"rtol": TIGHT_RTOL[precision], "max_iterations": 5000},
        "boundary": {"inlet": {**lumen, "pressure_mmhg": 0.5}, "outlet": {**lumen, "pressure_mmhg": 0.0}},
        "damping": {"outside_radius_cm": r},
    }
    return parse_section(Scene, table, "<divergence>")


def divergence(device: str, precision: str, quick: bool) -> list[Row]:
    """After each projection, max |div u| h / max |u| stays at the CG tolerance's level."""
    scene = _tube_scene(precision)
    solver = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
    rng = np.random.default_rng(7)
    _, np_real = real_types(precision)
    worst = 0.0
    for _ in range(5 if quick else 20):
        for a in range(3):
            shape = solver.grid.face_shape(a)
            solver.state.force[a].assign((rng.standard_normal(shape) * 1e3).astype(np_real))
        solver.step(scene.time.dt_s, mmhg_to_dyn_cm2(0.5), 0.0)
        u_max = max(np.abs(q).max() for q in solver.velocity_numpy())
        worst = max(worst, float(np.abs(solver.divergence_numpy()).max() * solver.grid.h_cm / u_max))
    return [judged("divergence", device, precision, "12x12x16", worst,
                   "disc lumens, damping outside, random forcing; worst step")]


def damping(device: str, precision: str, quick: bool) -> list[Row]:
    """Inviscid uniform flow forced by f and damped by kappa everywhere: w_n = f/kappa (1 - (1 + c)^-n)."""
    c = 0.25
    n = 8
    h = 1.0e-3
    dt = 1.0e-4
    table = {
        "name": "damping", "precision": precision,
        "grid": {"cells": [n, n, n], "h_cm": h},
        "fluid": {"density_g_cm3": 1.0, "viscosity_poise": 0.0},
        "time": {"dt_s": dt, "end_time_s": 1.0},
        "pressure_solver": {"rtol": TIGHT_RTOL[precision]},
        "damping": {"outside_radius_cm": 1e-9, "centre_cm": [-1.0, -1.0], "coefficient": c},
    }
    scene = parse_section(Scene, table, "<damping>")
    solver = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
    force = 10.0
    solver.state.force[2].fill_(force)
    steps = 12
    for _ in range(steps):
        solver.step(dt, 0.0, 0.0)
    kappa = c * 1.0 / dt
    w_exact = force / kappa * (1.0 - (1.0 + c) ** -steps)
    u, v, w = solver.velocity_numpy()
    err = float(max(np.abs(w - w_exact).max(), np.abs(u).max(), np.abs(v).max()) / w_exact)
    return [judged("damping", device, precision, f"{n}x{n}x{n}", err, f"{steps} steps, kappa = {c} rho/dt")]


def cpu_gpu_agreement(device: str, precision: str, quick: bool) -> list[Row]:
    """The same duct run on the CPU and on CUDA, float64: velocities agree to 1e-6 relative."""
    if not wp.is_cuda_available():
        return []
    scene = duct_scene(16, "float64", 0.6 * DUCT_WIDTH_CM ** 2 / MU_POISE)
    steps = 300
    w_cpu = run_scene(scene, "cpu", steps).velocity_numpy()[2]
    w_gpu = run_scene(scene, "cuda", steps).velocity_numpy()[2]
    err = float(np.abs(w_gpu - w_cpu).max() / np.abs(w_cpu).max())
    return [judged("cpu_gpu_agreement", "cpu+cuda", "float64", "16x16x8", err,
                   f"duct, {steps} steps, max |w_gpu - w_cpu| / max |w_cpu|")]


def _manufactured(grid: Grid, amplitude: float, rho: float, mu: float):
    """Exact velocity and body force of the manufactured steady flow in the closed box [0, L]^3.

    Stream function psi = A S(x) S(y) S(z), S(t) = sin^2(pi t / L); u = dpsi/dy, v = -dpsi/dx,
    w = 0: divergence-free, zero on every wall, and steady under f = rho (u.grad) u - mu lap u
    with a constant pressure. Derivatives are written out by hand (S' , S'', S''').
    """
    L = grid.extent_cm[0]
    k = np.pi / L

    def s(t, order):
        return {0: np.sin(k * t) ** 2, 1: k * np.sin(2 * k * t), 2: 2 * k * k * np.cos(2 * k * t),
                3: -4 * k ** 3 * np.sin(2 * k * t)}[order]

    fields = []
    for axis in range(2):
        x, y, z = np.meshgrid(*grid.face_coordinates(axis), indexing="ij")
        u = amplitude * s(x, 0) * s(y, 1) * s(z, 0)
        v = -amplitude * s(x, 1) * s(y, 0) * s(z, 0)
        if axis == 0:
            value = u
            lap = amplitude * (s(x, 2) * s(y, 1) * s(z, 0) + s(x, 0) * s(y, 3) * s(z, 0) + s(x, 0) * s(y, 1) * s(z, 2))
            adv = u * amplitude * s(x, 1) * s(y, 1) * s(z, 0) + v * amplitude * s(x, 0) * s(y, 2) * s(z, 0)
        else:
            value = v
            lap = -amplitude * (s(x, 3) * s(y, 0) * s(z, 0) + s(x, 1) * s(y, 2) * s(z, 0) + s(x, 1) * s(y, 0) * s(z, 2))
            adv = -u * amplitude * s(x, 2) * s(y, 0) * s(z, 0) - v * amplitude * s(x, 1) * s(y, 1) * s(z, 0)
        fields.append((value, rho * adv - mu * lap))
    zero = np.zeros(grid.face_shape(2))
    fields.append((zero, zero))
    return fields


def manufactured_flow(device: str, precision: str, quick: bool) -> list[Row]:
    """Steady 3-D flow at Re = 10 in a closed box with a manufactured body force: advection,
    viscosity and projection together converge at second order to the exact velocity."""
    sizes = [8, 12, 16] if quick else [8, 12, 16, 24, 32]
    L = 0.01
    reynolds = 10.0
    speed = reynolds * MU_POISE / L
    errors = []
    for n in sizes:
        h = L / n
        t_end = 0.4 * L * L / MU_POISE
        dt, steps = _dt_for(t_end, h, MU_POISE)
        table = {
            "name": "manufactured", "precision": precision,
            "grid": {"cells": [n, n, n], "h_cm": h},
            "fluid": {"density_g_cm3": 1.0, "viscosity_poise": MU_POISE},
            "time": {"dt_s": dt, "end_time_s": t_end},
            "pressure_solver": {"rtol": TIGHT_RTOL[precision], "max_iterations": 5000},
            "boundary": {"inlet": {"shape": "none"}, "outlet": {"shape": "none"}},
        }
        scene = parse_section(Scene, table, "<manufactured>")
        solver = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
        _, np_real = real_types(precision)
        exact_fields = _manufactured(solver.grid, speed * L / np.pi, 1.0, MU_POISE)
        for a, (_, force) in enumerate(exact_fields):
            solver.state.force[a].assign(force.astype(np_real))
        for _ in range(steps):
            solver.step(dt, 0.0, 0.0)
        num = sum(np.sum((q - e) ** 2) for q, (e, _) in zip(solver.velocity_numpy(), exact_fields))
        den = sum(np.sum(e ** 2) for e, _ in exact_fields)
        errors.append(float(np.sqrt(num / den)))
    return convergence("manufactured_flow", device, precision, "relative L2 error of u", [f"{n}^3" for n in sizes],
                       sizes, errors, ["Re 10 closed box; relative L2 of u"] * len(sizes),
                       bounds_of("manufactured_flow", precision))
