"""Boundary geometry of the fluid box as plain numpy masks, built from the scene's blocks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zfwarp.fluid.config import BoundaryConfig, DampingConfig, LumenConfig
from zfwarp.fluid.grid import Grid
from zfwarp.kernels.mac import FLUID, NEAR_SOLID


def lumen_mask(grid: Grid, lumen: LumenConfig) -> np.ndarray:
    """Which cells of a z face (nx, ny) are open to the pressure boundary (cell centre inside)."""
    nx, ny, _ = grid.shape
    if lumen.shape == "full":
        return np.ones((nx, ny), dtype=bool)
    if lumen.shape == "none":
        return np.zeros((nx, ny), dtype=bool)
    x = grid.cell_centres(0)[:, None] - lumen.centre_cm[0]
    y = grid.cell_centres(1)[None, :] - lumen.centre_cm[1]
    return x * x + y * y <= lumen.radius_cm ** 2


def outside_cylinder(grid: Grid, axis: int, radius_cm, centre_cm) -> np.ndarray:
    """Which a-faces lie outside the radius about the z axis through ``centre_cm``.

    ``radius_cm`` is a number, or a function of z (cm) giving the radius at each height.
    """
    x, y, z = grid.face_coordinates(axis)
    r2 = (x[:, None] - centre_cm[0]) ** 2 + (y[None, :] - centre_cm[1]) ** 2
    radius = radius_cm(z) if callable(radius_cm) else np.full(z.shape, float(radius_cm))
    return r2[:, :, None] > (np.asarray(radius, dtype=float) ** 2)[None, None, :]


def cell_flags(fluid: np.ndarray) -> np.ndarray:
    """Per cell (uint8): FLUID where ``fluid``, NEAR_SOLID where a solid cell lies within one cell."""
    from scipy.ndimage import binary_dilation

    near = binary_dilation(~fluid, structure=np.ones((3, 3, 3), bool))
    return (fluid.astype(np.uint8) * FLUID) | (near.astype(np.uint8) * NEAR_SOLID)


def fluid_cells(grid: Grid, boundary: BoundaryConfig) -> np.ndarray:
    """Which cells are fluid: all, or those within ``wall_outside_radius_cm`` of the wall's axis."""
    if boundary.wall_outside_radius_cm <= 0.0:
        return np.ones(grid.shape, dtype=bool)
    x = grid.cell_centres(0)[:, None] - boundary.wall_centre_cm[0]
    y = grid.cell_centres(1)[None, :] - boundary.wall_centre_cm[1]
    inside = x * x + y * y <= boundary.wall_outside_radius_cm ** 2
    return np.broadcast_to(inside[:, :, None], grid.shape).copy()


@dataclass(frozen=True)
class FluidBoundary:
    """Lumen masks of the two z faces, the cell flags (fluid, near the solid) and the damping
    coefficient kappa_d on each face component."""

    lumen_lo: np.ndarray
    lumen_hi: np.ndarray
    damping: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # g/(cm^3 s), per face
    flags: np.ndarray | None = None  # (nx, ny, nz) uint8; None: every cell is fluid

    def cell_flags(self, shape) -> np.ndarray:
        return self.flags if self.flags is not None else cell_flags(np.ones(shape, dtype=bool))

    def solid_cells(self, shape) -> np.ndarray:
        """Which cells are solid (not FLUID): the wall outside the lumen, as the outputs mask it."""
        return (self.cell_flags(shape) & FLUID) == 0

    @classmethod
    def from_config(cls, grid: Grid, boundary: BoundaryConfig, damping: DampingConfig,
                    density_g_cm3: float, dt_s: float, tube_radius_cm=None) -> "FluidBoundary":
        """``tube_radius_cm`` (z -> cm) is the tube's inner radius, for ``damping.follow_tube``."""
        kappa = None
        radius = damping.outside_radius_cm
        if damping.follow_tube:
            radius = lambda z: tube_radius_cm(z) + damping.outside_radius_cm  # noqa: E731
        if (damping.follow_tube or radius > 0.0) and damping.coefficient > 0.0:
            value = damping.coefficient * density_g_cm3 / dt_s
            kappa = tuple(value * outside_cylinder(grid, a, radius, damping.centre_cm) for a in range(3))
        fluid = fluid_cells(grid, boundary)
        return cls(lumen_mask(grid, boundary.inlet) & fluid[:, :, 0], lumen_mask(grid, boundary.outlet) & fluid[:, :, -1],
                   kappa, cell_flags(fluid))

    @property
    def singular(self) -> bool:
        """No pressure boundary at all: the pressure is fixed only up to a constant."""
        return not (self.lumen_lo.any() or self.lumen_hi.any())
