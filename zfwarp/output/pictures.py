"""The paper's figures of a valve run, as PNGs, and a movie of the cycle, from its run directory.

Reads DIR/timeseries.h5, DIR/summary.json (optional: which cycle it analysed) and the ParaView series
DIR/vtk/fluid.pvd and DIR/vtk/structure.pvd. The waveforms come from the time series alone; the flow
and streamline figures show instants evenly spaced through the analysed cycle, the mechanics maps the
snapshots nearest peak systole and the end of diastole (analysis.cycle_metrics; without closure the
peak closing load, so named); mechanics_against_load.png each leaflet mean against the closing load
over the closed phase (summary.json's ``mechanics_closed_phase``, from zfwarp report); the movie every
snapshot (output.movie). The 3D panels are drawn by output.render3d (pyvista, or matplotlib where it cannot
render); the report says which drew each file. ``render_leaflets`` draws a built valve's leaflets
(``zfwarp build-valve``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from zfwarp.analysis.cycle import AnalysisError, cycle_metrics
from zfwarp.config.errors import ConfigError
from zfwarp.config.units import ML_PER_UL
from zfwarp.output import render3d
from zfwarp.output.movie import write_movie
from zfwarp.output.render3d import (
    VIEWS,
    Panel,
    Snapshot,
    load_snapshot,
    nearest,
    percentile_range,
    phase_name,
    render,
    symmetric_range,
)
from zfwarp.output.vtk import read_pvd

DEFAULT_INSTANTS = 6
MECHANICS = [("stretch", "stretch", ""), ("stress", "stress", " (dyn/cm^2)"),
             ("modulus", "tangent modulus", " (dyn/cm^2)")]
FIELD_NAMES = {"stretch": "stretch_{d}", "stress": "stress_{d}_dyn_cm2", "modulus": "modulus_{d}_dyn_cm2"}
DIRECTIONS = (("circumferential", "circ"), ("radial", "radial"))
# the paper's three views of the flow figure: a slice x = 0 through the axis seen from the side (the
# leaflets cut away in front of it, so the orifice shows), en face from the aorta with a slice at the
# annulus z = 0, and the leaflets at an angle
PICTURES_3D = ("flow_cycle.png", "streamlines_cycle.png", "mechanics.png")


def read_timeseries(path: Path) -> tuple[dict, dict]:
    import h5py
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in f}, {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}


def write_png(path: Path, image: np.ndarray) -> None:
    import imageio.v3 as iio
    iio.imwrite(path, image)


# --- waveforms ---------------------------------------------------------------------------------------

def waveforms_png(path: Path, series: dict, metrics: dict | None, title: str, instants_s=()) -> None:
    """Pressures and flows against time, systole shaded, the mechanics snapshots and the numbered
    instants of the flow figures marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t_ms = series["t_s"] * 1e3
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    top.plot(t_ms, series["p_v_mmhg"], label="P_V (ventricle, inlet)", color="tab:red")
    top.plot(t_ms, series["p_ao_mmhg"], label="P_Ao (aorta, outlet)", color="tab:blue")
    top.set_ylabel("pressure (mmHg)")
    q_ul_s = series["q_valve_ml_s"] / ML_PER_UL
    bottom.plot(t_ms, q_ul_s, label="Q valve (annulus, z = 0)", color="k")
    if "q_outlet_ml_s" in series:
        bottom.plot(t_ms, series["q_outlet_ml_s"] / ML_PER_UL, label="Q outlet", color="tab:green", lw=1, ls="--")
    bottom.axhline(0.0, color="0.6", lw=0.6)
    bottom.set_ylabel("flow rate (ul/s)")
    bottom.set_xlabel("t (ms)")
    if len(instants_s):
        at_ms = np.asarray(instants_s) * 1e3
        bottom.plot(at_ms, np.interp(at_ms, t_ms, q_ul_s), "o", color="tab:purple", ms=5,
                    label="instants of flow_cycle.png")
        for n, t in enumerate(at_ms):
            bottom.annotate(str(n + 1), (t, np.interp(t, t_ms, q_ul_s)), textcoords="offset points", xytext=(0, 6),
                            ha="center", fontsize=8, color="tab:purple")
    if metrics is not None:
        for ax in (top, bottom):
            ax.axvspan(metrics["systole_start_s"] * 1e3, metrics["systole_end_s"] * 1e3, color="tab:orange",
                       alpha=0.15, label="systole (P_V > P_Ao to Q < 0)")
            for (name, time_s), style in zip((("peak systole", metrics["peak_systole_s"]), mechanics_reading(metrics)),
                                             (":", "-.")):
                ax.axvline(time_s * 1e3, color="0.3", ls=style, lw=0.8, label=f"{name} (mechanics.png)")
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


MECHANICS_LOAD_PNG = "mechanics_against_load.png"


