"""The uniform staggered (MAC) grid: cells of width h, u on x-faces, v on y-faces, w on z-faces,
pressure at cell centres.

Array shapes (index order i, j, k along x, y, z): p (nx, ny, nz); u (nx+1, ny, nz);
v (nx, ny+1, nz); w (nx, ny, nz+1). Face (i, j, k) of component a lies at the cell-centre
position of cell (i, j, k) shifted by -h/2 along a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zfwarp.fluid.config import GridConfig


@dataclass(frozen=True)
class Grid:
    """Geometry of the MAC grid; pure numbers, no device arrays."""

    shape: tuple[int, int, int]
    h_cm: float
    origin_cm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, cfg: GridConfig) -> "Grid":
        return cls(tuple(cfg.cells), cfg.h_cm, tuple(cfg.origin_cm))

    @classmethod
    def from_scene(cls, scene) -> "Grid":
        """The grid of the scene's [grid] block."""
        scene.require("grid", command="a grid")
        return cls.from_config(scene.grid)

    @property
    def n_cells(self) -> int:
        nx, ny, nz = self.shape
        return nx * ny * nz

    @property
    def extent_cm(self) -> tuple[float, float, float]:
        return tuple(n * self.h_cm for n in self.shape)

    def face_shape(self, axis: int) -> tuple[int, int, int]:
        shape = list(self.shape)
        shape[axis] += 1
        return tuple(shape)

    def cell_centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along ``axis`` (cm)."""
        return self.origin_cm[axis] + (np.arange(self.shape[axis]) + 0.5) * self.h_cm

    def face_coordinates(self, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """1-D coordinates (x, y, z) of the faces that carry velocity component ``axis`` (cm)."""
        coords = []
        for b in range(3):
            if b == axis:
                coords.append(self.origin_cm[b] + np.arange(self.shape[b] + 1) * self.h_cm)
            else:
                coords.append(self.cell_centres(b))
        return tuple(coords)
