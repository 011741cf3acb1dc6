"""The incompressible Navier-Stokes step on the MAC grid (projection method); see docs/fluid.md.

One step from t to t + dt, boundary pressures taken at t + dt:
1. u* = u + dt (-(3/2 N(u) - 1/2 N(u_old)) + nu lap u + f / rho), damped implicitly by
   1 / (1 + dt kappa_d / rho) where a damping region is set (N: centred advective form,
   Adams-Bashforth 2, forward Euler on the first step).
2. A p = -(rho h^2 / dt) div u* + 2 P_face on lumen faces (preconditioned CG, warm start).
3. u = u* - (dt / rho) G p.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from zfwarp.config.device import HostValues, real_types
from zfwarp.config.errors import ConfigError
from zfwarp.fluid.boundary import FluidBoundary
from zfwarp.fluid.config import PressureSolverConfig
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.poisson import PressureSolver
from zfwarp.kernels import mac, momentum, projection
from zfwarp.kernels.mac import FLUID, NEAR_SOLID

AXES = ((0, 1, 2), (1, 0, 2), (2, 0, 1))  # (component, the other two)


def face_strides(shape) -> wp.vec2i:
    """The i and j strides (elements) of a C-ordered 3-D array of ``shape``: the flat kernels' layout."""
    return wp.vec2i(shape[1] * shape[2], shape[2])


