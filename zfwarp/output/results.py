"""A run directory from Python: ``zfwarp.open_run(RUN_DIR)``.

    run = zfwarp.open_run("runs/zebrafish_small-20260101-120000")
    run.summary["stroke_volume_nl"]             # summary.json
    run.timeseries["q_valve_ml_s"].plot()       # xarray, time t_s as the coordinate
    run.fields["w_cm_s"].sel(z_face_cm=0.0, method="nearest").isel(t_s=-1)   # lazily read
    run.structure["positions_cm"]               # structure.h5: the leaflet points, more often than fields.h5
    fluid, structure, t_s = run.snapshot(-1)    # pyvista ImageData and PolyData
    run.structure_model                         # model.h5, a zfwarp.structure.model.StructureModel

The files are read when first asked for; ``fields`` keeps fields.h5 open until ``close()`` (or the
end of a ``with`` block). xarray (with h5netcdf) and pyvista are needed only by the attributes that
return their objects.
"""

from __future__ import annotations

import importlib.util
import json
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.output.export import fields_grid, snapshot_meshes, structure_model_of


class RunSnapshot(NamedTuple):
    """A field snapshot as pyvista meshes: the fluid (ImageData over the cells, cm) and the structure
    (PolyData: links as lines, leaflet layers as quads; None for a run without a structure model),
    and its time."""

    fluid: object
    structure: object
    time_s: float


def _require(*modules: str, what: str) -> None:
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise ModuleNotFoundError(f"{what} needs {' and '.join(missing)}: pip install {' '.join(missing)}")


def open_run(run_dir: str | Path) -> "Run":
    """The run directory ``run_dir`` of ``zfwarp simulate`` (or of a script's ``scene_writers``); a
    ConfigError for a directory that holds no run (no timeseries.h5)."""
    return Run(run_dir)


class Run:
    """The files of one run directory (docs/outputs.md), each read on first use."""

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir)
        if not self.path.is_dir():
            raise ConfigError(f"{self.path}: not a directory, expected a run directory of zfwarp simulate")
        if not (self.path / "timeseries.h5").is_file():
            raise ConfigError(f"{self.path}: no timeseries.h5, expected a run directory of zfwarp simulate")
        self._fields = None

    @cached_property
    def summary(self) -> dict:
        """summary.json ({} while the run goes or where it stopped early)."""
        path = self.path / "summary.json"
        return json.loads(path.read_text()) if path.is_file() else {}

    @cached_property
    def timeseries(self):
        """timeseries.h5 as an xarray.Dataset in memory: a variable per column, the time ``t_s`` its
        coordinate, each with its ``units``."""
        with self._open_xarray("timeseries.h5") as ds:
            return ds.load()

    @property
    def fields(self):
        """fields.h5 as an xarray.Dataset, read lazily: ``u_cm_s``, ``v_cm_s``, ``w_cm_s`` (faces),
        ``p_dyn_cm2`` (cells), ``points_cm``, over ``t_s`` and the grid's coordinates (cm)."""
        if self._fields is None:
            self._fields = self._open_xarray("fields.h5")
        return self._fields

    @cached_property
    def structure(self):
        """structure.h5 as an xarray.Dataset in memory: ``positions_cm`` of the leaflet points over
        ``t_s``, ``point_index`` (their numbers in the structure model) and ``component``."""
        with self._open_xarray("structure.h5") as ds:
            return ds.load()

    @cached_property
    def times_s(self) -> np.ndarray:
        """The times of the field snapshots (s)."""
        with h5py.File(self._file("fields.h5"), "r") as f:
            return f["t_s"][()]

    @cached_property
    def structure_model(self):
        """The structure the run used (model.h5, or the file its summary names), a StructureModel."""
        return structure_model_of(self.path)

    def snapshot(self, index: int) -> RunSnapshot:
        """Field snapshot ``index`` (negative from the end) as pyvista meshes (``RunSnapshot``)."""
        _require("pyvista", what="Run.snapshot")
        count = len(self.times_s)
        if not -count <= index < count:
            raise IndexError(f"snapshot {index}: {self._file('fields.h5')} holds {count} snapshots")
        index %= count
        with h5py.File(self._file("fields.h5"), "r") as f:
            fluid, structure = snapshot_meshes(f, index, fields_grid(f), self._model() if "points_cm" in f else None)
        return RunSnapshot(fluid, structure, float(self.times_s[index]))

    def close(self) -> None:
        """Close fields.h5 (``fields``)."""
        if self._fields is not None:
            self._fields.close()
            self._fields = None

    def __enter__(self) -> "Run":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        summary, parts = self.summary, []
        if "steps" in summary:
            parts.append(f"scene {summary.get('scene')!r}, {summary['steps']} steps to t = {summary['time_s']:.6g} s")
        else:
            with h5py.File(self.path / "timeseries.h5", "r") as f:
                last = {name: f[name][-1] for name in ("step", "t_s") if name in f and f[name].shape[0]}
            parts.append("no summary.json" + (f", time series to step {last['step']}, t = {last['t_s']:.6g} s"
                                               if len(last) == 2 else ""))
        has_fields = (self.path / "fields.h5").is_file()
        parts.append(f"{len(self.times_s)} field snapshots" if has_fields else "no fields.h5")
        if summary.get("stroke_volume_nl") is not None:
            parts.append(f"cycle {summary['cycle']}: stroke volume {summary['stroke_volume_nl']:.4g} nl, "
                         f"Q max {summary['q_max_ul_s']:.4g} ul/s")
        return f"Run({str(self.path)!r}: {'; '.join(parts)})"

    def _file(self, name: str) -> Path:
        path = self.path / name
        if not path.is_file():
            raise ConfigError(f"{self.path}: no {name} (docs/outputs.md says which run writes it)")
        return path

    def _model(self):
        """The structure model, or None for a run whose structure was not a model file (a body given
        from Python)."""
        try:
            return self.structure_model
        except ConfigError:
            return None

    def _open_xarray(self, name: str):
        _require("xarray", "h5netcdf", what=f"Run's {name}")
        import xarray as xr

        # phony dimensions only for files of versions that did not name them
        return xr.open_dataset(self._file(name), engine="h5netcdf", phony_dims="access")
