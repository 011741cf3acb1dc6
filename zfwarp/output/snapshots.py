"""Snapshot files: named arrays saved at instants of a run, appended and flushed as the run goes (a
killed run keeps every snapshot written before), in plain HDF5 so any machine can write them.

A run writes two: structure.h5 (the leaflet points' positions, often: the leaflet mechanics are
computed from it at any saved instant) and fields.h5 (the fluid and all points, seldom: the VTK
series for ParaView and the pictures are made from it, also on another machine).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


class SnapshotRecorder:
    """Datasets ``t_s`` (s,) and one (s, *shape) dataset per named array; constant arrays and
    attributes are written once."""

    def __init__(self, path: Path, shapes: dict[str, tuple], dtype, constants: dict | None = None,
                 attrs: dict | None = None):
        import h5py

        self.path = Path(path)
        self._file = h5py.File(self.path, "w")
        self._t = self._file.create_dataset("t_s", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
        self._data = {name: self._file.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype,
                                                      chunks=(1, *shape))
                      for name, shape in shapes.items()}
        for name, value in (constants or {}).items():
            self._file.create_dataset(name, data=value)
        for key, value in (attrs or {}).items():
            self._file.attrs[key] = value

    def add(self, t_s: float, **arrays: np.ndarray) -> None:
        s = self._t.shape[0]
        self._t.resize((s + 1,))
        self._t[s] = t_s
        for name, dataset in self._data.items():
            dataset.resize((s + 1, *dataset.shape[1:]))
            dataset[s] = arrays[name]
        self._file.flush()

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