def faces_in_one_allocation(grid: Grid, dtype, device: str) -> tuple[wp.array, tuple[wp.array, wp.array, wp.array]]:
    """A zeroed flat array and the three face arrays of ``grid`` as views into it, each starting at a
    multiple of 64 elements (a 256-byte boundary or better, so that a CUDA warp's loads stay aligned):
    one memset clears all three."""
    sizes = [int(np.prod(grid.face_shape(a))) for a in range(3)]
    starts = np.concatenate([[0], np.cumsum([-(-n // 64) * 64 for n in sizes])])
    storage = wp.zeros(int(starts[-1]), dtype=dtype, device=device)
    views = tuple(storage[int(starts[a]):int(starts[a]) + sizes[a]].reshape(grid.face_shape(a)) for a in range(3))
    return storage, views


def ghost_faces(flags: np.ndarray, axis: int) -> np.ndarray:
    """The a-faces (i, j, k) whose momentum stencil reads a ghost value (the layer at each wall of
    the box) or the solid (a cell within one of a solid cell on either side): those that
    ``momentum.momentum_predict`` leaves to ``momentum.momentum_predict_ghost``. Faces with a solid cell on
    either side are left out: their u* is 0 from the start and nothing writes it (the solid-cell
    scenes' tube is most of their ghost list: 7 of 10 entries at 20 um, 12 of 13 at 10 um). Its
    tests, in numpy."""
    n = np.array(flags.shape)
    e = np.eye(3, dtype=int)[axis]
    near_cell = (flags & NEAR_SOLID) != 0
    solid_cell = (flags & FLUID) == 0
    near = np.zeros(tuple(n + e), dtype=bool)
    solid = np.zeros_like(near)
    for cells, mask in ((near_cell, near), (solid_cell, solid)):
        mask[tuple(slice(0, m) for m in n)] |= cells  # the cell above the face along a
        mask[tuple(slice(d, m + d) for m, d in zip(n, e))] |= cells  # the cell below it
    interior = np.zeros_like(near)
    interior[tuple(slice(1, m - 1 + d) for m, d in zip(n, e))] = True
    return np.argwhere((near | ~interior) & ~solid).astype(np.int32)


@dataclass
class FluidState:
    """Velocity (cm/s) on the faces, pressure (dyn/cm^2) at the cells, body force (dyn/cm^3)."""

    velocity: tuple[wp.array, wp.array, wp.array]
    pressure: wp.array
    force: tuple[wp.array, wp.array, wp.array]
    time_s: float = 0.0
    step: int = 0


class FluidSolver:
    """Owns the fluid state and advances it; the boundary pressures come from the caller each step."""

    def __init__(self, grid: Grid, boundary: FluidBoundary, density_g_cm3: float, viscosity_poise: float,
                 precision: str, device: str, pressure_solver: PressureSolverConfig, advection: bool = True):
        self.grid = grid
        self.boundary = boundary
        self.device = device
        self.real, self.np_real = real_types(precision)
        self.precision = precision
        self.rho = density_g_cm3
        self.nu = viscosity_poise / density_g_cm3
        self.advection = advection
        self.n = wp.vec3i(*grid.shape)
        self.lumen_lo = wp.array(boundary.lumen_lo.astype(np.int32), dtype=wp.int32, device=device)
        self.lumen_hi = wp.array(boundary.lumen_hi.astype(np.int32), dtype=wp.int32, device=device)
        flags = boundary.cell_flags(grid.shape)
        if boundary.singular and not (flags & FLUID).all():
            # the singular system's mean is removed over every cell, solid ones included
            raise ConfigError("solid cells in a box without a lumen (a singular pressure system): not supported; "
                              "open an inlet or outlet lumen")
        self.flags = wp.array(flags, dtype=wp.uint8, device=device)
        self.poisson = PressureSolver(grid, self.lumen_lo, self.lumen_hi, self.real, device,
                                      rtol=pressure_solver.rtol, max_iterations=pressure_solver.max_iterations,
                                      check_every=pressure_solver.check_every, singular=boundary.singular,
                                      extrapolate=pressure_solver.warm_start == "extrapolate", flags=self.flags,
                                      preconditioner=pressure_solver.preconditioner)
        zeros = lambda a: wp.zeros(grid.face_shape(a), dtype=self.real, device=device)  # noqa: E731
        # the body force's three components in one allocation: a coupled step zeroes them in one memset
        self._force_storage, force = faces_in_one_allocation(grid, self.real, device)
        self.state = FluidState(
            velocity=tuple(zeros(a) for a in range(3)),
            pressure=self.poisson.solution.reshape(grid.shape),
            force=force,
        )
        # (P at the z = 0 lumen, P at the top lumen) of the step, read by the kernels on the device
        self.lumen_pressure = wp.zeros(2, dtype=self.real, device=device)
        self._lumen_pressure_values = HostValues(self.lumen_pressure)
        self._q_star = tuple(zeros(a) for a in range(3))
        self._adv_prev = tuple(zeros(a) for a in range(3))
        if boundary.damping is None:
            self._damping = tuple(wp.zeros((1, 1, 1), dtype=self.real, device=device) for _ in range(3))
        else:
            self._damping = tuple(wp.array(k.astype(self.np_real), dtype=self.real, device=device)
                                  for k in boundary.damping)

        self.step_mean_velocity = None  # (u^n + u^{n+1}) / 2, once keep_step_mean_velocity asks for it
        self.box = self._box()
        self._step_scalars = None  # (dt_s, advection weights) of the FluidStep the recorded launches hold
        self._record_launches()

    @classmethod
    def from_scene(cls, scene, device: str, command: str = "zfwarp.simulate",
                   tube_radius_cm=None, grid: Grid | None = None) -> "FluidSolver":
        """Build the solver from a scene's [grid] (or ``grid``), [fluid], [time], [boundary] and
        [damping] blocks.

        ``tube_radius_cm`` (z -> cm): the test chamber's inner radius, for damping that follows it.
        """
        scene.require("grid", "fluid", "time", command=command)
        if scene.damping.follow_tube and tube_radius_cm is None:
            raise ConfigError(f"{scene.source} [damping] follow_tube = true: needs a structure in a chamber whose "
                              "radius its builder gives (docs/structures.md)")
        grid = grid if grid is not None else Grid.from_config(scene.grid)
        boundary = FluidBoundary.from_config(grid, scene.boundary, scene.damping,
                                             scene.fluid.density_g_cm3, scene.time.dt_s, tube_radius_cm)
        return cls(grid, boundary, scene.fluid.density_g_cm3, scene.fluid.viscosity_poise, scene.precision,
                   device, scene.pressure_solver, scene.time.advection)

    # -- the step ---------------------------------------------------------------------------
    def _box(self) -> mac.Box:
        """The cells and boundaries as the kernels see them (``kernels/mac.py``)."""
        box = mac.Box()
        box.n = self.n
        box.face_strides = mac.face_strides6(*(s for a in range(3) for s in face_strides(self.grid.face_shape(a))))
        box.flags = self.flags
        box.flags_flat = self.flags.flatten()
        box.lumen_lo = self.lumen_lo
        box.lumen_hi = self.lumen_hi
        box.damped = 0 if self.boundary.damping is None else 1
        return box

    def _face_axes(self, a: int, b: int, c: int) -> mac.FaceAxes:
        axes = mac.FaceAxes()
        axes.a, axes.b, axes.c = a, b, c
        axes.strides_a, axes.strides_b, axes.strides_c = (face_strides(self.grid.face_shape(d)) for d in (a, b, c))
        return axes

    def fluid_step(self, dt_s: float, advection_weights: tuple[float, float] = (0.0, 0.0)) -> mac.FluidStep:
        """The step's scalars for the kernels (float64; each kernel rounds them to its precision)."""
        h = self.grid.h_cm
        step = mac.FluidStep()
        step.dt = dt_s
        step.inv_h = 1.0 / h
        step.nu = self.nu
        step.inv_rho = 1.0 / self.rho
        step.adv_new_weight, step.adv_old_weight = advection_weights
        step.div_scale = self.rho * h / dt_s
        step.grad_scale = dt_s / (self.rho * h)
        return step

    def _record_launches(self) -> None:
        """Record every launch of a step once; a step then replays them, and sets their ``FluidStep``
        only when dt or the advection weights change.

        Replaying a recorded launch skips Warp's per-launch overload resolution and argument
        packing, most of a launch's cost on the CPU (docs/performance.md, recorded launches).
        """
        state, box = self.state, self.box
        q = state.velocity
        placeholder = self.fluid_step(1.0)
        flags = self.flags.numpy()
        self._ghost_faces = [wp.array(ghost_faces(flags, a), dtype=wp.vec3i, device=self.device) for a in range(3)]
        # on the CPU the listed faces read their stencils from tables (kernels/momentum.py)
        self._ghost_tables = None if wp.get_device(self.device).is_cuda else self._stencil_tables()
        self._momentum = []
        flat = lambda arrays: [x.flatten() for x in arrays]  # noqa: E731  (views: the interior kernels index flat)
        for a, b, c in AXES:
            axes = self._face_axes(a, b, c)
            interior = [*flat((q[a], q[b], q[c])), axes, box, *flat((state.force[a], self._damping[a])),
                        self._adv_prev[a].flatten(), placeholder, self._q_star[a].flatten()]
            self._momentum.append(self._cell_launch(momentum.momentum_predict, momentum.momentum_predict_columns,
                                                    self.grid.face_shape(a), interior))
            if self._ghost_tables is None:
                ghost = [self._ghost_faces[a], q[a], q[b], q[c], axes, box, state.force[a], self._damping[a],
                         self._adv_prev[a], placeholder, self._q_star[a]]
                self._momentum.append(wp.launch(momentum.momentum_predict_ghost, dim=self._ghost_faces[a].shape[0],
                                                device=self.device, record_cmd=True, inputs=ghost))
            else:
                table = self._ghost_tables[a]
                self._momentum.append(wp.launch(momentum.momentum_predict_listed, dim=table.shape[0],
                                                device=self.device, record_cmd=True, inputs=[table, *interior]))
        self._rhs = self._cell_launch(projection.pressure_rhs, projection.pressure_rhs_columns, self.grid.shape,
                                      [*flat(self._q_star), box, placeholder, self.lumen_pressure, self.poisson.rhs])
        self._record_projection()

    def _cell_launch(self, kernel, columns, shape, inputs: list) -> wp.Launch:
        """The recorded launch of a kernel over the cells or faces of ``shape``: on CUDA one thread
        each; on the CPU its ``columns`` twin, one thread a column along z (the column's length its
        last argument)."""
        if wp.get_device(self.device).is_cuda:
            return wp.launch(kernel, dim=shape, device=self.device, record_cmd=True, inputs=inputs)
        return wp.launch(columns, dim=shape[:2], device=self.device, record_cmd=True, inputs=inputs + [shape[2]])

    def _stencil_tables(self) -> list[wp.array]:
        """Each component's ``momentum.ghost_stencil_table`` of its listed faces."""
        index = [wp.array(np.arange(1, np.prod(self.grid.face_shape(a)) + 1, dtype=np.float64).reshape(
            self.grid.face_shape(a)), dtype=wp.float64, device=self.device) for a in range(3)]
        tables = []
        for a, b, c in AXES:
            faces = self._ghost_faces[a]
            table = wp.zeros((faces.shape[0], momentum.TABLE_WIDTH), dtype=wp.int32, device=self.device)
            wp.launch(momentum.ghost_stencil_table, dim=faces.shape[0], device=self.device,
                      inputs=[faces, index[a], index[b], index[c], self._face_axes(a, b, c), self.box, table])
            tables.append(table)
        return tables

    def _record_projection(self) -> None:
        mean = self.step_mean_velocity or (wp.zeros(1, dtype=self.real, device=self.device),) * 3
        self._project = [
            self._cell_launch(projection.project, projection.project_columns, self.grid.face_shape(a),
                              [self._q_star[a].flatten(), self._face_axes(*AXES[a]), self.box, self.poisson.solution,
                               self.lumen_pressure, self.fluid_step(1.0), int(self.step_mean_velocity is not None),
                               mean[a].flatten(), self.state.velocity[a].flatten()])
            for a in range(3)]
        self._step_scalars = None

    def _set_step(self, dt_s: float) -> None:
        """Give the recorded launches this step's ``FluidStep`` where dt or the advection weights changed."""
        if not self.advection:
            weights = (0.0, 0.0)
        elif self.state.step == 0:
            weights = (1.0, 0.0)  # forward Euler until there is a previous advective term
        else:
            weights = (1.5, -0.5)
        if self._step_scalars == (dt_s, weights):
            return
        step = self.fluid_step(dt_s, weights)
        for cmd in (*self._momentum, self._rhs, *self._project):
            cmd.set_param_by_name("step", step)
        self._step_scalars = (dt_s, weights)

    def keep_step_mean_velocity(self) -> tuple[wp.array, wp.array, wp.array]:
        """From now on each step also leaves (u^n + u^{n+1}) / 2 on the faces (these 3 arrays,
        written by the projection from the velocity it replaces: 8 bytes a face more than the
        projection alone, no copy of u^n). The midpoint rule's point update interpolates it."""
        if self.step_mean_velocity is None:
            self.step_mean_velocity = tuple(wp.zeros_like(q) for q in self.state.velocity)
            self._record_projection()
        return self.step_mean_velocity

    def max_stable_dt(self) -> float:
        """The explicit viscous limit h^2 / (6 nu) (infinite for an inviscid fluid)."""
        return float("inf") if self.nu == 0.0 else self.grid.h_cm ** 2 / (6.0 * self.nu)

    def set_lumen_pressures(self, p_lo_dyn_cm2: float, p_hi_dyn_cm2: float) -> None:
        """The lumen pressures the next step imposes (at its new time)."""
        self._lumen_pressure_values.write((p_lo_dyn_cm2, p_hi_dyn_cm2))

    def step(self, dt_s: float, p_lo_dyn_cm2: float, p_hi_dyn_cm2: float) -> int:
        """Advance by ``dt_s`` with the lumen pressures at the new time; returns CG iterations."""
        self.set_lumen_pressures(p_lo_dyn_cm2, p_hi_dyn_cm2)
        self.enqueue_step(dt_s)
        self.account_step(dt_s)
        return self.poisson.finish()

    def enqueue_step(self, dt_s: float) -> None:
        """The device work of a step, with the lumen pressures already set: no host synchronisation
        and no change to host state, so that it can be captured once and replayed (with
        ``account_step`` after each replay). The step count only chooses the advection weights."""
        self.enqueue_predictor(dt_s)
        self.enqueue_pressure_rhs(dt_s)
        self.poisson.enqueue()
        self.enqueue_projection(dt_s)

    # the step's phases, each on its own for the benchmarks (zfwarp.bench); a step runs them in order
    def enqueue_predictor(self, dt_s: float) -> None:
        """u* (step 1 of the module's docstring): the three components' momentum kernels."""
        self._set_step(dt_s)
        for cmd in self._momentum:
            cmd.launch()

    def enqueue_pressure_rhs(self, dt_s: float) -> None:
        """The Poisson right-hand side from div u* and the lumen pressures (step 2, before the solve)."""
        self._set_step(dt_s)
        self._rhs.launch()

    def enqueue_projection(self, dt_s: float) -> None:
        """u = u* - (dt / rho) G p (step 3)."""
        self._set_step(dt_s)
        for cmd in self._project:
            cmd.launch()

    def zero_force(self) -> None:
        """f = 0 on every face (one memset: the components share an allocation), before a spreading."""
        self._force_storage.zero_()

    def account_step(self, dt_s: float) -> None:
        """The host's record of a step that ``enqueue_step`` (or a replay of it) put on the device."""
        self.state.time_s += dt_s
        self.state.step += 1
        self.poisson.solves += 1

    def checkpoint_arrays(self) -> dict[str, wp.array]:
        """The device arrays the next step reads (the scalars are ``state.time_s`` and ``state.step``):
        velocity, pressure, body force, the previous advective term of AB2 and the Poisson solver's."""
        s, axes = self.state, ("u", "v", "w")
        arrays = {"pressure": s.pressure}
        for what, faces in (("velocity", s.velocity), ("force", s.force), ("adv_prev", self._adv_prev)):
            arrays.update({f"{what}_{a}": q for a, q in zip(axes, faces)})
        return arrays | {f"poisson_{k}": a for k, a in self.poisson.checkpoint_arrays().items()}

    # -- diagnostics (host copies; for analysis and tests, not the hot path) ------------------
    def velocity_numpy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(q.numpy().astype(np.float64) for q in self.state.velocity)

    def pressure_numpy(self) -> np.ndarray:
        return self.state.pressure.numpy().astype(np.float64)

    def flux_z(self, k: int, mask: np.ndarray | None = None) -> float:
        """Volume flux (cm^3/s) through the z-face plane k, optionally only over ``mask`` (nx, ny)."""
        w = self.state.velocity[2].numpy()[:, :, k].astype(np.float64)
        if mask is not None:
            w = w * mask
        return float(w.sum() * self.grid.h_cm ** 2)

    def divergence_numpy(self) -> np.ndarray:
        div = wp.zeros(self.grid.shape, dtype=self.real, device=self.device)
        wp.launch(projection.divergence, dim=self.grid.shape, device=self.device,
                  inputs=[*(q.flatten() for q in self.state.velocity), self.box, self.fluid_step(1.0), div])
        return div.numpy().astype(np.float64)
