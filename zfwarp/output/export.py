"""The ParaView series of a run (RUN_DIR/vtk/fluid.pvd and structure.pvd) from its fields.h5.

The run itself writes only HDF5 (any machine can: the GPU machines have no pyvista); the series is
made here, on the run's machine at the end or later by ``python -m zfwarp.pictures``.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from zfwarp.config.errors import ConfigError
from zfwarp.fluid.grid import Grid
from zfwarp.output.pictures import make_pictures
from zfwarp.output.vtk import VTKSeries, fluid_image, structure_polydata
from zfwarp.structure.model import load_h5


def structure_model_of(run_dir: Path):
    """The structure model a run used: RUN_DIR/model.h5, or the model_file its summary names."""

    path = run_dir / "model.h5"
    if not path.is_file():
        summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").is_file() else {}
        path = run_dir / summary.get("model_file", "model.h5")  # a relative one is the run directory's
    if not path.is_file():
        raise ConfigError(f"{run_dir}: no structure model (model.h5, or the summary's model_file {str(path)!r})")
    return load_h5(path)


def fields_grid(f) -> Grid:
    """The grid of an open fields.h5, from its attributes."""
    return Grid(tuple(int(n) for n in f.attrs["cells"]), float(f.attrs["h_cm"]),
                tuple(float(x) for x in f.attrs["origin_cm"]))


def snapshot_meshes(f, s: int, grid: Grid, model=None):
    """Snapshot ``s`` of an open fields.h5 as pyvista meshes: the fluid ImageData (``fluid_image``,
    with the solid cells where the file has them) and, given the run's structure ``model``, the
    structure PolyData (``structure_polydata``); None without a model."""
    solid = f["solid_cells"][...] if "solid_cells" in f else None
    fluid = fluid_image(grid, *(f[name][s].astype(float) for name in ("u_cm_s", "v_cm_s", "w_cm_s", "p_dyn_cm2")),
                        solid)
    return fluid, None if model is None else structure_polydata(model, f["points_cm"][s].astype(float))


def export_vtk(run_dir: str | Path) -> int:
    """Write RUN_DIR/vtk/ from RUN_DIR/fields.h5; returns the number of snapshots (0: nothing written)."""
    import h5py

    run_dir = Path(run_dir)
    with h5py.File(run_dir / "fields.h5", "r") as f:
        times = f["t_s"][...]
        if not len(times):
            return 0
        grid = fields_grid(f)
        model = structure_model_of(run_dir) if "points_cm" in f else None
        fluid = VTKSeries(run_dir / "vtk", "fluid")
        structure = VTKSeries(run_dir / "vtk", "structure") if model is not None else None
        for s, t in enumerate(times):
            image, poly = snapshot_meshes(f, s, grid, model)
            fluid.add(float(t), image)
            if structure is not None:
                structure.add(float(t), poly)
    return len(times)


def run_pictures(out: Path) -> list[str]:
    """The VTK series, the PNGs and the movie of a finished run, where pyvista, matplotlib and imageio
    are installed; the lines that say what was written."""
    missing = [m for m in ("pyvista", "matplotlib", "imageio") if importlib.util.find_spec(m) is None]
    if missing:
        return [f"no VTK series or pictures here ({', '.join(missing)} not installed): run python -m zfwarp.pictures "
                f"{out} where they are"]

    frames = export_vtk(out)
    report = make_pictures(out)
    lines = [(f"wrote {frames} VTK snapshots to {out}/vtk/ and " if frames else "wrote ") +
             f"{', '.join(report['written'])} to {out}/pictures/"]
    lines += [f"skipped {name}: {reason}" for name, reason in report["skipped"].items()]
    if report["metrics_error"]:
        lines.append(report["metrics_error"])
    return lines