def mechanics_load_png(path: Path, closed: dict, reading: dict, title: str) -> None:
    """Each leaflet mean against the closing load P_Ao - P_V over the closed phase (summary.json's
    ``mechanics_closed_phase``), the snapshots coloured by time and the reported one ringed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    table = closed["closed_phase"]
    t_ms, load = np.asarray(table["t_s"]) * 1e3, np.asarray(table["load_mmhg"])
    fig, axes = plt.subplots(len(MECHANICS), len(DIRECTIONS), figsize=(9, 8.5), sharex=True, layout="constrained")
    for row, (key, name, unit) in enumerate(MECHANICS):
        for col, (direction, d) in enumerate(DIRECTIONS):
            ax = axes[row, col]
            mean = f"{key}_{d}_mean"
            dots = ax.scatter(load, table[mean], c=t_ms, s=14, cmap="viridis")
            ax.plot(load, table[mean], color="0.7", lw=0.6, zorder=0)
            ax.plot([reading["load_mmhg"]], [reading[mean]], "o", mfc="none", mec="tab:red", ms=10,
                    label=f"reported, t = {reading['t_s'] * 1e3:.1f} ms")
            ax.set_ylabel(f"{'circ.' if d == 'circ' else d} {name}{unit}", fontsize=8)
            ax.grid(alpha=0.3)
            if row == len(MECHANICS) - 1:
                ax.set_xlabel("P_Ao - P_V (mmHg)")
    axes[0, 0].legend(fontsize=7)
    fig.colorbar(dots, ax=axes, label="t (ms)", shrink=0.6)
    fig.suptitle(f"{title}: leaflet means (layer {closed['layer']}) against the closing load, closed phase\n"
                 f"reported: {reading['rule'].replace(' (', chr(10) + '(', 1)}", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mechanics_reading(metrics: dict) -> tuple[str, float]:
    """The name and instant of the mechanics' second snapshot: the end of diastole, or where the valve
    does not close the peak of its load, named so."""
    if metrics["diastole_s"] is None:
        return "no closure, peak load", metrics["peak_load_s"]
    return "diastole", metrics["diastole_s"]


# --- instants and phases -----------------------------------------------------------------------------

def flow_instants(fluid: list, window_s: tuple, count: int | None, cycle_name: str) -> list:
    """``count`` fluid snapshots (time, file) evenly spaced through the window [start, end), the first
    its first snapshot (default: DEFAULT_INSTANTS, or every snapshot where it holds fewer)."""
    start, end = window_s
    tol = 1e-6 * max(end - start, 1e-12)
    inside = [entry for entry in fluid if start - tol <= entry[0] < end - tol]
    if count is None:
        count = min(DEFAULT_INSTANTS, len(inside))
    if not 1 <= count <= len(inside):
        raise ConfigError(f"--instants {count}: expected 1 to {len(inside)}, the fluid snapshots in {cycle_name} "
                          f"({start * 1e3:.1f} to {end * 1e3:.1f} ms)")
    return [inside[i * len(inside) // count] for i in range(count)]


# --- the pictures' panels ----------------------------------------------------------------------------

def flow_panels(snaps: list, phases: list) -> list:
    """The flow figure: a row per view (side, en face, angled), a column per instant; the colour bar
    of w once, in the last column."""
    panels = []
    for row, (view_name, view) in VIEWS.items():
        for n, (snap, phase) in enumerate(zip(snaps, phases)):
            title = f"{n + 1}: t = {snap.time_s * 1e3:.1f} ms {phase}" + (f"\n{view_name}" if n == 0 else "")
            panels.append(Panel(title, snap, bar=n == len(snaps) - 1, **view))
    return panels


def streamline_panels(snaps: list, phases: list) -> list:
    """Streamlines through a disc below the valve, coloured by w, the leaflets cut away in front."""
    return [Panel(f"{n + 1}: t = {snap.time_s * 1e3:.1f} ms {phase}" + ("\nstreamlines, side view" if n == 0 else ""),
                  snap, (1, 0, 0), streamlines=True, cutaway=True, bar=n == len(snaps) - 1)
            for n, (snap, phase) in enumerate(zip(snaps, phases))]


def mechanics_panels(snaps: dict) -> tuple[list, dict]:
    """The mechanics maps as the paper's: a row per quantity, for each direction systole beside diastole
    on one colour range (2nd to 98th percentile of both), its bar at the second (diastole) panel. Returns the
    panels and {field: {phase: range}} as drawn."""
    panels, ranges = [], {}
    for key, title, unit in MECHANICS:
        for direction, d in DIRECTIONS:
            field = FIELD_NAMES[key].format(d=d)
            clim = percentile_range(*(snap.fields[field] for snap in snaps.values()))
            for phase, snap in snaps.items():
                panels.append(Panel(f"{direction} {title}\n{phase}, t = {snap.time_s * 1e3:.1f} ms", snap,
                                    (0.3, -1.0, 0.6), values=field, label=f"{d}. {title}{unit}", clim=clim,
                                    bar=phase != "systole"))
                ranges.setdefault(field, {})[phase] = clim
    return panels, ranges


def _w_max(snaps) -> float:
    return max(float(np.abs(snap.fluid.cell_data["w_cm_s"]).max()) for snap in snaps)


def _summary_cycle(summary: dict) -> int:
    """The cycle summary.json analysed, counted from 1 (format 1 counted from 0)."""
    cycle = int(summary.get("cycle", -1))
    return cycle + 1 if cycle >= 0 and summary.get("format_version", 1) < 2 else cycle


def make_pictures(run_dir: str | Path, out_dir: str | Path | None = None, instants: int | None = None,
                  movie: bool = True) -> dict:
    """Every picture of a run, and the movie unless ``movie`` is false, into ``out_dir`` (default
    RUN_DIR/pictures); ``instants``: how many instants the flow figures show.

    Returns {"written": {file: renderer}, "skipped": {file: reason}, "metrics_error": str or None,
    "cycle_window_s": [start, end], "instants_s": [...], "phases": [...], "colour_ranges": {file: ...}},
    also written as pictures.json beside the pictures.
    """
    run_dir = Path(run_dir)
    series_path = run_dir / "timeseries.h5"
    if not series_path.is_file():
        raise ConfigError(f"{run_dir}: no timeseries.h5 (is it a run directory of zfwarp simulate?)")
    if instants is not None and instants < 1:
        raise ConfigError(f"--instants {instants}: expected a count of at least 1")
    series, attrs = read_timeseries(series_path)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    out = Path(out_dir) if out_dir is not None else run_dir / "pictures"
    out.mkdir(parents=True, exist_ok=True)
    report = {"written": {}, "skipped": {}, "metrics_error": None, "cycle_window_s": None, "instants_s": [],
              "phases": [], "colour_ranges": {}}

    metrics = None
    try:
        metrics = cycle_metrics(series, float(attrs["cycle_s"]), float(attrs["tube_radius_cm"]),
                                float(attrs["density_g_cm3"]), float(attrs["viscosity_poise"]),
                                cycle=_summary_cycle(summary))
    except (AnalysisError, KeyError) as err:
        report["metrics_error"] = f"no cycle metrics: {err}"
    scene = str(attrs.get("scene", run_dir.name))
    if summary.get("mechanics_closed_phase"):       # drawn from the report's numbers, no snapshot needed
        mechanics_load_png(out / MECHANICS_LOAD_PNG, summary["mechanics_closed_phase"], summary["mechanics_diastole"],
                           scene)
        report["written"][MECHANICS_LOAD_PNG] = "matplotlib"
    vtk_dir = run_dir / "vtk"
    no_leaflets = not_a_valve_reason(run_dir)
    if no_leaflets or not ((vtk_dir / "fluid.pvd").is_file() and (vtk_dir / "structure.pvd").is_file()):
        waveforms_png(out / "waveforms.png", series, metrics, scene)
        report["written"]["waveforms.png"] = "matplotlib"
        reason = no_leaflets or no_snapshots_reason(run_dir, series)
        report["skipped"].update({name: reason for name in (*PICTURES_3D, "movie")})
        return _with_index(out, report)

    fluid, structure = read_pvd(vtk_dir / "fluid.pvd"), read_pvd(vtk_dir / "structure.pvd")
    window = ((metrics["cycle_start_s"], metrics["cycle_end_s"]) if metrics else
              (fluid[0][0], fluid[-1][0] + 1e-9))     # without metrics: every snapshot
    chosen = flow_instants(fluid, window, instants, f"cycle {metrics['cycle']}" if metrics else "the run")
    load = lambda entry: load_snapshot(vtk_dir, entry[1], nearest(structure, entry[0])[1], entry[0])
    snaps = [load(entry) for entry in chosen]
    phases = [phase_name(snap.time_s, metrics) for snap in snaps]
    report.update(cycle_window_s=list(window), instants_s=[snap.time_s for snap in snaps], phases=phases)
    waveforms_png(out / "waveforms.png", series, metrics, scene, report["instants_s"])
    report["written"]["waveforms.png"] = "matplotlib"

    radius_um = float(np.hypot(*snaps[0].leaflet_um[:, 0, :2].T).max())    # the annulus row lies on the wall
    w_clim = symmetric_range(_w_max(snaps))
    for name, panels, shape in (("flow_cycle.png", flow_panels(snaps, phases), (len(VIEWS), len(snaps))),
                                ("streamlines_cycle.png", streamline_panels(snaps, phases), (1, len(snaps)))):
        image, report["written"][name] = render(panels, shape, radius_um, w_clim)
        write_png(out / name, image)
        report["colour_ranges"][name] = {"w_cm_s": list(w_clim)}

    # without cycle metrics: the instant of the largest valve flow, and the last snapshot
    mech_times = ({"systole": metrics["peak_systole_s"], **dict([mechanics_reading(metrics)])} if metrics else
                  {"systole": float(series["t_s"][np.argmax(series["q_valve_ml_s"])]), "diastole": fluid[-1][0]})
    mech_snaps = {phase: load(nearest(fluid, time_s)) for phase, time_s in mech_times.items()}
    panels, ranges = mechanics_panels(mech_snaps)
    image, report["written"]["mechanics.png"] = render(panels, (len(MECHANICS), 2 * len(DIRECTIONS)), radius_um,
                                                       w_clim)
    write_png(out / "mechanics.png", image)
    report["colour_ranges"]["mechanics.png"] = {field: {phase: list(r) for phase, r in by_phase.items()}
                                                for field, by_phase in ranges.items()}
    if movie:
        report["written"].update(write_movie(out, vtk_dir, fluid, structure, metrics, radius_um))
    else:
        report["skipped"]["movie"] = "--no-movie"
    return _with_index(out, report)


def not_a_valve_reason(run_dir: Path) -> str | None:
    """Why the leaflet pictures cannot be drawn where a run's structure is not a valve (one line), or
    None (a valve, or a run without a structure model)."""
    from zfwarp.output.export import structure_model_of
    from zfwarp.structure.leaflets import require_valve

    try:
        model = structure_model_of(run_dir)
    except ConfigError:
        return None  # no structure at all: no_snapshots_reason says what there is to draw
    try:
        require_valve(model, "the leaflet pictures")
    except ConfigError as err:
        return str(err)
    return None


def no_snapshots_reason(run_dir: Path, series: dict) -> str:
    """Why a run directory has no VTK series (vtk/fluid.pvd and vtk/structure.pvd) to draw, and how
    to get one."""
    import h5py

    missing = "no VTK snapshots (vtk/fluid.pvd, vtk/structure.pvd)"
    path = run_dir / "fields.h5"
    if not path.is_file():
        return f"{missing} and no fields.h5 to make them from"
    with h5py.File(path, "r") as f:
        count, has_points, attrs = f["t_s"].shape[0], "points_cm" in f, dict(f.attrs)
    if count and not has_points:
        return f"{missing}: fields.h5 holds no structure points (the scene has no [ib] structure to draw)"
    if count:
        return f"{missing}: make them from fields.h5's {count} snapshots with zfwarp pictures {run_dir}"
    times, steps = series.get("t_s", ()), series.get("step", ())
    ended = ("it stopped before its first time-series row" if not len(times) else
             f"it ended at t = {float(times[-1]):.6g} s" + (f" (step {int(steps[-1])})" if len(steps) else ""))
    every, start = int(attrs.get("snapshot_every_steps", 0)), int(attrs.get("snapshot_from_step", 0))
    first = (f" at step {-(-max(start, 1) // every) * every} (every {every} steps"
             + (f" from step {start}, [output] fields_from_s" if start else "") + ")") if every else ""
    return (f"fields.h5 holds no snapshots: the run wrote none because {ended}, before its first field snapshot"
            f"{first}; set [output] fields_every_s (or an earlier fields_from_s) or run longer")


def _with_index(out: Path, report: dict) -> dict:
    """The report, also as pictures.json: what each file shows (instants, phases, colour ranges)."""
    (out / "pictures.json").write_text(json.dumps(report, indent=1) + "\n")
    return report


# --- a built valve's leaflets (zfwarp build-valve) ----------------------------------------------------

LEAFLET_VIEWS = [("side (x: commissure to commissure)", (0, 1, 0), (0, 0, 1)),
                 ("side (y: across the cusps)", (-1, 0, 0), (0, 0, 1)),
                 ("from the ventricle (-z)", (0, 0, -1), (0, 1, 0))]


def render_leaflets(path: str | Path, grid_points_cm: np.ndarray, title: str, values=None, label: str = "") -> None:
    """Side views and the view from the ventricle (-z) of one leaflet configuration, in microns."""
    um = np.asarray(grid_points_cm) * render3d.UM_PER_CM
    snap = Snapshot(0.0, um, {} if values is None else {label: np.asarray(values, float).reshape(um.shape[:2])},
                    None)
    clim = None if values is None else percentile_range(snap.fields[label])
    panels = [Panel(f"{title}\n{name}", snap, view, up=up, values=None if values is None else label, label=label,
                    clim=clim, bar=n == len(LEAFLET_VIEWS) - 1)
              for n, (name, view, up) in enumerate(LEAFLET_VIEWS)]
    write_png(Path(path), render(panels, (1, len(panels)), 0.0, (-1.0, 1.0))[0])
