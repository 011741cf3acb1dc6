"""Verification of the immersed-boundary coupling against exact answers."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from zfwarp.config.device import real_types
from zfwarp.config.errors import InstabilityError, SolverError
from zfwarp.config.parse import parse_section
from zfwarp.config.scene import Scene
from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.solver import FluidSolver
from zfwarp.kernels import delta
from zfwarp.structure.body import IBStructure, LagrangianBody
from zfwarp.structure.model import LAW_LINEAR
from zfwarp.timestepping.integrator import IBIntegrator
from zfwarp.timestepping.stability import StabilityMonitor
from zfwarp.verification.rows import Row, observed_order

# The discrete conditions each kernel satisfies exactly (r = x - j summed over the integers j).
# IB_5's second moment is its K; its sum of squares is a constant whose value is reported.
IB5_K = (38.0 - np.sqrt(69.0)) / 60.0
MOMENTS = {
    "IB_4": {"sum": 1.0, "first": 0.0, "squares": 3.0 / 8.0},
    "IB_5": {"sum": 1.0, "first": 0.0, "second": IB5_K, "third": 0.0, "squares": None},
    "BSPLINE_3": {"sum": 1.0, "first": 0.0, "second": 1.0 / 3.0, "third": 0.0},
}


def phi_values(kernel: str, r: np.ndarray, device: str) -> np.ndarray:
    out = wp.zeros(r.size, dtype=wp.float64, device=device)
    wp.launch(delta.phi_table, dim=r.size, device=device,
              inputs=[wp.array(r.ravel(), dtype=wp.float64, device=device), delta.KERNEL_NAMES[kernel], out])
    return out.numpy().reshape(r.shape)


def delta_moments(device: str, precision: str, quick: bool) -> list[Row]:
    """Each kernel's discrete moment conditions at 1000 random offsets, to 1e-12."""
    rows = []
    offsets = np.random.default_rng(3).random(1000)
    r = offsets[:, None] - np.arange(-4, 5)[None, :]
    for kernel, conditions in MOMENTS.items():
        phi = phi_values(kernel, r, device)
        sums = {"sum": phi.sum(1), "first": (r * phi).sum(1), "second": (r ** 2 * phi).sum(1),
                "third": (r ** 3 * phi).sum(1), "squares": (phi ** 2).sum(1)}
        worst = 0.0
        notes = []
        for name, expected in conditions.items():
            value = sums[name]
            target = value.mean() if expected is None else expected
            worst = max(worst, float(np.abs(value - target).max()))
            notes.append(f"{name} = {target:.12g}" if expected is None else name)
        negative = float(min(phi.min(), 0.0))
        worst = max(worst, -negative)
        rows.append(Row("delta_moments", device, "float64", kernel, worst, 1e-12, None, worst <= 1e-12,
                        "; ".join(notes) + "; phi >= 0"))
    return rows


def _random_setup(grid: Grid, n_points: int, seed: int, margin_cells: float = 3.0):
    rng = np.random.default_rng(seed)
    lo = np.array(grid.origin_cm) + margin_cells * grid.h_cm
    hi = np.array(grid.origin_cm) + np.array(grid.extent_cm) - margin_cells * grid.h_cm
    points = lo + (hi - lo) * rng.random((n_points, 3))
    return rng, points


def ib_adjoint(device: str, precision: str, quick: bool) -> list[Row]:
    """<S F, u> h^3 = <F, J u> for random points, forces and velocities (also near the walls)."""
    real, np_real = real_types(precision)
    vec = wp.vec3d if precision == "float64" else wp.vec3f
    grid = Grid((12, 10, 14), 1.0e-3, (-6.0e-3, -5.0e-3, 0.0))
    rows = []
    for kernel in delta.KERNEL_NAMES:
        rng, points = _random_setup(grid, 200, seed=11, margin_cells=-1.0)
        forces = rng.standard_normal((200, 3))
        coupling = IBCoupling(grid, kernel, device)
        f = [wp.zeros(grid.face_shape(a), dtype=real, device=device) for a in range(3)]
        u_np = [rng.standard_normal(grid.face_shape(a)) for a in range(3)]
        u = [wp.array(q.astype(np_real), dtype=real, device=device) for q in u_np]
        x = wp.array(points.astype(np_real), dtype=vec, device=device)
        coupling.spread(x, wp.array(forces.astype(np_real), dtype=vec, device=device), f)
        U = wp.zeros(200, dtype=vec, device=device)
        coupling.interpolate(x, u, U)
        lhs = sum(float(np.sum(fa.numpy().astype(np.float64) * ua)) for fa, ua in zip(f, u_np)) * grid.h_cm ** 3
        rhs = float(np.sum(forces * U.numpy().astype(np.float64)))
        err = abs(lhs - rhs) / abs(rhs)
        tol = 1e-12 if precision == "float64" else 1e-5
        rows.append(Row("ib_adjoint", device, precision, kernel, err, tol, None, err <= tol,
                        "200 random points, some within the support of a wall"))
    return rows


