"""Verification of the immersed-boundary coupling against exact answers."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import scipy.optimize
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
from zfwarp.structure.builders.membrane import (ICOSAHEDRON_FACES, ICOSAHEDRON_POINTS, enclosed_volume_cm3,
                                                triangle_edges)
from zfwarp.structure.model import LAW_LINEAR
from zfwarp.timestepping.integrator import IBIntegrator
from zfwarp.timestepping.stability import StabilityMonitor
from zfwarp.verification.registry import bound, bounds_of, judged
from zfwarp.verification.rows import Row, convergence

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
    """Each kernel's discrete moment conditions at 1000 random offsets, to a few units of rounding."""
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
        rows.append(judged("delta_moments", device, "float64", kernel, worst, "; ".join(notes) + "; phi >= 0"))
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
        rows.append(judged("ib_adjoint", device, precision, kernel, abs(lhs - rhs) / abs(rhs),
                           "200 random points, some within the support of a wall"))
    return rows


def ib_interp_order(device: str, precision: str, quick: bool) -> list[Row]:
    """Interpolating a smooth field converges at second order (every kernel here has the sum and
    first-moment conditions, so the error is the second moment's: O(h^2))."""
    real, np_real = real_types(precision)
    vec = wp.vec3d if precision == "float64" else wp.vec3f
    sizes = [16, 32, 64] if quick else [16, 32, 64, 128]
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
        rows += convergence("ib_interp_order", device, precision, f"{kernel}: max error of sin-cos-cos at 100 points",
                            [f"{kernel} {n}^3" for n in sizes], sizes, errors, [""] * len(sizes),
                            bounds_of("ib_interp_order", precision), kernel)
    return rows


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere triangulation: the membrane builders' icosahedron subdivided ``level`` times, each
    new point pushed onto the sphere as it is made (the builders' geodesic sphere pushes them once, at
    the end: other points). (vertices, triangles)."""
    points = [v / np.linalg.norm(v) for v in ICOSAHEDRON_POINTS]
    faces = [tuple(int(i) for i in face) for face in ICOSAHEDRON_FACES]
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


def icosphere_level(radius_cm: float, spacing_cm: float) -> int:
    """The fewest subdivisions of the icosahedron that bring its edges to ``spacing_cm`` or less."""
    level = 0
    while 1.1 * radius_cm * 4.0 / (2 ** level * 3.8) > spacing_cm:  # icosahedron edge ~1.05 R
        level += 1
    return level


def sphere_membrane(centre, radius_cm: float, spacing_cm: float, sigma_dyn_cm: float):
    """A closed spherical membrane: linear springs of rest length 1e-3 of an edge (nearly uniform
    tension) along the edges of an icosphere with edges at most ``spacing_cm``, the tension set so
    that the membrane's isotropic tension (sum of T L over twice the area) is ``sigma_dyn_cm``.
    Returns (body, triangles)."""
    unit, tri = icosphere(icosphere_level(radius_cm, spacing_cm))
    edges = triangle_edges(tri)
    points = np.asarray(centre) + radius_cm * unit
    length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
    rest = 1e-3 * length
    tension = sigma_dyn_cm * 2.0 * 4.0 * np.pi * radius_cm ** 2 / np.sum(length)  # one T for every link
    kappa = tension / (length / rest - 1.0)
    body = LagrangianBody(points, edges, np.full(len(edges), LAW_LINEAR), rest, kappa,
                          np.zeros(len(edges)), np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))
    return body, tri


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
    tension sigma it is Laplace's 2 sigma / R. Two rows a grid: the measured jump (mean p inside
    minus outside, 3 cells away from the membrane) against dp_exact, and the enclosed volume's
    drift over the run. Neither is a power law in h (the jump's error is 1e-3 at 16 cells and a few
    1e-4 above), so each grid has its own tolerance and no order is fitted."""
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
        volume0 = enclosed_volume_cm3(body.points_cm, tri)
        steps = 100
        for _ in range(steps):
            integrator.step(dt, 0.0, 0.0)
        x = integrator.positions_numpy()
        length = np.linalg.norm(x[body.link_ends[:, 1]] - x[body.link_ends[:, 0]], axis=1)
        tension = body.link_kappa_dyn * (length / body.link_rest_length_cm - 1.0)
        volume = enclosed_volume_cm3(x, tri)
        dp_exact = float(np.sum(tension * length)) / (3.0 * volume)
        p = fluid.pressure_numpy()
        c = [fluid.grid.cell_centres(a) - centre[a] for a in range(3)]
        rr = np.sqrt(c[0][:, None, None] ** 2 + c[1][None, :, None] ** 2 + c[2][None, None, :] ** 2)
        dp = p[rr < radius - 3 * h].mean() - p[rr > radius + 3 * h].mean()
        res = f"{n}^3, {len(x)} points"
        rows.append(judged("membrane_laplace", device, precision, f"{res} pressure jump", abs(dp / dp_exact - 1.0),
                           f"dp {dp:.5g} vs virial {dp_exact:.5g} (Laplace 2 sigma/R {2 * SIGMA_DYN_CM / radius:.5g}) "
                           "dyn/cm^2"))
        rows.append(judged("membrane_laplace", device, precision, f"{res} volume drift", abs(volume / volume0 - 1.0),
                           f"|V / V0 - 1| after {steps} steps of {dt:.3g} s"))
    return rows


