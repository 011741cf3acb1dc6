"""PNG pictures of the loaded (closed) and open leaflets, rendered off-screen with pyvista."""

from __future__ import annotations

import os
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
    """Side views and the view from the ventricle (-z) of one leaflet configuration, in microns.

    pyvista off-screen (EGL where there is no display); matplotlib if that cannot render.
    """
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        _render_pyvista(path, grid_points * 1e4, title, values, label)
    except Exception:      # no OpenGL context here: a plainer picture beats none
        _render_matplotlib(path, grid_points * 1e4, title)


VIEWS = [("side (x: commissure to commissure)", (0, -1, 0), (0, 0, 1)),
         ("side (y: across the cusps)", (1, 0, 0), (0, 0, 1)),
         ("from the ventricle (-z)", (0, 0, 1), (0, 1, 0))]


def _render_pyvista(path, um, title, values, label):
    import pyvista as pv
    surf = _surface(pv, um, values, label)
    plotter = pv.Plotter(off_screen=True, shape=(1, 3), window_size=(1800, 640))
    clim = None if values is None else np.percentile(values[values > 0], [2, 98])
    for i, (name, direction, up) in enumerate(VIEWS):
        plotter.subplot(0, i)
        if values is None:
            plotter.add_mesh(surf, color="lightsteelblue", smooth_shading=True)
        else:
            plotter.add_mesh(surf, scalars=label, cmap="viridis", clim=clim, smooth_shading=True,
                             scalar_bar_args={"title": label})
        plotter.add_text(f"{title}\n{name}", font_size=10)
        plotter.show_bounds(xtitle="x (um)", ytitle="y (um)", ztitle="z (um)", font_size=8)
        centre = um.reshape(-1, 3).mean(axis=0)
        plotter.camera.focal_point = centre
        plotter.camera.position = centre - 1500.0 * np.asarray(direction, float)
        plotter.camera.up = up
        plotter.reset_camera()
    plotter.screenshot(str(path))
    plotter.close()


def _render_matplotlib(path, um, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(15, 5))
    for i, (name, direction, _) in enumerate(VIEWS):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        wrapped = np.concatenate([um, um[:1]], axis=0)
        ax.plot_surface(wrapped[..., 0], wrapped[..., 1], wrapped[..., 2], color="lightsteelblue")
        elev, azim = {(0, -1, 0): (0, 90), (1, 0, 0): (0, 180), (0, 0, 1): (-90, 90)}[direction]
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(f"{title}\n{name}", fontsize=9)
        ax.set_xlabel("x (um)"), ax.set_ylabel("y (um)"), ax.set_zlabel("z (um)")
    fig.savefig(path, dpi=100)
    plt.close(fig)
