"""PNG pictures of a valve run, like the paper's figures, from its run directory.

Reads DIR/timeseries.h5, DIR/summary.json (optional: which cycle it analysed) and the ParaView series
DIR/vtk/fluid.pvd and DIR/vtk/structure.pvd. The waveforms come from the time series alone; the 3D
pictures use the snapshots nearest peak systole and mid-diastole (analysis.cycle_metrics). 3D pictures
are rendered off-screen by pyvista; where it cannot render, by matplotlib (projections), and the report
says which. ``render_leaflets`` draws a built valve's leaflets (``zfwarp build-valve``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp.analysis.cycle import AnalysisError, cycle_metrics
from zfwarp.config.errors import ConfigError
from zfwarp.config.units import ML_PER_UL
from zfwarp.output.vtk import read_pvd
from zfwarp.structure.model import KIND_LEAFLET

UM_PER_CM = 1.0e4
PANEL_PX = 520               # pixels per 3D panel (pyvista); matplotlib draws at DPI
DPI = 100
W_LABEL = "w (cm/s)"
MECHANICS = [("stretch", "stretch", ""), ("stress", "stress", "\n(dyn/cm^2)"),
             ("modulus", "tangent modulus", "\n(dyn/cm^2)")]
FIELD_NAMES = {"stretch": "stretch_{d}", "stress": "stress_{d}_dyn_cm2", "modulus": "modulus_{d}_dyn_cm2"}


def read_timeseries(path: Path) -> tuple[dict, dict]:
    import h5py
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in f}, {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}


@dataclass
class Snapshot:
    """One instant: the structure's leaflet layer as an (N, K, 3) grid (um) with its fields, and the fluid."""

    time_s: float
    leaflet_um: np.ndarray
    fields: dict
    fluid: object            # pyvista ImageData in um, with cell data w_cm_s added


@dataclass
class Panel:
    title: str
    snapshot: Snapshot
    view: tuple              # from the focal point toward the camera
    up: tuple = (0, 0, 1)
    values: str | None = None          # a field of the leaflets to colour them by
    label: str = ""
    slice_axis: int | None = None      # a slice of w through the origin, normal to this axis
    streamlines: bool = False


def _load_snapshot(vtk_dir: Path, fluid_file: str, structure_file: str, time_s: float) -> Snapshot:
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
    image = pv.read(vtk_dir / fluid_file)
    fluid = pv.ImageData(dimensions=image.dimensions, spacing=tuple(np.multiply(image.spacing, UM_PER_CM)),
                         origin=tuple(np.multiply(image.origin, UM_PER_CM)))
    fluid.cell_data["velocity_cm_s"] = image.cell_data["velocity_cm_s"]
    fluid.cell_data["w_cm_s"] = image.cell_data["velocity_cm_s"][:, 2]
    return Snapshot(time_s, np.asarray(poly.points)[grid] * UM_PER_CM, fields, fluid)


def _nearest(entries: list, time_s: float):
    return min(entries, key=lambda entry: abs(entry[0] - time_s))


# --- waveforms ---------------------------------------------------------------------------------------

