"""The 3D panels of the pictures and the movie: a snapshot of a run (leaflets and fluid, in microns)
drawn from a camera with a slice of the axial velocity, streamlines or a leaflet field, as an RGB image.

pyvista renders off-screen (VTK's EGL window where there is no display); where it cannot, matplotlib
draws the same panels: slices as images, leaflets as 3D surfaces, streamlines as a 2D streamplot.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp.analysis.cycle import cycle_phase
from zfwarp.structure.leaflets import KIND_LEAFLET

VIEWS = {"side": ("side view, slice x = 0", {"view": (1, 0, 0), "slice_axis": 0, "cutaway": True}),
         "en_face": ("en face from the aorta, slice z = 0", {"view": (0, 0, 1), "up": (0, 1, 0), "slice_axis": 2}),
         "angled": ("angled view", {"view": (1.0, -1.0, 1.2)})}


def nearest(entries: list, time_s: float):
    """The (time, file) entry of a series nearest ``time_s``."""
    return min(entries, key=lambda entry: abs(entry[0] - time_s))


def phase_name(time_s: float, metrics: dict | None) -> str:
    return cycle_phase(time_s, metrics) if metrics is not None else ""

UM_PER_CM = 1.0e4
PANEL_PX = 512               # pixels per panel, a multiple of 16 so that an MP4 encoder keeps the frame size
DPI = 100
W_LABEL = "w (cm/s)"
SCALE_UM = 100.0             # the scale bar of the fluid panels
CUTAWAY_OPACITY = 0.45       # a cut-away side view: the slice shows through the leaflets' far half


@dataclass
class Snapshot:
    """One instant: the structure's leaflet layer as an (N, K, 3) grid (um) with its fields, and the fluid."""

    time_s: float
    leaflet_um: np.ndarray
    fields: dict
    fluid: object            # pyvista ImageData in um, with cell data velocity_cm_s and w_cm_s


@dataclass
class Panel:
    title: str
    snapshot: Snapshot
    view: tuple              # from the focal point toward the camera
    up: tuple = (0, 0, 1)
    values: str | None = None          # a field of the leaflets to colour them by
    label: str = ""                    # its colour bar's title
    clim: tuple | None = None          # its colour range
    slice_axis: int | None = None      # a slice of w through the origin, normal to this axis
    streamlines: bool = False
    cutaway: bool = False              # only the leaflets' half behind the plane x = 0, and their section on it
    bar: bool = True                   # draw the colour bar here (panels that share a range show it once)


def load_snapshot(vtk_dir: Path, fluid_file: str, structure_file: str, time_s: float) -> Snapshot:
    import pyvista as pv
    poly = pv.read(vtk_dir / structure_file)
    jk = poly.point_data["jk"]
    on = (poly.point_data["layer"] == 0) & (poly.point_data["kind"] == KIND_LEAFLET) & (jk[:, 0] >= 0)
    ids = np.flatnonzero(on)
    shape = (jk[ids, 0].max() + 1, jk[ids, 1].max() + 1)
    grid = np.empty(shape, dtype=np.int64)
    grid[jk[ids, 0], jk[ids, 1]] = ids
    fields = {name: np.asarray(poly.point_data[name])[grid] for name in poly.point_data
              if poly.point_data[name].ndim == 1 and name not in ("layer", "kind")}
    return Snapshot(time_s, np.asarray(poly.points)[grid] * UM_PER_CM, fields, load_fluid(vtk_dir / fluid_file))


def load_fluid(path: Path):
    """A fluid snapshot (.vti, cm) as ImageData in um with its axial velocity w_cm_s."""
    import pyvista as pv
    image = pv.read(path)
    fluid = pv.ImageData(dimensions=image.dimensions, spacing=tuple(np.multiply(image.spacing, UM_PER_CM)),
                         origin=tuple(np.multiply(image.origin, UM_PER_CM)))
    fluid.cell_data["velocity_cm_s"] = image.cell_data["velocity_cm_s"]
    fluid.cell_data["w_cm_s"] = image.cell_data["velocity_cm_s"][:, 2]
    return fluid


def fill_undefined(values: np.ndarray) -> np.ndarray:
    """(N, K) values with NaN points (no fibre there: the annulus, the posts) given their defined
    neighbours' mean, so a point without a value does not grey out the faces around it."""
    filled = values.copy()
    while np.isnan(filled).any():
        padded = np.pad(filled, ((0, 0), (1, 1)), constant_values=np.nan)
        near = np.stack([np.roll(filled, 1, 0), np.roll(filled, -1, 0), padded[:, :-2], padded[:, 2:]])
        count = np.isfinite(near).sum(axis=0)
        fill = np.isnan(filled) & (count > 0)
        if not fill.any():
            break
        filled[fill] = np.nansum(near, axis=0)[fill] / count[fill]
    return filled


