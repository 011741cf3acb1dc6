"""Snapshot files: named arrays saved at instants of a run, appended and flushed as the run goes (a
killed run keeps every snapshot written before), in plain HDF5 so any machine can write them.

A run writes two: structure.h5 (the leaflet points' positions, often: the leaflet mechanics are
computed from it at any saved instant) and fields.h5 (the fluid and all points, seldom: the VTK
series for ParaView and the pictures are made from it, also on another machine). Both are labelled
for netCDF readers (``output.labels``): ``xarray.open_dataset(path, engine="h5netcdf")`` gives every
array with named dimensions, its coordinates and units.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.output import error_reason
from zfwarp.output.labels import Variable, describe, write_coordinate

TIME = "t_s"


class SnapshotRecorder:
    """Datasets ``t_s`` (s,) and one (s, ...) dataset per snapshot variable over the dimensions it
    names; the coordinates of those dimensions (each its dimension's scale, ``output.labels``), the
    constants and the attributes are written once. ``resume_after`` (a resumed run): reopen the file
    and drop the snapshots after that time, which the run computes again."""

    def __init__(self, path: Path, variables: dict[str, Variable], dtype, coordinates: dict[str, Variable],
                 constants: dict[str, Variable] | None = None, attrs: dict | None = None, *,
                 resume_after: float | None = None):
        import h5py

        self.path = Path(path)
        shapes = {name: tuple(len(coordinates[d].data) for d in v.dims) for name, v in variables.items()}
        if resume_after is not None:
            self._reopen(shapes, resume_after)
            return
        self._file = h5py.File(self.path, "w")
        self._t = write_coordinate(self._file, TIME, Variable("time"), shape=(0,), maxshape=(None,), dtype="f8",
                                   chunks=(256,))
        for name, coordinate in coordinates.items():
            write_coordinate(self._file, name, coordinate)
        self._data = {}
        for name, variable in variables.items():
            shape = shapes[name]
            self._data[name] = self._file.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape),
                                                         dtype=dtype, chunks=(1, *shape))
            describe(self._data[name], variable, (TIME, *variable.dims))
        for name, constant in (constants or {}).items():
            describe(self._file.create_dataset(name, data=constant.data), constant)
        for key, value in (attrs or {}).items():
            self._file.attrs[key] = value

    def _reopen(self, shapes: dict[str, tuple], after: float) -> None:
        import h5py

        try:
            self._file = h5py.File(self.path, "r+")
            self._t = self._file["t_s"]
            self._data = {name: self._file[name] for name in shapes}
        except (OSError, KeyError) as err:
            raise ConfigError(f"--resume: {self.path} cannot be read ({error_reason(err)}); expected the snapshots "
                              "the interrupted run wrote (move it away to resume without them)") from None
        for name, dataset in self._data.items():
            if dataset.shape[1:] != tuple(shapes[name]):
                raise ConfigError(f"--resume: {self.path} {name} has snapshots of shape {dataset.shape[1:]}, this run "
                                  f"writes {tuple(shapes[name])}")
        # a kill inside add() can leave t_s one longer than the arrays
        kept = min(int(np.searchsorted(self._t[()], after, side="right")), *(d.shape[0] for d in self._data.values()))
        for dataset in (self._t, *self._data.values()):
            dataset.resize((kept, *dataset.shape[1:]))
        self._file.flush()

    def add(self, t_s: float, **arrays: np.ndarray) -> None:
        s = self._t.shape[0]
        self._t.resize((s + 1,))
        self._t[s] = t_s
        for name, dataset in self._data.items():
            dataset.resize((s + 1, *dataset.shape[1:]))
            dataset[s] = arrays[name]
        self._file.flush()

    @property
    def file(self):
        """The open h5py.File, for a writer that adds its own datasets beside the snapshots."""
        return self._file

    @property
    def count(self) -> int:
        return self._t.shape[0]

    def close(self) -> None:
        self._file.close()


def read_snapshots(path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named datasets (and ``t_s``) of a snapshot file, as arrays."""
    import h5py

    with h5py.File(path, "r") as f:
        return {name: f[name][...] for name in ("t_s", *names)}
