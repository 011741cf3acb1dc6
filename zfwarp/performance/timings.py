"""Kernel and step timings for ``zfwarp bench``: a timer that synchronises the device, the bench
scenes, and the rows of each group (pressure solves, the fluid step and its phases, the captured
valve step, the immersed-boundary kernels), each with the least bytes it must move."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from zfwarp.config.device import real_types
from zfwarp.config.parse import parse_section
from zfwarp.config.scene import Scene
from zfwarp.config.units import mmhg_to_dyn_cm2
from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.boundary import FluidBoundary
from zfwarp.fluid.config import DampingConfig
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.poisson import PressureSolver
from zfwarp.fluid.solver import FluidSolver
from zfwarp.kernels.mac import FLUID
from zfwarp.structure.body import IBStructure, LagrangianBody
from zfwarp.structure.model import LAW_EXPONENTIAL
from zfwarp.timestepping import FSIModel, scene_structure


class Timer:
    """Mean milliseconds of ``fn`` over ``repeat`` calls after one warm-up call (CUDA events on GPU)."""

    def __init__(self, device: str):
        import warp as wp

        self.wp = wp
        self.device = device
        self.is_cuda = wp.get_device(device).is_cuda

    def __call__(self, fn, repeat: int) -> float:
        wp = self.wp
        fn()
        wp.synchronize_device(self.device)
        if self.is_cuda:
            start, end = wp.Event(self.device, enable_timing=True), wp.Event(self.device, enable_timing=True)
            wp.record_event(start)
            for _ in range(repeat):
                fn()
            wp.record_event(end)
            wp.synchronize_device(self.device)
            return wp.get_event_elapsed_time(start, end) / repeat
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        wp.synchronize_device(self.device)
        return 1e3 * (time.perf_counter() - t0) / repeat


def bench_scene(cells, precision: str):
    """A tube-like fluid scene on the given grid: disc lumens, damping outside, h = 5 um."""

    h = 5.0e-4
    nx, ny, nz = cells
    radius = 0.35 * min(nx, ny) * h
    lumen = {"shape": "disc", "radius_cm": radius}
    table = {
        "name": "bench", "precision": precision,
        "grid": {"cells": list(cells), "h_cm": h, "origin_cm": [-nx * h / 2, -ny * h / 2, 0.0]},
        "fluid": {"density_g_cm3": 1.0, "viscosity_poise": 0.04},
        "time": {"dt_s": 5.0e-7, "end_time_s": 1.0},
        "pressure_solver": {"rtol": 1e-6 if precision == "float32" else 1e-8, "max_iterations": 5000},
        "boundary": {"inlet": {**lumen, "pressure_mmhg": 1.0}, "outlet": {**lumen, "pressure_mmhg": 0.0}},
        "damping": {"outside_radius_cm": radius},
    }
    return parse_section(Scene, table, "<bench>")


def pressure_solvers(scene, real, device: str):
    """A function preconditioner -> a PressureSolver of ``scene``'s pressure system (its grid,
    lumens, solid cells and rtol; the damping does not enter it), and a random right-hand side
    that is zero in the solid cells (whose residual the CG never reduces)."""
    import warp as wp

    grid = Grid.from_config(scene.grid)
    boundary = FluidBoundary.from_config(grid, scene.boundary, DampingConfig(), scene.fluid.density_g_cm3,
                                         scene.time.dt_s)
    flags = boundary.cell_flags(grid.shape)
    as_device = lambda a, dtype: wp.array(a, dtype=dtype, device=device)  # noqa: E731
    lumen_lo, lumen_hi = (as_device(m.astype(np.int32), wp.int32) for m in (boundary.lumen_lo, boundary.lumen_hi))
    flags_device = as_device(flags, wp.uint8)
    rtol = scene.pressure_solver.rtol

    def make(preconditioner: str):
        return PressureSolver(grid, lumen_lo, lumen_hi, real, device, rtol=rtol, max_iterations=5000,
                              singular=boundary.singular, flags=flags_device, preconditioner=preconditioner)

    rhs = np.random.default_rng(0).standard_normal(grid.n_cells) * ((flags & FLUID) != 0).ravel()
    return make, rhs


# what ``block_ms`` times at once: 10 CG iterations, or 10 copies of a launch
TIMING_BLOCK = 10


def block_ms(timer, enqueue_block, device: str, repeat: int) -> float:
    """``enqueue_block`` (which enqueues TIMING_BLOCK of something) timed and divided by TIMING_BLOCK: on
    the GPU as one captured CUDA graph, so that the device's own time is timed, not the host's launch
    rate."""
    import warp as wp

    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as capture:
            enqueue_block()
        graph = capture.graph
        return timer(lambda: wp.capture_launch(graph), max(1, repeat // 5)) / TIMING_BLOCK
    return timer(enqueue_block, max(1, repeat // 5)) / TIMING_BLOCK


def iteration_ms(timer, poisson, repeat: int) -> float:
    """One CG iteration of ``poisson``: a block of iterations (a CUDA graph on the GPU), timed, divided."""
    return block_ms(timer, lambda: poisson._iterate(TIMING_BLOCK), poisson.device, repeat)


def bench_pressure(record, timer, poisson, rhs, repeat: int, suffix: str = "") -> None:
    """One CG iteration (a block of 10, a CUDA graph on the GPU) and one full solve from a zero
    guess on ``rhs``, for ``poisson``'s preconditioner; the rows are named with ``suffix``."""
    import warp as wp

    n_cells, word = poisson.size, np.dtype(np.float32 if poisson.real == wp.float32 else np.float64).itemsize
    if poisson.multigrid is None:
        # K1 reads p, writes Ap; K2 reads x, p, r, Ap, writes x, r; K3 reads r, p, writes p
        passes, what = 11, f"3 fused kernels, Jacobi, {poisson.cells_per_thread} cells a thread"
    else:
        # fine level: K1 2, K2 + first sweep 7, restriction 2, prolongation + last sweep 3, K3 3; the
        # coarse levels add about 2 (8 arrays on 1/8 of the cells, summed over the levels)
        shapes = " > ".join("x".join(str(m) for m in shape) for shape in poisson.multigrid.shapes)
        passes, what = 19, f"multigrid V-cycle, {len(poisson._iteration)} kernels: {shapes}"
    record(f"cg_iteration{suffix}", iteration_ms(timer, poisson, repeat), passes * n_cells * word, what)
    values = rhs.astype(np.float32 if word == 4 else np.float64)

    def cold_solve():
        poisson.solution.zero_()
        poisson.rhs.assign(values)
        poisson.solve()

    ms = timer(cold_solve, max(1, repeat // 10))
    iterations = poisson.iterations[-1]
    record(f"pressure_solve{suffix}", ms, iterations * passes * n_cells * word,
           f"{poisson.preconditioner}: random right-hand side, zero start, rtol {poisson.rtol:g}: "
           f"{iterations} iterations")
    if poisson.multigrid is not None:  # after the solve: the repeated launches leave its vectors changed
        for index, cmd in enumerate(poisson._iteration):
            record(f"cg_iteration{suffix}_launch{index:02d}", launch_ms(timer, cmd, poisson.device, repeat), None,
                   f"{cmd.kernel.key} over {'x'.join(str(m) for m in cmd.bounds.shape)} threads")


def launch_ms(timer, cmd, device: str, repeat: int) -> float:
    """One recorded launch alone: a block of copies (a CUDA graph on the GPU), timed, divided."""
    def copies():
        for _ in range(TIMING_BLOCK):
            cmd.launch()

    return block_ms(timer, copies, device, repeat)


def bench_step(record, timer, scene, device: str, repeat: int, n_cells: int) -> None:
    """A scene's whole FSI step and its phases, each timed alone on the run's own arrays after 20
    steps from rest: the coupled step, the fluid step (momentum and the warm-started pressure solve),
    the structure forces, one spreading, one interpolation (the midpoint
    rule does two a step) and the three boundary fluxes. The phases do not add up to the step
    exactly: the step also moves the points and, on the GPU, waits for the host between launches. The
    step is timed twice where it can be captured: as one graph (``fsi_step``) and launched kernel by
    kernel (``fsi_step_launched``, the arrays the phases are timed on)."""

    model, _ = scene_structure(scene)
    for graph in (True, False):
        sim = FSIModel.from_scene(scene, device=device, structure=model, graph=None if graph else False)
        if graph and not sim.graph:
            continue
        for _ in range(20):
            sim.step()
        poisson = sim.fluid.poisson
        before = len(poisson.iterations)
        how = "one captured graph a step" if graph else "launched kernel by kernel"
        step_ms = timer(sim.step, repeat)
        if graph:  # a captured step's solves are read back at its block's end (launched: every step)
            while sim.steps_into_block:
                sim.step()
        record("fsi_step" if graph else "fsi_step_launched", step_ms, None,
               f"{scene.name}: the whole coupled step, {how}, "
               f"{float(np.mean(poisson.iterations[before:])):.1f} CG iterations")
        block = sim.outlet_every_steps
        if graph and block > 1:
            record("fsi_step_block", timer(lambda: sim.advance(block), repeat) / block, None,
                   f"{scene.name}: the whole coupled step, a block of {block} steps one captured graph")
    p_v, p_ao, dt = sim.last.p_v_dyn_cm2, sim.last.p_ao_dyn_cm2, sim.dt_s
    before = len(poisson.iterations)
    record("fluid_step", timer(lambda: sim.fluid.step(dt, p_v, p_ao), repeat), None,
           f"momentum, projection, the warm-started pressure solve ({scene.pressure_solver.preconditioner}, "
           f"{float(np.mean(poisson.iterations[before:])):.1f} iterations, {n_cells} cells)")
    if sim.integrator is not None:
        x, coupling, structure = sim.integrator.positions, sim.integrator.coupling, sim.structure
        forces = structure.compute_forces(x)
        n = structure.n_points
        record("structure_forces", timer(lambda: structure.compute_forces(x), repeat), None, f"{n} points")
        record("spread", timer(lambda: coupling.spread(x, forces, sim.fluid.state.force), repeat), None,
               f"{scene.ib.delta}, {coupling.spreading}")
        u = structure.new_points()
        record("interpolate", timer(lambda: coupling.interpolate(x, sim.fluid.state.velocity, u), repeat), None,
               f"{scene.ib.delta}; the {scene.ib.scheme} rule does "
               f"{2 if scene.ib.scheme == 'midpoint' else 1} a step")
    record("boundary_fluxes", timer(sim.fluxes_ml_s, repeat), None, "inlet, annulus and outlet, read to the host")


def tube_lattice(n_points: int, radius_cm: float, z_range_cm, spacing_cm: float):
    """Points on a cylinder (384 around, 3 radial layers, levels along z) like the test chamber's
    tube, with ring, radial and axial links between neighbours: the IB benchmarks' structure."""
    around, layers = 384, 3
    levels = max(2, n_points // (around * layers))
    theta = 2 * np.pi * np.arange(around) / around
    r = radius_cm + spacing_cm * np.arange(layers)
    z = np.linspace(z_range_cm[0], z_range_cm[1], levels)
    L, R, T = np.meshgrid(z, r, theta, indexing="ij")
    points = np.stack([R * np.cos(T), R * np.sin(T), L], -1).reshape(-1, 3)
    index = np.arange(points.shape[0]).reshape(levels, layers, around)
    links = [np.stack([index.ravel(), np.roll(index, -1, 2).ravel()], 1),
             np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], 1),
             np.stack([index[:-1].ravel(), index[1:].ravel()], 1)]
    return points, np.concatenate(links)


def ib_fields(cells, precision: str, device: str):
    """The grid of ``bench_scene`` and zero force and velocity face arrays: the IB rows without a
    fluid solver (``--only ib``)."""
    import warp as wp

    h = 5.0e-4
    grid = Grid(tuple(cells), h, (-cells[0] * h / 2, -cells[1] * h / 2, 0.0))
    real, _ = real_types(precision)
    faces = lambda: [wp.zeros(grid.face_shape(a), dtype=real, device=device) for a in range(3)]  # noqa: E731
    return grid, faces(), faces()


SORTED_SPREADING = {"chunked": "a chunk of sorted points summed in registers, one atomic a face",
                    "gather": "by gathering per face"}


def bench_ib(rows, record, timer, grid, force, velocity, device, precision, repeat, counts):
    """Link and target forces, spreading (atomic, chunked and gather) and interpolation (IB_5) on the
    fluid grid, for the paper's count of points (about 600k: valve and tube) and 100k; sorted by cell
    or shuffled. The chunked and gather rows include the binning and the sort (and the gather's
    offsets), rebuilt every call as they are every step; a ``_prep`` row times those alone, and each
    row's note gives its largest difference from the atomic spread, relative to the largest force
    density."""
    import warp as wp

    word = 4 if precision == "float32" else 8
    field_bytes = sum(int(np.prod(grid.face_shape(a))) for a in range(3)) * word
    radius = 0.3 * min(grid.extent_cm[:2])
    z_range = (grid.origin_cm[2] + 3 * grid.h_cm, grid.origin_cm[2] + grid.extent_cm[2] - 3 * grid.h_cm)
    coupling = IBCoupling(grid, "IB_5", device)
    chunked = IBCoupling(grid, "IB_5", device, spreading="chunked")
    gather = IBCoupling(grid, "IB_5", device, spreading="gather")
    sorted_spreadings = (chunked, gather)
    rng = np.random.default_rng(0)
    for count in counts:
        points, links = tube_lattice(count, radius, z_range, 0.5 * grid.h_cm)
        rest = 0.9 * np.linalg.norm(points[links[:, 1]] - points[links[:, 0]], axis=1)
        n, m = len(points), len(links)
        body = LagrangianBody(points, links, np.full(m, LAW_EXPONENTIAL), rest, np.full(m, 1e-3), np.full(m, 20.0),
                              np.arange(n), np.full(n, 1.0), points + 1e-5)
        for order in ("sorted", "shuffled"):
            if order == "sorted":  # by the linear index of the cell holding the point: z, then y, then x
                cell = np.floor((points - np.array(grid.origin_cm)) / grid.h_cm).astype(np.int64)
                perm = np.lexsort((cell[:, 0], cell[:, 1], cell[:, 2]))
            else:
                perm = rng.permutation(n)
            inverse = np.argsort(perm)
            ordered = LagrangianBody(points[perm], inverse[links], body.link_law, rest, body.link_kappa_dyn,
                                     body.link_eta, inverse[body.target_point], body.target_stiffness_dyn_cm,
                                     body.target_position_cm[body.target_point][perm])
            structure = IBStructure(ordered, precision, device)
            x = structure.positions
            vec_bytes = 3 * word
            ms = timer(lambda: structure.compute_forces(x), repeat)
            record(f"forces_{count // 1000}k_{order}", ms,
                   m * (2 * 4 + 4 + 3 * word + 2 * vec_bytes) + n * (2 * vec_bytes + 4 + word + vec_bytes),
                   f"{m} exponential links and {n} targets, atomic adds")
            f = structure.compute_forces(x)
            ms = timer(lambda: coupling.spread(x, f, force), repeat)
            record(f"spread_{count // 1000}k_{order}", ms, n * 2 * vec_bytes + 2 * field_bytes,
                   f"IB_5, {n} points x 3 components x 125 atomic adds")
            for other in sorted_spreadings:
                name = f"spread_{other.spreading}_{count // 1000}k_{order}"
                ms = timer(lambda: other.spread(x, f, force), repeat)
                difference = sorted_difference(coupling, other, x, f, force)
                record(name, ms, n * 2 * vec_bytes + 2 * field_bytes,
                       f"IB_5, {SORTED_SPREADING[other.spreading]}, with the sort each call; differs from atomic "
                       f"by {difference:.1e}")
                ms = timer(lambda: other.sort(x), repeat)
                record(f"{name}_prep", ms, None, f"{other.spreading}: the bins, radix sort and weights alone")
            if count == counts[-1] and order == "shuffled":  # the run length along z and the order, for tuning
                default = (gather.sorted_spreading.faces_per_thread, bool(gather.sorted_spreading.y_first))
                for faces in sorted({4, 8, 16, 32, 64, grid.shape[2] + 1}):
                    for y_first in (False, True):
                        if (faces, y_first) == default:
                            continue
                        gather.sorted_spreading.set_faces_per_thread(faces, y_first)
                        ms = timer(lambda: gather.spread(x, f, force), repeat)
                        record(f"spread_gather_{count // 1000}k_{order}_run{faces}{'y' if y_first else ''}", ms,
                               n * 2 * vec_bytes + 2 * field_bytes,
                               f"as spread_gather_{count // 1000}k_{order}, {faces} faces a thread"
                               + (", the threads of a run along y next to each other" if y_first else ""))
                gather.sorted_spreading.set_faces_per_thread(*default)
            u = structure.new_points()
            ms = timer(lambda: coupling.interpolate(x, velocity, u), repeat)
            record(f"interp_{count // 1000}k_{order}", ms, n * 2 * vec_bytes + field_bytes,
                   f"IB_5, {n} points x 3 components x 125 reads")
            sort = chunked.sort(x)
            ms = timer(lambda: chunked.interpolate(x, velocity, u, sort), repeat)
            record(f"interp_sorted_{count // 1000}k_{order}", ms, n * 2 * vec_bytes + field_bytes,
                   "IB_5 from the weights of a sorted spreading's sort (the step's interpolation at the "
                   "spreading's positions; the sort not included)")
    if wp.get_device(device).is_cuda:
        keys = wp.array(rng.integers(0, grid.n_cells, 2 * 600_000).astype(np.int32), dtype=wp.int32, device=device)
        values = wp.array(np.arange(2 * 600_000, dtype=np.int32), dtype=wp.int32, device=device)
        ms = timer(lambda: wp.utils.radix_sort_pairs(keys, values, 600_000), repeat)
        record("sort_600k", ms, 600_000 * 16, "radix sort of (cell, point) pairs: the cost of sorting each step")


def sorted_difference(atomic, other, x, forces, field) -> float:
    """Largest |other - atomic| spread of the same points, relative to the largest |atomic|."""
    results = []
    for coupling in (atomic, other):
        for q in field:
            q.zero_()
        coupling.spread(x, forces, field)
        results.append([q.numpy().astype(np.float64) for q in field])
    scale = max(np.abs(q).max() for q in results[0])
    return max(np.abs(g - a).max() for a, g in zip(*results)) / scale


def bench_fluid(record, timer, scene, device: str, repeat: int):
    """The fluid rows on ``scene``: CG iterations at 1, 2, 4 and 8 cells a thread, the pressure solves
    (Jacobi and multigrid), one fluid step and its phases, each with the least bytes it must move;
    returns the solver (its grid and fields serve the IB rows)."""
    real, np_real = real_types(scene.precision)
    word = np.dtype(np_real).itemsize
    n_cells = int(np.prod(scene.grid.cells))
    solver = FluidSolver.from_scene(scene, device, command="zfwarp.bench")
    p_in = mmhg_to_dyn_cm2(1.0)
    dt = scene.time.dt_s
    for _ in range(3):
        solver.step(dt, p_in, 0.0)
    poisson = solver.poisson

    # the CG iteration with other cell counts a thread than the solver's, then its own count and a
    # full solve from a zero guess (the rows cg_iteration and pressure_solve)
    default_per_thread = poisson.cells_per_thread
    for per_thread in (1, 2, 4, 8):
        if per_thread != default_per_thread:
            poisson.set_cells_per_thread(per_thread)
            record(f"cg_iteration_x{per_thread}", iteration_ms(timer, poisson, repeat), 11 * n_cells * word,
                   f"3 fused kernels, Jacobi, {per_thread} cells a thread")
    poisson.set_cells_per_thread(default_per_thread)
    rhs = np.random.default_rng(0).standard_normal(poisson.size)
    bench_pressure(record, timer, poisson, rhs, repeat)
    make, _ = pressure_solvers(scene, real, device)
    bench_pressure(record, timer, make("multigrid"), rhs, repeat, "_mg")

    # one fluid step (warm-started CG, as in a run)
    solver.poisson.solution.zero_()
    for _ in range(3):
        solver.step(dt, p_in, 0.0)
    before = len(poisson.iterations)
    ms = timer(lambda: solver.step(dt, p_in, 0.0), repeat)
    step_iterations = float(np.mean(poisson.iterations[before:]))
    face = sum(int(np.prod(solver.grid.face_shape(a))) for a in range(3))
    # the least each phase must move: the predictor reads, per component, q, two transverse fields,
    # force, damping and adv_prev and writes adv_prev and q*; the right-hand side reads u*, v*, w*
    # and writes rhs; the projection reads q* and p and writes q
    phase_bytes = {"predictor": 8 * face * word, "pressure_rhs": (face + n_cells) * word,
                   "projection": (2 * face + n_cells) * word}
    step_bytes = sum(phase_bytes.values()) + step_iterations * 11 * n_cells * word
    record("fluid_step", ms, step_bytes, f"duct with disc lumens and damping; {step_iterations:.1f} CG iterations")
    phases = {"predictor": solver.enqueue_predictor, "pressure_rhs": solver.enqueue_pressure_rhs,
              "projection": solver.enqueue_projection}
    what = {"predictor": "the momentum kernels of the 3 components (interior and ghost faces): AB2 advection, "
            "explicit viscosity, force, damping", "pressure_rhs": "div u* and the lumen pressures",
            "projection": "u = u* - (dt / rho) G p, 3 components"}
    for name, enqueue in phases.items():
        record(name, timer(lambda: enqueue(dt), repeat), phase_bytes[name], what[name])
    solver.keep_step_mean_velocity()  # as the midpoint rule's runs: the projection also reads u^n, writes the mean
    record("projection_mean", timer(lambda: solver.enqueue_projection(dt), repeat),
           (4 * face + n_cells) * word, "the projection that also leaves (u^n + u^{n+1}) / 2 (the midpoint rule's)")
    # the same steps with the multigrid-preconditioned CG (bytes: its iterations at 19 passes, bench_pressure)
    mg_scene = dataclasses.replace(scene, pressure_solver=dataclasses.replace(scene.pressure_solver,
                                                                               preconditioner="multigrid"))
    mg_solver = FluidSolver.from_scene(mg_scene, device, command="zfwarp.bench")
    for _ in range(6):
        mg_solver.step(dt, p_in, 0.0)
    before = len(mg_solver.poisson.iterations)
    ms = timer(lambda: mg_solver.step(dt, p_in, 0.0), repeat)
    mg_iterations = float(np.mean(mg_solver.poisson.iterations[before:]))
    record("fluid_step_mg", ms, step_bytes + (mg_iterations * 19 - step_iterations * 11) * n_cells * word,
           f"as fluid_step, multigrid CG; {mg_iterations:.1f} CG iterations")
    return solver