def percentile_range(*arrays: np.ndarray) -> tuple[float, float]:
    """2nd to 98th percentile of the defined nonzero values of all the arrays together (one scale for
    all of them; a few points at the commissures would otherwise set it)."""
    values = np.concatenate([np.ravel(a) for a in arrays])
    good = values[np.isfinite(values) & (values != 0)]
    if not good.size:
        return (0.0, 1.0)
    low, high = np.percentile(good, [2, 98])
    pad = 0.05 * abs(high) or 1.0
    return (float(low), float(high)) if high > low else (float(low) - pad, float(high) + pad)


def symmetric_range(w_max_cm_s: float) -> tuple[float, float]:
    """A diverging scale symmetric about w = 0 (forward flow red, backflow blue)."""
    return (-w_max_cm_s, w_max_cm_s) if w_max_cm_s > 0 else (-1.0, 1.0)


def leaflet_surface(pv, grid_points: np.ndarray, values: np.ndarray | None, name: str):
    """A structured surface of the (N, K, 3) grid, closed around the annulus."""
    wrapped = np.concatenate([grid_points, grid_points[:1]], axis=0)
    surf = pv.StructuredGrid(wrapped[..., 0], wrapped[..., 1], wrapped[..., 2])
    if values is not None:
        surf.point_data[name] = np.concatenate([values, values[:1]], axis=0).ravel(order="F")
    return surf