def volume_gradient(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """d enclosed_volume_cm3 / d points."""
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    grad = np.zeros_like(points)
    for corner, term in zip(tri.T, (np.cross(b, c), np.cross(c, a), np.cross(a, b))):
        np.add.at(grad, corner, term / 6.0)
    return grad


@lru_cache(maxsize=None)
def network_equilibrium(level: int) -> np.ndarray:
    """The equilibrium of sphere_membrane's spring network (radius 1, icosphere level ``level``) at
    its icosphere's enclosed volume, centred on the origin (host, scipy; read-only).

    The network's elastic energy is minimized over shapes scaled to that volume (the pressure is
    the constraint's multiplier), with L-BFGS from the icosphere. The shape does not depend on the
    tension, and at another volume it scales by the cube root of the volume ratio (the springs' rest
    lengths are 1e-3 of the links: the mean radius scales so to 4e-11 at 5e-4 of volume)."""
    body, tri = sphere_membrane(np.zeros(3), 1.0, 1.5 * 1.1 * 4.0 / (2 ** level * 3.8), 1.0)
    ends, rest = body.link_ends, body.link_rest_length_cm
    stiffness = body.link_kappa_dyn / rest
    start = body.points_cm
    volume = enclosed_volume_cm3(start, tri)

    def scaled(flat):
        z = flat.reshape(-1, 3)
        z = z - z.mean(axis=0)
        return z, (volume / enclosed_volume_cm3(z, tri)) ** (1.0 / 3.0)

    def energy(flat):
        z, scale = scaled(flat)
        d = scale * (z[ends[:, 1]] - z[ends[:, 0]])
        length = np.linalg.norm(d, axis=1)
        pull = (stiffness * (length - rest) / length)[:, None] * d
        grad_x = np.zeros_like(z)
        np.add.at(grad_x, ends[:, 1], pull)
        np.add.at(grad_x, ends[:, 0], -pull)
        d_scale = -scale / (3.0 * enclosed_volume_cm3(z, tri)) * volume_gradient(z, tri)
        grad_z = scale * grad_x + np.sum(grad_x * z) * d_scale
        return 0.5 * np.sum(stiffness * (length - rest) ** 2), (grad_z - grad_z.mean(axis=0)).ravel()

    e0 = energy(start.ravel())[0]
    result = scipy.optimize.minimize(lambda f: tuple(v / e0 for v in energy(f)), start.ravel(), jac=True,
                                     method="L-BFGS-B", options={"maxiter": 5000, "gtol": 1e-13, "ftol": 1e-16})
    z, scale = scaled(result.x)
    x = scale * z
    x.setflags(write=False)
    return x


def membrane_relaxation(device: str, precision: str, quick: bool) -> list[Row]:
    """The membrane of membrane_laplace released from an ellipsoid (stretched 1.3 times along x at
    the same volume) in a closed box of fluid at rest, IB_4, run for 32 relaxation times
    mu R / sigma: the shape overshoots (aspect ratio down to 0.95 to 0.97) and creeps back.

    The reference is the spring network's own equilibrium (``network_equilibrium``), not the sphere:
    its points lie 0.13% apart in radius and their mean distance is 1.69e-4 (2562 points) to 1.75e-4
    (10242) below the icosphere's radius at the same volume, at any h. Against the sphere of the
    enclosed volume that offset was half of the radius error and it did not shrink with h. Three
    rows a grid:
    - volume: the largest |V / V0 - 1| over the run. The points move with the interpolated
      velocity, whose divergence is not zero, so a membrane carrying a pressure jump leaks: after
      the first oscillation at 1.4e-3 to 1.6e-3 of V0 a millisecond from 12 to 24 cells and 1.1e-3
      at 32, the same at dt / 4 and with 4 times the points (docs/ib.md).
    - radius: the final mean distance of the points from their centroid against the equilibrium's
      at the final volume: the relaxed membrane is the network's equilibrium, leak aside.
    - shape: |aspect ratio - 1| at the end (the equilibrium's is 1): what is left of the
      relaxation, which is slower on coarser grids.
    None of the three is a power law in h, so each grid has its own tolerance and no order is
    fitted."""
    sizes = [12, 16] if quick else [12, 16, 20, 24, 32]  # 20 costs as much as 12 and 16 together
    width = 1.0e-2
    radius = 0.3 * width
    stretch = np.array([1.3, 1.3 ** -0.5, 1.3 ** -0.5])
    t_end = 32.0 * MU_POISE * radius / SIGMA_DYN_CM
    rows = []
    for n in sizes:
        h = width / n
        dt = t_end / int(np.ceil(t_end / (0.9 * h * h / (6 * MU_POISE))))
        fluid = closed_box(n, width, dt, precision, device, 1e-10)
        centre = np.full(3, width / 2)
        body, tri = sphere_membrane(centre, radius, 0.5 * h, SIGMA_DYN_CM)
        volume_sphere = enclosed_volume_cm3(body.points_cm, tri)
        body.points_cm = centre + (body.points_cm - centre) * stretch
        volume0 = enclosed_volume_cm3(body.points_cm, tri)
        integrator = IBIntegrator(fluid, IBStructure(body, precision, device), IBCoupling(fluid.grid, "IB_4", device))
        steps = int(round(t_end / dt))
        volume_change = 0.0
        for _ in range(steps):
            integrator.step(dt, 0.0, 0.0)
            x = integrator.positions_numpy()
            volume_change = max(volume_change, abs(enclosed_volume_cm3(x, tri) / volume0 - 1.0))
        volume_end = enclosed_volume_cm3(x, tri)
        equilibrium = np.linalg.norm(network_equilibrium(icosphere_level(radius, 0.5 * h)), axis=1)
        mean_ratio, spread_eq = equilibrium.mean(), equilibrium.std() / equilibrium.mean()
        radius_eq = mean_ratio * radius * (volume_end / volume_sphere) ** (1.0 / 3.0)
        distance = np.linalg.norm(x - x.mean(axis=0), axis=1)
        extent = x.max(axis=0) - x.min(axis=0)
        aspect = extent[0] / min(extent[1], extent[2])
        res = f"{n}^3, {len(x)} points"
        rows.append(judged("membrane_relaxation", device, precision, f"{res} volume", volume_change,
                           f"max |V / V0 - 1| over {steps} steps to {t_end:.2e} s; at the end "
                           f"{volume_end / volume0 - 1:.2e}"))
        rows.append(judged("membrane_relaxation", device, precision, f"{res} radius",
                           abs(distance.mean() / radius_eq - 1.0),
                           f"mean radius {distance.mean() * 1e4:.4f} um against the network's equilibrium at the final "
                           f"volume {radius_eq * 1e4:.4f} um ({mean_ratio - 1:.3e} of the icosphere's); spread "
                           f"{distance.std() / distance.mean():.2e} (equilibrium {spread_eq:.2e})"))
        rows.append(judged("membrane_relaxation", device, precision, f"{res} shape", abs(aspect - 1.0),
                           f"aspect ratio {aspect:.5f} at the end"))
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
    The IB wall has a width of about a cell, so the effective radius R_eff = (8 mu L Q / (pi dP))^(1/4)
    is R - c h with c near 0.6: the checked error is (R - R_eff) / R, first order in h (the flux
    error, 1 - (R_eff / R)^4, is in each row's note)."""
    sizes = [5, 6, 7] if quick else [5, 6, 8, 10, 12]  # tube radius in cells
    radius = 5.0e-3
    mu = 0.04
    dp = 10.0
    errors, notes = [], []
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
        errors.append((radius - r_eff) / radius)
        notes.append(f"Q {q:.4g} vs Hagen-Poiseuille {q_exact:.4g} cm^3/s (flux error {1 - q / q_exact:.3f}); "
                     f"R_eff = R - {(radius - r_eff) / h:.3f} h")
    return convergence("ib_tube_poiseuille", device, precision, "(R - R_eff) / R", [f"R = {c} h" for c in sizes],
                       sizes, errors, notes, bounds_of("ib_tube_poiseuille", precision))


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


# The stable dt each bisection found when the registry's tolerances were set (CPU, float64 and
# float32 alike): no closed form gives the constant of dt_max ~ sqrt(rho h^3 / sigma), so the limit
# is checked against the one measured, to within a step of the bisection.
RECORDED_STABLE_DT_S = {"12^3, 5 halvings": 1.8790e-6, "16^3, 5 halvings": 1.2205e-6,
                        "16^3, 7 halvings": 1.2205e-6, "24^3, 7 halvings": 6.4937e-7,
                        "16^3, 7 halvings, euler": 1.2205e-6}


def stability_limit(device: str, precision: str, quick: bool) -> list[Row]:
    """The largest stable dt of a stiff pressurized membrane (sigma = 2000 dyn/cm), found by a
    geometric bisection between 1e-2 and 1 times the viscous limit at two grid spacings; every
    unstable run must be stopped by the monitor itself. A row a grid: the stable dt against the one
    recorded (``RECORDED_STABLE_DT_S``), which it may miss by one step of the bisection (15% after 5
    halvings, 3.7% after 7); and the scaling exponent of dt_max with h, expected 1.5 (explicit IB
    with a membrane of fixed tension: dt ~ sqrt(rho h^3 / sigma))."""
    sizes = [12, 16] if quick else [16, 24]
    halvings = 5 if quick else 7
    sigma = 2000.0

    def bisect(n: int, scheme: str):
        viscous = (1.0e-2 / n) ** 2 / (6 * 0.04)
        lo, hi = 1e-2 * viscous, viscous
        if _stiff_sphere_run(n, hi, sigma, 200, device, precision, scheme):
            return hi, hi
        for _ in range(halvings):
            mid = math.sqrt(lo * hi)
            if _stiff_sphere_run(n, mid, sigma, 200, device, precision, scheme):
                lo = mid
            else:
                hi = mid
        return lo, hi

    def row(check: str, lo: float, hi: float, note: str) -> Row:
        return judged("stability_limit", device, precision, check, abs(lo / RECORDED_STABLE_DT_S[check] - 1.0),
                      f"stable dt {lo:.4g} s, unstable {hi:.4g} s, recorded {RECORDED_STABLE_DT_S[check]:.4g} s; "
                      f"{note}")

    limits = [bisect(n, "midpoint") for n in sizes]
    rows = [row(f"{n}^3, {halvings} halvings", lo, hi, f"viscous limit {(1e-2 / n) ** 2 / 0.24:.3g} s")
            for n, (lo, hi) in zip(sizes, limits)]
    scaling = math.log(limits[0][0] / limits[1][0]) / math.log(sizes[1] / sizes[0])
    band = bound("stability_limit", f"{sizes[0]},{sizes[1]} exponent", precision)
    rows.append(Row("stability_limit", device, precision, f"{sizes[0]},{sizes[1]} exponent",
                    abs(scaling - band.expected), band.within, scaling, abs(scaling - band.expected) <= band.within,
                    f"dt_max ~ h^{scaling:.2f}; expected {band.expected:g} +- {band.within:g}",
                    abs(band.measured - band.expected)))
    if not quick:  # the same membrane with forward Euler, for comparison with the midpoint rule
        lo, hi = bisect(sizes[0], "euler")
        rows.append(row(f"{sizes[0]}^3, {halvings} halvings, euler", lo, hi,
                        f"forward Euler (midpoint: {limits[0][0]:.4g} s)"))
    return rows
