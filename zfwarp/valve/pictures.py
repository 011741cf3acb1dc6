"""PNG pictures of the loaded (closed) and open leaflets, rendered off-screen with pyvista."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _surface(pv, grid_points: np.ndarray, values: np.ndarray | None, name: str):
    """A structured surface of the (N, K, 3) grid, closed around the annulus."""
    wrapped = np.concatenate([grid_points, grid_points[:1]], axis=0)
    surf = pv.StructuredGrid(wrapped[..., 0], wrapped[..., 1], wrapped[..., 2])
    if values is not None:
        surf.point_data[name] = np.concatenate([values, values[:1]], axis=0).ravel(order="F")
    return surf


def render_leaflets(path: str | Path, grid_points: np.ndarray, title: str, values=None, label: str = "") -> None:
    """Side view and the view from the ventricle (-z) of one leaflet configuration, in microns."""
    import pyvista as pv
    pv.OFF_SCREEN = True
    um = grid_points * 1e4
    surf = _surface(pv, um, values, label)
    plotter = pv.Plotter(off_screen=True, shape=(1, 3), window_size=(1800, 640))
    views = [("side (x: commissure to commissure)", (0, -1, 0), (0, 0, 1)),
             ("side (y: across the cusps)", (1, 0, 0), (0, 0, 1)),
             ("from the ventricle (-z)", (0, 0, 1), (0, 1, 0))]
    for i, (name, direction, up) in enumerate(views):
        plotter.subplot(0, i)
        plotter.add_mesh(surf, scalars=label if values is not None else None, cmap="viridis",
                         show_edges=False, smooth_shading=True, color=None if values is not None else "lightsteelblue",
                         scalar_bar_args={"title": label} if values is not None else None)
        plotter.add_text(f"{title}\n{name}", font_size=10)
        plotter.show_bounds(xtitle="x (um)", ytitle="y (um)", ztitle="z (um)", font_size=8)
        centre = um.reshape(-1, 3).mean(axis=0)
        plotter.camera.focal_point = centre
        plotter.camera.position = centre - 1500.0 * np.asarray(direction, float)
        plotter.camera.up = up
        plotter.reset_camera()
    plotter.screenshot(str(path))
    plotter.close()