def ib_interp_order(device: str, precision: str, quick: bool) -> list[Row]:
    """Interpolating a smooth field converges at second order (every kernel here has the sum and
    first-moment conditions, so the error is the second moment's: O(h^2))."""
    real, np_real = real_types(precision)
    vec = wp.vec3d if precision == "float64" else wp.vec3f
    sizes = [8, 16, 32]
    L = 1.0e-2
    k = 2.0 * np.pi / L
    rng = np.random.default_rng(5)
    points = L * (0.3 + 0.4 * rng.random((100, 3)))  # well inside the box: no wall in any support
    exact = np.stack([np.sin(k * points[:, 0]) * np.cos(k * points[:, 1]) * np.cos(k * points[:, 2])] * 3, 1)
    rows = []
    for kernel in delta.KERNEL_NAMES:
        errors = []
        for n in sizes:
            grid = Grid((n, n, n), L / n)
            coupling = IBCoupling(grid, kernel, device)
            fields = []
            for a in range(3):
                x, y, z = np.meshgrid(*grid.face_coordinates(a), indexing="ij")
                fields.append(wp.array((np.sin(k * x) * np.cos(k * y) * np.cos(k * z)).astype(np_real),
                                       dtype=real, device=device))
            U = wp.zeros(len(points), dtype=vec, device=device)
            coupling.interpolate(wp.array(points.astype(np_real), dtype=vec, device=device), fields, U)
            errors.append(float(np.abs(U.numpy() - exact).max()))
        order = observed_order(errors, sizes)[-1]
        rows.append(Row("ib_interp_order", device, precision, f"{kernel} 8,16,32", errors[-1], 0.05, order,
                        errors[-1] <= 0.05 and order >= 1.8,
                        f"max error of sin-cos-cos at 100 points; errors {', '.join(f'{e:.2e}' for e in errors)}"))
    return rows


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere triangulation: an icosahedron subdivided ``level`` times. (vertices, triangles)."""
    t = (1.0 + 5 ** 0.5) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
             (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
             (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    points = [np.array(v, float) / np.linalg.norm(v) for v in verts]
    for _ in range(level):
        midpoint = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in midpoint:
                m = points[a] + points[b]
                points.append(m / np.linalg.norm(m))
                midpoint[key] = len(points) - 1
            return midpoint[key]

        new_faces = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new_faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new_faces
    return np.array(points), np.array(faces)


def sphere_membrane(centre, radius_cm: float, spacing_cm: float, sigma_dyn_cm: float):
    """A closed spherical membrane: linear springs of rest length 1e-3 of an edge (nearly uniform
    tension) along the edges of an icosphere with edges at most ``spacing_cm``, the tension set so
    that the membrane's isotropic tension (sum of T L over twice the area) is ``sigma_dyn_cm``.
    Returns (body, triangles)."""
    level = 0
    while 1.1 * radius_cm * 4.0 / (2 ** level * 3.8) > spacing_cm:  # icosahedron edge ~1.05 R
        level += 1
    unit, tri = icosphere(level)
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    points = np.asarray(centre) + radius_cm * unit
    length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
    rest = 1e-3 * length
    tension = sigma_dyn_cm * 2.0 * 4.0 * np.pi * radius_cm ** 2 / np.sum(length)  # one T for every link
    kappa = tension / (length / rest - 1.0)
    body = LagrangianBody(points, edges, np.full(len(edges), LAW_LINEAR), rest, kappa,
                          np.zeros(len(edges)), np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))
    return body, tri


def enclosed_volume(points: np.ndarray, tri: np.ndarray) -> float:
    return float(np.sum(np.einsum("ij,ij->i", points[tri[:, 0]], np.cross(points[tri[:, 1]], points[tri[:, 2]]))) / 6.0)


SIGMA_DYN_CM = 10.0  # about the leaflets' design tension p r
MU_POISE = 0.04


def closed_box(cells: int, width_cm: float, dt_s: float, precision: str, device: str,
               rtol_float64: float) -> FluidSolver:
    """A cubic box of fluid at rest with walls on every side (no lumen), for a membrane inside."""
    table = {
        "name": "closed_box", "precision": precision,
        "grid": {"cells": [cells] * 3, "h_cm": width_cm / cells},
        "fluid": {"density_g_cm3": 1.0, "viscosity_poise": MU_POISE},
        "time": {"dt_s": dt_s, "end_time_s": 1.0},
        "pressure_solver": {"rtol": rtol_float64 if precision == "float64" else 1e-6, "max_iterations": 5000},
        "boundary": {"inlet": {"shape": "none"}, "outlet": {"shape": "none"}},
    }
    return FluidSolver.from_scene(parse_section(Scene, table, "<closed_box>"), device, command="zfwarp.verify")


def membrane_laplace(device: str, precision: str, quick: bool) -> list[Row]:
    """A pressurized spherical membrane at rest in a closed box. At equilibrium the virial of the
    membrane forces balances the pressure exactly, 3 V dp = sum over links of T L (any closed
    shape, any mesh), so dp_exact follows from the final configuration; for a sphere of uniform
    tension sigma it is Laplace's 2 sigma / R. The measured jump (mean p inside minus outside,
    3 cells away from the membrane) must match within 5% on the finest grid, and the enclosed
    volume drift by less than 0.5% over the run."""
    sizes = [16, 24] if quick else [16, 32, 48]
    width = 1.0e-2
    radius = 0.3 * width
    rows = []
    for n in sizes:
        h = width / n
        dt = 0.25 * h * h / (6 * MU_POISE)
        fluid = closed_box(n, width, dt, precision, device, 1e-10)
        centre = np.full(3, width / 2)
        body, tri = sphere_membrane(centre, radius, 0.5 * h, SIGMA_DYN_CM)
        structure = IBStructure(body, precision, device)
        integrator = IBIntegrator(fluid, structure, IBCoupling(fluid.grid, "IB_5", device))
        volume0 = enclosed_volume(body.points_cm, tri)
        steps = 100
        for _ in range(steps):
            integrator.step(dt, 0.0, 0.0)
        x = integrator.positions_numpy()
        length = np.linalg.norm(x[body.link_ends[:, 1]] - x[body.link_ends[:, 0]], axis=1)
        tension = body.link_kappa_dyn * (length / body.link_rest_length_cm - 1.0)
        volume = enclosed_volume(x, tri)
        dp_exact = float(np.sum(tension * length)) / (3.0 * volume)
        p = fluid.pressure_numpy()
        c = [fluid.grid.cell_centres(a) - centre[a] for a in range(3)]
        rr = np.sqrt(c[0][:, None, None] ** 2 + c[1][None, :, None] ** 2 + c[2][None, None, :] ** 2)
        dp = p[rr < radius - 3 * h].mean() - p[rr > radius + 3 * h].mean()
        drift = abs(volume / volume0 - 1.0)
        err = float(abs(dp / dp_exact - 1.0))
        rows.append(Row("membrane_laplace", device, precision, f"{n}^3, {len(x)} points", err, 0.05, None,
                        drift <= 0.005 and err <= 0.05,
                        f"dp {dp:.5g} vs virial {dp_exact:.5g} (Laplace 2 sigma/R {2 * SIGMA_DYN_CM / radius:.5g}) "
                        f"dyn/cm^2; volume drift {drift:.1e} (<= 5e-3) over {steps} steps"))
    return rows


def membrane_relaxation(device: str, precision: str, quick: bool) -> list[Row]:
    """The membrane of membrane_laplace released from an ellipsoid (stretched 1.3 times along x at
    the same volume) in a closed box of fluid at rest, IB_4. The fluid is incompressible, so the
    enclosed volume V0 stays and the membrane relaxes to its sphere of that volume: vertices at
    R (V0 / V_sphere)^(1/3), with V_sphere the triangulated sphere's own volume (the stretch keeps
    a polyhedron's volume, so this is R; the smooth sphere's (3 V0 / 4 pi)^(1/3) is 0.07% less at
    2562 points, 0.02% at 10242). Two rows a grid: the largest relative volume change over the
    run, and the final mean distance of the points from their centroid against that radius.

    The run lasts 32 relaxation times mu R / sigma: the shape overshoots (aspect ratio down to
    0.95 to 0.97) and creeps back, to within 1% of round at 16 cells, 0.3% at 20 and 0.2% at 24 (quick:
    16 and 20 cells, the same 2562 points). Tolerances:
    an IB membrane that carries a pressure jump leaks, because the interpolated velocity is not
    divergence-free; IB_4 keeps that to a few 1e-4 of V0 over such a run, so 1% on the volume.
    The radius moves by a third of the volume change plus what is left of the shape, so 0.5%,
    with the points' spread about their mean radius below 1% and the aspect ratio within 2% of 1.
    The orders are reported, not required: the leak shrinks slowly and unevenly with h (docs/ib.md)."""
    sizes = [16, 20] if quick else [16, 24, 32]
    width = 1.0e-2
    radius = 0.3 * width
    stretch = np.array([1.3, 1.3 ** -0.5, 1.3 ** -0.5])
    t_end = 32.0 * MU_POISE * radius / SIGMA_DYN_CM
    results = []
    for n in sizes:
        h = width / n
        dt = t_end / int(np.ceil(t_end / (0.9 * h * h / (6 * MU_POISE))))
        fluid = closed_box(n, width, dt, precision, device, 1e-10)
        centre = np.full(3, width / 2)
        body, tri = sphere_membrane(centre, radius, 0.5 * h, SIGMA_DYN_CM)
        volume_sphere = enclosed_volume(body.points_cm, tri)
        body.points_cm = centre + (body.points_cm - centre) * stretch
        volume0 = enclosed_volume(body.points_cm, tri)
        radius_exact = radius * (volume0 / volume_sphere) ** (1.0 / 3.0)
        integrator = IBIntegrator(fluid, IBStructure(body, precision, device), IBCoupling(fluid.grid, "IB_4", device))
        steps = int(round(t_end / dt))
        volume_change = 0.0
        for _ in range(steps):
            integrator.step(dt, 0.0, 0.0)
            x = integrator.positions_numpy()
            volume_change = max(volume_change, abs(enclosed_volume(x, tri) / volume0 - 1.0))
        distance = np.linalg.norm(x - x.mean(axis=0), axis=1)
        extent = x.max(axis=0) - x.min(axis=0)
        results.append((n, len(x), steps, volume_change, abs(distance.mean() / radius_exact - 1.0),
                        distance.std() / distance.mean(), extent[0] / min(extent[1], extent[2])))
    volume_orders = observed_order([r[3] for r in results], sizes)
    radius_orders = observed_order([r[4] for r in results], sizes)
    rows = []
    for (n, points, steps, volume_change, radius_error, spread, aspect), v_order, r_order in zip(
            results, volume_orders, radius_orders):
        res = f"{n}^3, {points} points"
        shape = f"aspect ratio {aspect:.4f}, spread {spread:.1e}; {steps} steps to {t_end:.2e} s"
        rows.append(Row("membrane_relaxation", device, precision, res, volume_change, 0.01, v_order,
                        volume_change <= 0.01, f"max |V / V0 - 1| over the run; {shape}"))
        rows.append(Row("membrane_relaxation", device, precision, res, radius_error, 0.005, r_order,
                        radius_error <= 0.005 and spread <= 0.01 and abs(aspect - 1.0) <= 0.02,
                        f"|mean radius / {radius_exact * 1e4:.2f} um - 1| at the end; {shape} "
                        "(spread <= 1e-2, aspect within 2%)"))
    return rows


def target_tube(grid: Grid, radius_cm: float, stiffness_dyn_cm: float, spacing_fraction: float = 0.5) -> LagrangianBody:
    """A rigid tube along z through the whole box: rings of target points (no links)."""
    h = grid.h_cm
    centre = np.array(grid.origin_cm[:2]) + 0.5 * np.array(grid.extent_cm[:2])
    m = int(np.ceil(2 * np.pi * radius_cm / (spacing_fraction * h)))
    levels = int(round(grid.extent_cm[2] / (spacing_fraction * h)))
    theta = 2 * np.pi * np.arange(m) / m
    z = grid.origin_cm[2] + (np.arange(levels) + 0.5) * grid.extent_cm[2] / levels
    Z, T = np.meshgrid(z, theta, indexing="ij")
    points = np.stack([centre[0] + radius_cm * np.cos(T), centre[1] + radius_cm * np.sin(T), Z], -1).reshape(-1, 3)
    n = len(points)
    return LagrangianBody(points, np.zeros((0, 2), int), np.zeros(0, int), np.zeros(0), np.zeros(0), np.zeros(0),
                          np.arange(n), np.full(n, stiffness_dyn_cm), points.copy())


def ib_tube_poiseuille(device: str, precision: str, quick: bool) -> list[Row]:
    """A rigid tube of target points in a box, driven by a pressure difference between disc lumens
    of the tube's radius: the flux approaches Hagen-Poiseuille pi R^4 dP / (8 mu L) as h shrinks.
    Reported: the error and the effective radius R_eff = (8 mu L Q / (pi dP))^(1/4) at three
    resolutions. The IB wall has a width of about a cell, so R - R_eff is O(h): the tolerance is the
    flux error of R_eff = R - 1.5 h, and the observed order of R - R_eff must be at least 0.8 (with
    a refinement ratio of 1.5, a 3% change of (R - R_eff)/h moves the estimate by 0.07)."""
    sizes = [6, 8] if quick else [6, 8, 12]   # tube radius in cells
    radius = 5.0e-3
    mu = 0.04
    dp = 10.0
    errors, rows = [], []
    for cells_per_radius in sizes:
        h = radius / cells_per_radius
        n = 2 * cells_per_radius + 8
        nz = 8
        t_end = 2.0 * radius ** 2 / mu  # the slowest pipe mode has decayed by exp(-11.6)
        dt = 0.9 * h * h / (6 * mu)
        steps = int(np.ceil(t_end / dt))
        lumen = {"shape": "disc", "radius_cm": radius}
        table = {
            "name": "tube", "precision": precision,
            "grid": {"cells": [n, n, nz], "h_cm": h, "origin_cm": [-n * h / 2, -n * h / 2, 0.0]},
            "fluid": {"density_g_cm3": 1.0, "viscosity_poise": mu},
            "time": {"dt_s": dt, "end_time_s": t_end},
            "pressure_solver": {"rtol": 1e-10 if precision == "float64" else 1e-6, "max_iterations": 5000},
            "boundary": {"inlet": {**lumen, "pressure_mmhg": dp / 1333.22}, "outlet": {**lumen, "pressure_mmhg": 0.0}},
        }
        scene = parse_section(Scene, table, "<tube>")
        fluid = FluidSolver.from_scene(scene, device, command="zfwarp.verify")
        structure = IBStructure(target_tube(fluid.grid, radius, 50.0), precision, device)
        integrator = IBIntegrator(fluid, structure, IBCoupling(fluid.grid, "IB_5", device))
        for _ in range(steps):
            integrator.step(dt, dp, 0.0)
        length = nz * h
        q = fluid.flux_z(nz // 2)
        q_exact = np.pi * radius ** 4 * dp / (8 * mu * length)
        r_eff = (8 * mu * length * q / (np.pi * dp)) ** 0.25
        errors.append(radius - r_eff)
        rows.append([cells_per_radius, abs(q / q_exact - 1.0), r_eff, h, q, q_exact])
    out = []
    for (cells, err, r_eff, h, q, q_exact), order in zip(rows, observed_order(errors, sizes)):
        tol = 1.0 - (1.0 - 1.5 / cells) ** 4
        passed = err <= tol and (order is None or order >= 0.8)
        out.append(Row("ib_tube_poiseuille", device, precision, f"R = {cells} h", err, tol, order, passed,
                       f"Q {q:.4g} vs Hagen-Poiseuille {q_exact:.4g} cm^3/s; R_eff = R - {(radius - r_eff) / h:.2f} h; "
                       "order of R - R_eff >= 0.8"))
    return out


def _stiff_sphere_run(n: int, dt: float, sigma: float, steps: int, device: str, precision: str,
                      scheme: str = "midpoint") -> bool:
    """True when the pressurized sphere runs ``steps`` steps of ``dt`` without the monitor tripping."""

    width = 1.0e-2
    h = width / n
    fluid = closed_box(n, width, dt, precision, device, 1e-8)
    body, _ = sphere_membrane(np.full(3, width / 2), 0.3 * width, 0.5 * h, sigma)
    # perturb the sphere (an ellipsoid) so that the membrane oscillates
    body.points_cm[:] = width / 2 + (body.points_cm - width / 2) * np.array([1.1, 1.0, 1.0 / 1.1])
    integrator = IBIntegrator(fluid, IBStructure(body, precision, device), IBCoupling(fluid.grid, "IB_5", device),
                              scheme)
    monitor = StabilityMonitor(max_speed_cm_s=1.0e3, every=5)
    try:
        for step in range(1, steps + 1):
            integrator.step(dt, 0.0, 0.0)
            if monitor.due(step):
                monitor.check(step, integrator.time_s, dt, fluid.state.velocity, integrator.positions)
    except InstabilityError:
        return False
    except Exception as err:  # a CG that cannot converge on a blown-up field is also instability

        if isinstance(err, SolverError):
            return False
        raise
    return True


def stability_limit(device: str, precision: str, quick: bool) -> list[Row]:
    """The largest stable dt of a stiff pressurized membrane (sigma = 2000 dyn/cm), found by
    bisection at two grid spacings; every unstable run must be stopped by the monitor itself.
    The row's error is the bisection's relative bracket width; the order is the scaling exponent
    of dt_max with h (explicit IB with a membrane of fixed tension: about 1.5, from
    dt ~ sqrt(rho h^3 / sigma))."""
    sizes = [12, 16] if quick else [16, 24]
    sigma = 2000.0

    def bisect(n: int, scheme: str):
        viscous = (1.0e-2 / n) ** 2 / (6 * 0.04)
        lo, hi = 1e-2 * viscous, viscous
        if _stiff_sphere_run(n, hi, sigma, 200, device, precision, scheme):
            return hi, hi
        for _ in range(5 if quick else 7):
            mid = math.sqrt(lo * hi)
            if _stiff_sphere_run(n, mid, sigma, 200, device, precision, scheme):
                lo = mid
            else:
                hi = mid
        return lo, hi

    limits = [bisect(n, "midpoint") for n in sizes]
    hs = [1.0e-2 / n for n in sizes]
    scaling = math.log(limits[0][0] / limits[1][0]) / math.log(hs[0] / hs[1])
    rows = []
    for n, (lo, hi) in zip(sizes, limits):
        width = hi / lo - 1.0
        last = n == sizes[-1]
        rows.append(Row("stability_limit", device, precision, f"{n}^3", width, 0.5, scaling if last else None,
                        width <= 0.5 and lo < hi and (not last or 1.0 <= scaling <= 2.5),
                        f"stable dt {lo:.3g} s, unstable {hi:.3g} s (viscous limit {(1e-2 / n) ** 2 / 0.24:.3g} s); "
                        f"dt_max ~ h^{scaling:.2f} (1 to 2.5 required)"))
    if not quick:  # the same membrane with forward Euler, for comparison with the midpoint rule
        lo, hi = bisect(sizes[0], "euler")
        rows.append(Row("stability_limit", device, precision, f"{sizes[0]}^3 euler", hi / lo - 1.0, 0.5, None,
                        hi / lo - 1.0 <= 0.5 and lo < hi,
                        f"forward Euler: stable dt {lo:.3g} s, unstable {hi:.3g} s (midpoint: {limits[0][0]:.3g} s)"))
    return rows