def waveforms_png(path: Path, series: dict, metrics: dict | None, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t_ms = series["t_s"] * 1e3
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    top.plot(t_ms, series["p_v_mmhg"], label="P_V (ventricle, inlet)", color="tab:red")
    top.plot(t_ms, series["p_ao_mmhg"], label="P_Ao (aorta, outlet)", color="tab:blue")
    top.set_ylabel("pressure (mmHg)")
    bottom.plot(t_ms, series["q_valve_ml_s"] / ML_PER_UL, label="Q valve (annulus, z = 0)", color="k")
    if "q_outlet_ml_s" in series:
        bottom.plot(t_ms, series["q_outlet_ml_s"] / ML_PER_UL, label="Q outlet", color="tab:green", lw=1, ls="--")
    bottom.axhline(0.0, color="0.6", lw=0.6)
    bottom.set_ylabel("flow rate (ul/s)")
    bottom.set_xlabel("t (ms)")
    if metrics is not None:
        for ax in (top, bottom):
            ax.axvspan(metrics["systole_start_s"] * 1e3, metrics["systole_end_s"] * 1e3, color="tab:orange",
                       alpha=0.15, label="systole (P_V > P_Ao to Q < 0)")
            for key, style, name in (("peak_systole_s", ":", "peak systole"), ("diastole_s", "-.", "diastole")):
                ax.axvline(metrics[key] * 1e3, color="0.3", ls=style, lw=0.8, label=f"{name} (snapshots)")
        top.set_title(f"{title}: cycle {metrics['cycle']}, stroke volume {metrics['stroke_volume_nl']:.0f} nl, "
                      f"Q max {metrics['q_max_ul_s']:.2f} ul/s", fontsize=10)
    else:
        top.set_title(title, fontsize=10)
    for ax in (top, bottom):
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- 3D pictures -------------------------------------------------------------------------------------

def _fill_undefined(values: np.ndarray) -> np.ndarray:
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


def _clim(values: np.ndarray) -> tuple[float, float]:
    """2nd to 98th percentile of the defined values (a few points at the commissures would set the scale)."""
    good = values[np.isfinite(values) & (values != 0)]
    if not good.size:
        return (0.0, 1.0)
    low, high = np.percentile(good, [2, 98])
    pad = 0.05 * abs(high) or 1.0
    return (float(low), float(high)) if high > low else (float(low) - pad, float(high) + pad)


def _w_clim(panels) -> tuple[float, float]:
    """A colour scale symmetric about w = 0 shared by every panel of a picture."""
    w_max = max(float(np.abs(p.snapshot.fluid.cell_data["w_cm_s"]).max()) for p in panels)
    return (-w_max, w_max) if w_max > 0 else (-1.0, 1.0)


def _bar(title: str, fmt: str) -> dict:
    """A vertical colour bar at the right of its panel (pyvista shares one bar per title)."""
    return {"title": title, "vertical": True, "position_x": 0.78, "position_y": 0.15, "height": 0.65,
            "width": 0.06, "title_font_size": 11, "label_font_size": 10, "n_labels": 5, "fmt": fmt}


def _render_pyvista(path: Path, panels: list, shape: tuple, tube_radius_um: float) -> None:
    import pyvista as pv
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    plotter = pv.Plotter(off_screen=True, shape=shape, window_size=(PANEL_PX * shape[1], PANEL_PX * shape[0]),
                         border=False)
    w_clim = _w_clim(panels)
    for n, panel in enumerate(panels):
        plotter.subplot(*divmod(n, shape[1]))
        snap = panel.snapshot
        values = None if panel.values is None else _fill_undefined(snap.fields[panel.values])
        surf = _surface(pv, snap.leaflet_um, values, panel.label)
        if values is None:
            plotter.add_mesh(surf, color="lightsteelblue", smooth_shading=True)
        else:
            plotter.add_mesh(surf, scalars=panel.label, cmap="viridis", clim=_clim(values), smooth_shading=True,
                             nan_color="lightgrey", scalar_bar_args=_bar(panel.label, "%.3g"))
        if panel.slice_axis is not None:
            normal = np.eye(3)[panel.slice_axis]
            plotter.add_mesh(snap.fluid.slice(normal=normal, origin=(0, 0, 0)), scalars="w_cm_s", cmap="coolwarm",
                             clim=w_clim, scalar_bar_args=_bar(W_LABEL, "%.2g"))
        if panel.streamlines:
            seeds = pv.Disc(center=(0, 0, -100.0), inner=0.0, outer=0.8 * tube_radius_um, normal=(0, 0, 1),
                            r_res=4, c_res=16)
            lines = snap.fluid.cell_data_to_point_data().streamlines_from_source(
                seeds, vectors="velocity_cm_s", integration_direction="both", max_length=1e5, max_steps=4000,
                initial_step_length=0.5, terminal_speed=1e-6)
            if lines.n_points:
                plotter.add_mesh(lines, scalars="w_cm_s", cmap="coolwarm", clim=w_clim, line_width=2,
                                 scalar_bar_args=_bar(W_LABEL, "%.2g"))
        plotter.add_text(panel.title, font_size=9)
        centre = snap.leaflet_um.reshape(-1, 3).mean(axis=0)
        plotter.camera.focal_point = centre
        plotter.camera.position = centre + 2000.0 * np.asarray(panel.view, float) / np.linalg.norm(panel.view)
        plotter.camera.up = panel.up
        plotter.reset_camera(bounds=_bounds(snap, panel, tube_radius_um))
        plotter.camera.zoom(0.8)                    # room for the colour bar at the right
    plotter.screenshot(str(path))
    plotter.close()


def _bounds(snap: Snapshot, panel: Panel, tube_radius_um: float):
    """What the camera frames: the valve, and the tube's cross-section around it where a fluid slice shows."""
    low, high = snap.leaflet_um.reshape(-1, 3).min(axis=0), snap.leaflet_um.reshape(-1, 3).max(axis=0)
    if panel.slice_axis is not None or panel.streamlines:
        reach = 1.4 * tube_radius_um
        low, high = np.minimum(low, [-reach, -reach, low[2] - reach]), np.maximum(high, [reach, reach, high[2] + reach])
    return [low[0], high[0], low[1], high[1], low[2], high[2]]


def _render_matplotlib(path: Path, panels: list, shape: tuple, tube_radius_um: float) -> None:
    """Projections onto the plane facing each panel's camera: the slice of w and the leaflet points."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(*shape, figsize=(4.5 * shape[1], 4.2 * shape[0]), squeeze=False)
    w_clim = _w_clim(panels)
    for ax, panel in zip(axes.flat, panels):
        snap = panel.snapshot
        depth = int(np.argmax(np.abs(panel.view)))
        a, b = [axis for axis in range(3) if axis != depth]
        if panel.slice_axis is not None or panel.streamlines:
            normal = panel.slice_axis if panel.slice_axis is not None else depth
            a, b = [axis for axis in range(3) if axis != normal]
            image, extent = _slice_array(snap.fluid, normal)
            shown = ax.imshow(image[:, :, 2].T, origin="lower", extent=extent, cmap="coolwarm", vmin=w_clim[0],
                              vmax=w_clim[1])
            fig.colorbar(shown, ax=ax, label=W_LABEL, shrink=0.8)
            if panel.streamlines:
                xs = np.linspace(extent[0], extent[1], image.shape[0])
                ys = np.linspace(extent[2], extent[3], image.shape[1])
                ax.streamplot(xs, ys, image[:, :, a].T, image[:, :, b].T, color="k", density=1.2, linewidth=0.6)
        points = snap.leaflet_um.reshape(-1, 3)
        if panel.values is None:
            ax.scatter(points[:, a], points[:, b], s=2, c="k")
        else:
            values = snap.fields[panel.values].ravel()
            low, high = _clim(values)
            shown = ax.scatter(points[:, a], points[:, b], s=6, c=values, cmap="viridis", vmin=low, vmax=high)
            fig.colorbar(shown, ax=ax, label=panel.label, shrink=0.8)
        ax.set_title(panel.title, fontsize=9)
        ax.set_xlabel(f"{'xyz'[a]} (um)"), ax.set_ylabel(f"{'xyz'[b]} (um)")
        ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _slice_array(fluid, normal: int):
    """The cell-centred velocity (n_a, n_b, 3) on the cell layer nearest 0 along ``normal``, and its extent (um)."""
    dims = np.asarray(fluid.dimensions) - 1
    velocity = np.asarray(fluid.cell_data["velocity_cm_s"]).reshape(*dims, 3, order="F")
    centres = fluid.origin[normal] + (np.arange(dims[normal]) + 0.5) * fluid.spacing[normal]
    layer = np.take(velocity, int(np.argmin(np.abs(centres))), axis=normal)
    a, b = [axis for axis in range(3) if axis != normal]
    extent = [fluid.origin[a], fluid.origin[a] + dims[a] * fluid.spacing[a],
              fluid.origin[b], fluid.origin[b] + dims[b] * fluid.spacing[b]]
    return layer, extent


def _render(path: Path, panels: list, shape: tuple, tube_radius_um: float) -> str:
    """Render with pyvista, or matplotlib where pyvista fails; returns which one drew the picture."""
    try:
        _render_pyvista(path, panels, shape, tube_radius_um)
        return "pyvista"
    except Exception:        # no OpenGL context (or a VTK failure): a plainer picture beats none
        _render_matplotlib(path, panels, shape, tube_radius_um)
        return "matplotlib"


def _pictures_3d(snaps: dict) -> dict:
    """Picture name -> (panels, subplot shape). ``snaps``: 'systole' and 'diastole' Snapshots."""
    def label(phase):
        return f"{phase} t = {snaps[phase].time_s * 1e3:.1f} ms"
    pictures = {
        "valve_side_w": ([Panel(f"{label(p)}\nside view, slice x = 0", snaps[p], (1, 0, 0), slice_axis=0)
                          for p in snaps], (1, 2)),
        "valve_en_face": ([Panel(f"{label(p)}\nen face from the aorta, slice z = 0", snaps[p], (0, 0, 1),
                                 up=(0, 1, 0), slice_axis=2) for p in snaps], (1, 2)),
        "valve_angled": ([Panel(f"{label(p)}\nangled view", snaps[p], (1.0, -1.0, 1.2)) for p in snaps], (1, 2)),
        "streamlines_peak_systole": ([Panel(f"{label('systole')}\nstreamlines, side view", snaps["systole"],
                                            (1, 0, 0), streamlines=True)], (1, 1)),
    }
    for phase in snaps:
        panels = [Panel(f"{label(phase)}\n{direction} {title}", snaps[phase], (0.3, -1.0, 0.6),
                        values=FIELD_NAMES[key].format(d=d), label=f"{short} {title}{unit}")
                  for direction, d, short in (("circumferential", "circ", "circ."), ("radial", "radial", "radial"))
                  for key, title, unit in MECHANICS]
        pictures[f"mechanics_{phase}"] = (panels, (2, 3))
    return pictures


PICTURES_3D = ("valve_side_w", "valve_en_face", "valve_angled", "streamlines_peak_systole", "mechanics_systole",
               "mechanics_diastole")


def _summary_cycle(summary: dict) -> int:
    """The cycle summary.json analysed, counted from 1 (format 1 counted from 0)."""
    cycle = int(summary.get("cycle", -1))
    return cycle + 1 if cycle >= 0 and summary.get("format_version", 1) < 2 else cycle


def make_pictures(run_dir: str | Path, out_dir: str | Path | None = None) -> dict:
    """Every picture of a run into ``out_dir`` (default RUN_DIR/pictures).

    Returns {"written": {name: renderer}, "skipped": {name: reason}, "metrics_error": str or None}.
    """
    run_dir = Path(run_dir)
    series_path = run_dir / "timeseries.h5"
    if not series_path.is_file():
        raise ConfigError(f"{run_dir}: no timeseries.h5 (is it a run directory of python -m zfwarp.simulate?)")
    series, attrs = read_timeseries(series_path)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    out = Path(out_dir) if out_dir is not None else run_dir / "pictures"
    out.mkdir(parents=True, exist_ok=True)
    report = {"written": {}, "skipped": {}, "metrics_error": None}

    metrics = None
    try:
        metrics = cycle_metrics(series, float(attrs["cycle_s"]), float(attrs["tube_radius_cm"]),
                                float(attrs["density_g_cm3"]), float(attrs["viscosity_poise"]),
                                cycle=_summary_cycle(summary))
    except (AnalysisError, KeyError) as err:
        report["metrics_error"] = f"no cycle metrics: {err}"
    waveforms_png(out / "waveforms.png", series, metrics, str(attrs.get("scene", run_dir.name)))
    report["written"]["waveforms"] = "matplotlib"

    vtk_dir = run_dir / "vtk"
    if not ((vtk_dir / "fluid.pvd").is_file() and (vtk_dir / "structure.pvd").is_file()):
        report["skipped"].update({name: "no VTK snapshots (vtk/fluid.pvd, vtk/structure.pvd)" for name in PICTURES_3D})
        return report
    fluid, structure = read_pvd(vtk_dir / "fluid.pvd"), read_pvd(vtk_dir / "structure.pvd")
    # without cycle metrics: the instant of the largest valve flow, and the last snapshot
    instants = ({"systole": metrics["peak_systole_s"], "diastole": metrics["diastole_s"]} if metrics else
                {"systole": float(series["t_s"][np.argmax(series["q_valve_ml_s"])]), "diastole": fluid[-1][0]})
    snaps = {}
    for phase, time_s in instants.items():
        t_fluid, fluid_file = _nearest(fluid, time_s)
        snaps[phase] = _load_snapshot(vtk_dir, fluid_file, _nearest(structure, t_fluid)[1], t_fluid)
    # the annulus row lies on the tube wall
    radius_um = float(np.hypot(*snaps["systole"].leaflet_um[:, 0, :2].T).max())
    for name, (panels, shape) in _pictures_3d(snaps).items():
        report["written"][name] = _render(out / f"{name}.png", panels, shape, radius_um)
    return report


# --- a built valve's leaflets (zfwarp build-valve) ----------------------------------------------------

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
        _leaflets_pyvista(path, grid_points * 1e4, title, values, label)
    except Exception:      # no OpenGL context here: a plainer picture beats none
        _leaflets_matplotlib(path, grid_points * 1e4, title)


LEAFLET_VIEWS = [("side (x: commissure to commissure)", (0, -1, 0), (0, 0, 1)),
         ("side (y: across the cusps)", (1, 0, 0), (0, 0, 1)),
         ("from the ventricle (-z)", (0, 0, 1), (0, 1, 0))]


def _leaflets_pyvista(path, um, title, values, label):
    import pyvista as pv
    surf = _surface(pv, um, values, label)
    plotter = pv.Plotter(off_screen=True, shape=(1, 3), window_size=(1800, 640))
    clim = None if values is None else np.percentile(values[values > 0], [2, 98])
    for i, (name, direction, up) in enumerate(LEAFLET_VIEWS):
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


def _leaflets_matplotlib(path, um, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(15, 5))
    for i, (name, direction, _) in enumerate(LEAFLET_VIEWS):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        wrapped = np.concatenate([um, um[:1]], axis=0)
        ax.plot_surface(wrapped[..., 0], wrapped[..., 1], wrapped[..., 2], color="lightsteelblue")
        elev, azim = {(0, -1, 0): (0, 90), (1, 0, 0): (0, 180), (0, 0, 1): (-90, 90)}[direction]
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(f"{title}\n{name}", fontsize=9)
        ax.set_xlabel("x (um)"), ax.set_ylabel("y (um)"), ax.set_zlabel("z (um)")
    fig.savefig(path, dpi=100)
    plt.close(fig)