def offscreen_env() -> None:
    """VTK's EGL window where there is no display (no X server on the compute machines)."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def render(panels: list, shape: tuple, tube_radius_um: float, w_clim: tuple, renderer: str | None = None):
    """The panels on a (rows, columns) grid as an (H, W, 3) uint8 image, and which renderer drew it:
    pyvista, or matplotlib where pyvista fails (or where ``renderer`` asks for it)."""
    if renderer in (None, "pyvista"):
        try:
            return _render_pyvista(panels, shape, tube_radius_um, w_clim), "pyvista"
        except Exception:    # no OpenGL context (or a VTK failure): a plainer picture beats none
            if renderer == "pyvista":
                raise
    return _render_matplotlib(panels, shape, tube_radius_um, w_clim), "matplotlib"


def _bar(title: str, fmt: str) -> dict:
    """A vertical colour bar at the right of its panel, its unit under its name (the panel is narrow)."""
    return {"title": title.replace(" (", "\n("), "vertical": True, "position_x": 0.84, "position_y": 0.15,
            "height": 0.65, "width": 0.05, "title_font_size": 11, "label_font_size": 10, "n_labels": 5, "fmt": fmt}


def _render_pyvista(panels: list, shape: tuple, tube_radius_um: float, w_clim: tuple) -> np.ndarray:
    import pyvista as pv
    offscreen_env()
    plotter = pv.Plotter(off_screen=True, shape=shape, window_size=(PANEL_PX * shape[1], PANEL_PX * shape[0]),
                         border=False)
    plotter.set_background("white")
    for n, panel in enumerate(panels):
        plotter.subplot(*divmod(n, shape[1]))
        _draw_pyvista(pv, plotter, panel, tube_radius_um, w_clim)
    image = plotter.screenshot(None, return_img=True)
    plotter.close()
    return np.asarray(image)[..., :3]


def _draw_pyvista(pv, plotter, panel: Panel, tube_radius_um: float, w_clim: tuple) -> None:
    snap = panel.snapshot
    values = None if panel.values is None else fill_undefined(snap.fields[panel.values])
    surf = leaflet_surface(pv, snap.leaflet_um, values, panel.label)
    w_style = {"scalars": "w_cm_s", "cmap": "coolwarm", "clim": w_clim, "show_scalar_bar": panel.bar,
               "scalar_bar_args": _bar(W_LABEL, "%.2g")}
    shown = surf.clip(normal=(1, 0, 0), origin=(0, 0, 0)) if panel.cutaway else surf
    if values is None:
        plotter.add_mesh(shown, color="lightsteelblue", smooth_shading=True, ambient=0.35,
                         opacity=CUTAWAY_OPACITY if panel.cutaway else 1.0)
    else:
        plotter.add_mesh(shown, scalars=panel.label, cmap="viridis", clim=panel.clim, smooth_shading=True,
                         nan_color="lightgrey", show_scalar_bar=panel.bar, scalar_bar_args=_bar(panel.label, "%.3g"))
    if panel.cutaway:
        section = surf.slice(normal=(1, 0, 0), origin=(0, 0, 0))
        if section.n_points:
            plotter.add_mesh(section, color="black", line_width=4)
    if panel.slice_axis is not None:
        fluid_slice = snap.fluid.slice(normal=np.eye(3)[panel.slice_axis], origin=(0, 0, 0))
        if panel.cutaway:     # moved behind the valve, a backdrop in parallel projection: same picture, opaque
            fluid_slice = fluid_slice.translate((-2.0 * tube_radius_um, 0, 0), inplace=False)
        plotter.add_mesh(fluid_slice, **w_style)
    if panel.streamlines:
        lines = _streamlines(pv, snap.fluid, tube_radius_um)
        if lines.n_points:
            plotter.add_mesh(lines, line_width=2, **w_style)
    plotter.add_text(panel.title, font_size=9, color="black")
    _frame(plotter, snap, panel, tube_radius_um)


def _frame(plotter, snap: Snapshot, panel: Panel, tube_radius_um: float) -> None:
    """The camera: a panel of the fluid in parallel projection on the tube's axis, the valve and its
    surroundings in the middle two thirds of the width (the colour bar at the right), with a ruler in
    microns; a view of the leaflets alone in perspective, framing them."""
    points = snap.leaflet_um.reshape(-1, 3)
    direction = np.asarray(panel.view, float) / np.linalg.norm(panel.view)
    if panel.slice_axis is None and not panel.streamlines:
        centre = points.mean(axis=0)
        plotter.camera.focal_point, plotter.camera.position = centre, centre + 2000.0 * direction
        plotter.camera.up = panel.up
        plotter.reset_camera(bounds=np.ravel(np.column_stack([points.min(axis=0), points.max(axis=0)])))
        plotter.camera.zoom(0.85)
        return
    z_low, z_high = points[:, 2].min(), points[:, 2].max()
    centre = np.array([0.0, 0.0, 0.5 * (z_low + z_high)])
    along_axis = abs(direction[2]) > 0.9           # en face: the cross-section; else a side view
    half = 1.5 * tube_radius_um
    if not along_axis:
        half = max(half, 0.5 * (z_high - z_low) + 0.7 * tube_radius_um)
    plotter.enable_parallel_projection()
    plotter.camera.focal_point, plotter.camera.position = centre, centre + 4.0 * half * direction
    plotter.camera.up = panel.up
    plotter.camera.parallel_scale = half
    plotter.reset_camera_clipping_range()
    # a 100 um scale bar below the tube (en face) or at its left (side views)
    if along_axis:
        start, step = np.array([-0.5 * SCALE_UM, -1.4 * tube_radius_um, centre[2]]), np.array([SCALE_UM, 0, 0])
    else:
        start = centre - 1.35 * tube_radius_um * np.cross(panel.up, direction) - [0, 0, 0.5 * SCALE_UM]
        step = np.array([0, 0, SCALE_UM])
    plotter.add_ruler(start, start + step, title="", number_labels=2, label_format="%.0f um", font_size_factor=0.9,
                      label_color="black", tick_color="black")


def _streamlines(pv, fluid, tube_radius_um: float):
    """Streamlines of the cell-centred velocity through a disc 100 um below the annulus, both ways."""
    seeds = pv.Disc(center=(0, 0, -100.0), inner=0.0, outer=0.8 * tube_radius_um, normal=(0, 0, 1), r_res=4,
                    c_res=16)
    return fluid.cell_data_to_point_data().streamlines_from_source(
        seeds, vectors="velocity_cm_s", integration_direction="both", max_length=1e5, max_steps=4000,
        initial_step_length=0.5, terminal_speed=1e-6)


# --- matplotlib ---------------------------------------------------------------------------------------

def _render_matplotlib(panels: list, shape: tuple, tube_radius_um: float, w_clim: tuple) -> np.ndarray:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(PANEL_PX / DPI * shape[1], PANEL_PX / DPI * shape[0]), dpi=DPI)
    for n, panel in enumerate(panels):
        flat = panel.slice_axis is not None or panel.streamlines
        ax = fig.add_subplot(*shape, n + 1, projection=None if flat else "3d")
        if flat:
            _draw_slice(fig, ax, panel, tube_radius_um, w_clim)
        else:
            _draw_surface(fig, ax, panel)
        ax.set_title(panel.title, fontsize=8)
    fig.tight_layout()
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image


def _draw_slice(fig, ax, panel: Panel, tube_radius_um: float, w_clim: tuple) -> None:
    """The slice of w as an image, the streamlines in it, and the leaflets' section by it (side views) or
    their free edge and annulus (en face); framed as the pyvista panel."""
    snap = panel.snapshot
    normal = panel.slice_axis if panel.slice_axis is not None else 0
    a, b = [axis for axis in range(3) if axis != normal]
    layer, extent = slice_array(snap.fluid, normal)
    shown = ax.imshow(layer[:, :, 2].T, origin="lower", extent=extent, cmap="coolwarm", vmin=w_clim[0],
                      vmax=w_clim[1])
    _colorbar(fig, shown, ax, W_LABEL, panel.bar, shrink=0.8)
    if panel.streamlines:
        xs = np.linspace(extent[0], extent[1], layer.shape[0])
        ys = np.linspace(extent[2], extent[3], layer.shape[1])
        ax.streamplot(xs, ys, layer[:, :, a].T, layer[:, :, b].T, color="k", density=1.2, linewidth=0.6)
    if normal == 2:
        for ring in (snap.leaflet_um[:, 0], snap.leaflet_um[:, -1]):
            closed = np.concatenate([ring, ring[:1]])
            ax.plot(closed[:, a], closed[:, b], color="k", lw=1.5)
    else:
        for curve in leaflet_section_x0(snap.leaflet_um):
            ax.plot(curve[:, a], curve[:, b], color="k", lw=2)
        z = snap.leaflet_um[..., 2]
        ax.set_ylim(z.min() - tube_radius_um, z.max() + tube_radius_um)
    ax.set_xlabel(f"{'xyz'[a]} (um)"), ax.set_ylabel(f"{'xyz'[b]} (um)")
    ax.set_aspect("equal")


def _draw_surface(fig, ax, panel: Panel) -> None:
    """The leaflets as a 3D surface seen from the panel's camera, coloured by its field if it has one."""
    import matplotlib
    snap = panel.snapshot
    wrapped = np.concatenate([snap.leaflet_um, snap.leaflet_um[:1]], axis=0)
    style = {"color": "lightsteelblue"}
    if panel.values is not None:
        values = fill_undefined(snap.fields[panel.values])
        norm = matplotlib.colors.Normalize(*panel.clim)
        style = {"facecolors": matplotlib.colormaps["viridis"](norm(np.concatenate([values, values[:1]])))}
        _colorbar(fig, matplotlib.cm.ScalarMappable(norm, "viridis"), ax, panel.label, panel.bar, shrink=0.7)
    ax.plot_surface(wrapped[..., 0], wrapped[..., 1], wrapped[..., 2], shade=False, **style)
    vx, vy, vz = panel.view
    ax.view_init(elev=np.degrees(np.arctan2(vz, np.hypot(vx, vy))), azim=np.degrees(np.arctan2(vy, vx)))
    ax.set_xlabel("x (um)", fontsize=7), ax.set_ylabel("y (um)", fontsize=7), ax.set_zlabel("z (um)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_aspect("equal")


def _colorbar(fig, mappable, ax, label: str, shown: bool, shrink: float) -> None:
    """A colour bar, or its room left empty, so that panels sharing a bar keep one size."""
    bar = fig.colorbar(mappable, ax=ax, label=label, shrink=shrink)
    bar.ax.set_visible(shown)


def slice_array(fluid, normal: int):
    """The cell-centred velocity (n_a, n_b, 3) on the cell layer nearest 0 along ``normal``, and its extent (um)."""
    dims = np.asarray(fluid.dimensions) - 1
    velocity = np.asarray(fluid.cell_data["velocity_cm_s"]).reshape(*dims, 3, order="F")
    centres = fluid.origin[normal] + (np.arange(dims[normal]) + 0.5) * fluid.spacing[normal]
    layer = np.take(velocity, int(np.argmin(np.abs(centres))), axis=normal)
    a, b = [axis for axis in range(3) if axis != normal]
    extent = [fluid.origin[a], fluid.origin[a] + dims[a] * fluid.spacing[a],
              fluid.origin[b], fluid.origin[b] + dims[b] * fluid.spacing[b]]
    return layer, extent


def leaflet_section_x0(leaflet_um: np.ndarray) -> list[np.ndarray]:
    """The leaflets' section by the plane x = 0: per side (y < 0, y > 0) the (M, 3) points where each
    ring k of the (N, K, 3) grid crosses it, from the annulus to the free edge."""
    x = leaflet_um[..., 0]
    following = np.roll(leaflet_um, -1, axis=0)
    crossing = (x * following[..., 0] < 0) | ((x == 0) & (following[..., 0] != 0))
    j, k = np.nonzero(crossing)
    fraction = (x[j, k] / (x[j, k] - following[j, k, 0]))[:, None]
    points = leaflet_um[j, k] + fraction * (following[j, k] - leaflet_um[j, k])
    curves = []
    for side in (points[:, 1] < 0, points[:, 1] >= 0):
        curve = points[side][np.argsort(k[side], kind="stable")]
        if len(curve) > 1:
            curves.append(curve)
    return curves
