"""The coupled fluid-structure time step (IBAMR's integrator): the explicit midpoint rule of the
authors' IBAMR runs, or forward Euler."""

from __future__ import annotations

import numpy as np
import warp as wp

from zfwarp.config.errors import ConfigError
from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.solver import FluidSolver
from zfwarp.kernels import forces as point_kernels
from zfwarp.structure.body import IBStructure


class IBIntegrator:
    """The coupled step. ``midpoint`` (IBAMR's explicit midpoint rule, the default):

        X^{n+1/2} = X^n + dt/2 J(X^n) u^n
        f = S(X^{n+1/2}) F(X^{n+1/2});  fluid step u^n -> u^{n+1} with f
        X^{n+1} = X^n + dt J(X^{n+1/2}) (u^n + u^{n+1}) / 2

    J is linear, so the last line takes one interpolation of the step's mean velocity, which the
    projection leaves (``FluidSolver.keep_step_mean_velocity``), rather than one of u^n and one of
    u^{n+1}. ``euler`` (forward Euler): f = S(X^n) F(X^n); fluid step; X^{n+1} = X^n + dt J(X^n) u^{n+1}.
    """

    SCHEMES = ("midpoint", "euler")

    def __init__(self, fluid: FluidSolver, structure: IBStructure, coupling: IBCoupling, scheme: str = "midpoint"):
        if scheme not in self.SCHEMES:
            raise ConfigError(f"time stepping scheme {scheme!r}: expected one of {', '.join(self.SCHEMES)}")
        self.fluid = fluid
        self.structure = structure
        self.coupling = coupling
        self.scheme = scheme
        self._half = structure.new_points()
        self._u_start = structure.new_points()  # J(X^n) u^n (midpoint)
        self._u_step = structure.new_points()  # the velocity the points move with over the step
        # the face velocity the points move with: the step's mean (midpoint) or u^{n+1} (Euler)
        self._velocity_moved = (fluid.keep_step_mean_velocity() if scheme == "midpoint" else fluid.state.velocity)
        self.time_s = 0.0

    @property
    def positions(self) -> wp.array:
        return self.structure.positions

    def step(self, dt_s: float, p_lo_dyn_cm2: float, p_hi_dyn_cm2: float) -> int:
        """One coupled step; returns the pressure solve's CG iterations."""
        self.fluid.set_lumen_pressures(p_lo_dyn_cm2, p_hi_dyn_cm2)
        self.enqueue_step(dt_s)
        self.account_step(dt_s)
        return self.fluid.poisson.finish()

    def enqueue_step(self, dt_s: float) -> None:
        """The device work of a coupled step (as ``FluidSolver.enqueue_step``: capturable)."""
        s, c, fluid = self.structure, self.coupling, self.fluid
        r = s.real
        x = s.positions
        fluid.zero_force()
        where = x
        if self.scheme == "midpoint":
            c.interpolate(x, fluid.state.velocity, self._u_start)
            s.launches.launch(point_kernels.axpy_points, s.n_points, [x, self._u_start, r(0.5 * dt_s), self._half],
                              a=r(0.5 * dt_s))
            where = self._half
        stencils = c.stencils(where) if s.n_points else None  # the spreading's, for J at the same points
        c.spread(where, s.compute_forces(where), fluid.state.force, stencils)
        fluid.enqueue_step(dt_s)
        c.interpolate(where, self._velocity_moved, self._u_step, stencils)
        s.launches.launch(point_kernels.axpy_points, s.n_points, [x, self._u_step, r(dt_s), x], a=r(dt_s))

    def account_step(self, dt_s: float) -> None:
        self.fluid.account_step(dt_s)
        self.time_s += dt_s

    def checkpoint_arrays(self) -> dict[str, wp.array]:
        """The device arrays a restart restores (the scalar is ``time_s``): the points' positions; the
        other point arrays are recomputed from them each step."""
        return {"positions": self.structure.positions}

    def positions_numpy(self) -> np.ndarray:
        return self.structure.positions.numpy().astype(np.float64)

    def point_velocity_numpy(self) -> np.ndarray:
        """The velocity (cm/s) the points moved with in the last step."""
        return self._u_step.numpy().astype(np.float64)
