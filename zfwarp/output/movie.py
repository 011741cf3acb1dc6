"""The movie of a run: one frame per fluid snapshot, the leaflets cut away over the slice x = 0 of the
axial velocity beside the view en face from the aorta with the slice at the annulus, on one colour
scale for the whole movie, the time and the phase of the cycle in the title.

Written with imageio: valve_cycle.gif (pillow) always, valve_cycle.mp4 as well where imageio-ffmpeg
is installed.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from zfwarp.output.render3d import VIEWS, Panel, load_fluid, load_snapshot, nearest, phase_name, render, symmetric_range

FRAME_S = 0.25               # a frame's duration: 16 snapshots a cycle play in 4 s
MOVIE_VIEWS = (VIEWS["side"], VIEWS["en_face"])


def movie_w_max(vtk_dir: Path, fluid: list) -> float:
    """The largest |w| (cm/s) over every snapshot: the movie's colour scale (read before any frame)."""
    return max(float(np.abs(load_fluid(vtk_dir / file).cell_data["w_cm_s"]).max()) for _, file in fluid)


def frame_panels(snap, phase: str) -> list:
    heading = f"t = {snap.time_s * 1e3:.1f} ms" + (f", {phase}" if phase else "")
    return [Panel(f"{heading}\n{name}" if n == 0 else name, snap, bar=n == len(MOVIE_VIEWS) - 1, **view)
            for n, (name, view) in enumerate(MOVIE_VIEWS)]


def write_movie(out: Path, vtk_dir: Path, fluid: list, structure: list, metrics: dict | None,
                radius_um: float) -> dict:
    """valve_cycle.gif (and .mp4) under ``out`` from the series' (time, file) entries; {file: renderer}.

    Every frame is drawn by the renderer that drew the first, so all have one size and one look.
    """
    import imageio.v3 as iio

    w_clim = symmetric_range(movie_w_max(vtk_dir, fluid))
    frames, renderer = [], None
    for time_s, fluid_file in fluid:
        snap = load_snapshot(vtk_dir, fluid_file, nearest(structure, time_s)[1], time_s)
        image, renderer = render(frame_panels(snap, phase_name(time_s, metrics)), (1, len(MOVIE_VIEWS)), radius_um,
                                 w_clim, renderer)
        frames.append(image)
    written = {}
    # pillow merges identical consecutive frames; the time in every title keeps them apart
    iio.imwrite(out / "valve_cycle.gif", np.stack(frames), duration=int(FRAME_S * 1000), loop=0)
    written["valve_cycle.gif"] = renderer
    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        iio.imwrite(out / "valve_cycle.mp4", np.stack(frames), plugin="FFMPEG", fps=1.0 / FRAME_S)
        written["valve_cycle.mp4"] = renderer
    return written
