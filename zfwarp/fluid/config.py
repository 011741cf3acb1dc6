"""Scene blocks read by the fluid solver: [grid], [fluid], [time], [pressure_solver], [boundary], [damping]."""

from __future__ import annotations

from dataclasses import dataclass

from zfwarp.config.parse import option


@dataclass(frozen=True)
class GridConfig:
    """Scene block ``[grid]``."""

    cells: tuple[int, ...] = option(doc="number of cells along x, y, z", ge=1, length=3)
    h_cm: float = option(doc="cell width (cm), the same along x, y and z", gt=0.0)
    origin_cm: tuple[float, ...] = option((0.0, 0.0, 0.0), doc="position of the low corner (cm)", length=3)

    def __post_init__(self):
        if min(self.cells) < 2:
            raise ValueError(f"cells = {list(self.cells)}: expected at least 2 cells along each axis")


@dataclass(frozen=True)
class FluidConfig:
    """Scene block ``[fluid]``: a Newtonian fluid."""

    density_g_cm3: float = option(1.0, doc="mass density rho (g/cm^3)", gt=0.0)
    viscosity_poise: float = option(0.04, doc="dynamic viscosity mu (P = g/(cm s))", ge=0.0)


@dataclass(frozen=True)
class TimeConfig:
    """Scene block ``[time]``."""

    dt_s: float = option(doc="time step (s)", gt=0.0)
    end_time_s: float | None = option(None, doc="simulated time (s); or give cycles", gt=0.0)
    cycles: float | None = option(None, doc="simulated time in cardiac cycles of the [inlet] waveform", gt=0.0)
    advection: bool = option(True, doc="keep the advective term (Adams-Bashforth 2); false gives Stokes flow")

    def __post_init__(self):
        if (self.end_time_s is None) == (self.cycles is None):
            raise ValueError("give exactly one of end_time_s and cycles")


@dataclass(frozen=True)
class PressureSolverConfig:
    """Scene block ``[pressure_solver]``: preconditioned conjugate gradients."""

    rtol: float = option(1e-8, doc="relative residual tolerance ||r|| / ||b||", gt=0.0, lt=1.0)
    max_iterations: int = option(1000, doc="iteration cap of one solve", ge=1)
    check_every: int = option(0, doc="CG iterations between convergence checks; 0: 1 on the CPU, on CUDA 10 "
                              "(jacobi) or 2 (multigrid)",
                              ge=0)
    warm_start: str = option("extrapolate", doc="first guess of each solve: 'previous' (the last solution) or "
                             "'extrapolate' (2 p^n - p^(n-1), linear in time)", choices=("previous", "extrapolate"))
    preconditioner: str = option("jacobi", doc="'jacobi' (the diagonal) or 'multigrid' (one geometric V-cycle an "
                                 "iteration: ~10x fewer iterations, each ~4x the launches)",
                                 choices=("jacobi", "multigrid"))


@dataclass(frozen=True)
class LumenConfig:
    """One z face (``[boundary.inlet]`` at z low, ``[boundary.outlet]`` at z high).

    Inside the lumen: prescribed normal traction -p (a pressure boundary), zero tangential velocity.
    Outside it: a no-slip wall.
    """

    shape: str = option("full", doc="'full' (the whole face), 'disc' (a circle), or 'none' (all wall)",
                        choices=("full", "disc", "none"))
    radius_cm: float = option(0.0, doc="disc radius (cm), for shape = 'disc'", ge=0.0)
    centre_cm: tuple[float, ...] = option((0.0, 0.0), doc="disc centre (x, y) (cm)", length=2)
    pressure_mmhg: float = option(0.0, doc="pressure prescribed inside the lumen (mmHg)")

    def __post_init__(self):
        if self.shape == "disc" and self.radius_cm <= 0.0:
            raise ValueError("radius_cm must be > 0 for shape = 'disc'")


@dataclass(frozen=True)
class BoundaryConfig:
    """Scene block ``[boundary]``. The x and y faces are no-slip walls.

    ``wall_outside_radius_cm`` makes a rigid tube as a mask on the grid: every cell whose centre
    lies farther from the z axis (through ``wall_centre_cm``) is solid, and the faces between fluid
    and solid cells are no-slip walls (a staircase; see kernels/mac.py).
    """

    inlet: LumenConfig = option(default_factory=LumenConfig, doc="z-low face")
    outlet: LumenConfig = option(default_factory=LumenConfig, doc="z-high face")
    wall_outside_radius_cm: float = option(0.0, doc="cells farther than this from the axis are solid wall (cm); "
                                           "0: none", ge=0.0)
    wall_centre_cm: tuple[float, ...] = option((0.0, 0.0), doc="axis of the solid wall (x, y) (cm)", length=2)


@dataclass(frozen=True)
class DampingConfig:
    """Scene block ``[damping]``: feedback force -kappa u, kappa = coefficient * rho / dt.

    Applied on every face outside a cylinder of radius ``outside_radius_cm`` about the z axis
    through ``centre_cm`` (the outside of the test chamber); 0 switches it off. With
    ``follow_tube``, the radius follows the [tube] block's wall instead (the inlet extender's
    widening included), ``outside_radius_cm`` beyond the tube's inner radius at each height.
    """

    outside_radius_cm: float = option(0.0, doc="damp outside this radius (cm); 0 for no damping; with follow_tube: "
                                      "the margin beyond the tube's inner radius", ge=0.0)
    follow_tube: bool = option(False, doc="the damped region starts at the [tube] wall (+ outside_radius_cm)")
    centre_cm: tuple[float, ...] = option((0.0, 0.0), doc="axis position (x, y) (cm)", length=2)
    coefficient: float = option(0.25, doc="kappa in units of rho/dt", ge=0.0)
