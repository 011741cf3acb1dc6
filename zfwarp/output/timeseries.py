"""A time series appended as a run goes: rows are buffered and written in chunks, so a run killed
at any moment (even by SIGKILL) leaves a readable file with every row flushed before it.

The file has one resizable, chunked dataset per column, all of one length, and the attributes
given. The first column is the key a resume truncates on (the step, or the time). Each dataset
carries its ``units`` (read from the name's unit suffix, ``q_valve_ml_s`` -> ``ml/s``) and its
``long_name``; ``t_s`` is a dimension scale of all the others, so netCDF readers (xarray with
h5netcdf) open the file with time as its coordinate (``output.labels``); counts (``step``,
``cg_iterations``) are integers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.output import error_reason, hdf5_os_error, new_hdf5, output_error, replacing, set_attrs
from zfwarp.output.labels import Variable, describe

CHUNK_ROWS = 1024
INTEGER_COLUMNS = ("step", "cg_iterations")


def column_dtype(name: str):
    """int64 for a count, float64 for the rest."""
    return np.int64 if name in INTEGER_COLUMNS else np.float64


def describe_columns(f, columns: list[str], long_names: dict[str, str] | None = None) -> None:
    """Units and long names (default the column's name) on every column; ``t_s`` as the dimension
    scale of the others."""
    long_names = long_names or {}
    if "t_s" in columns:
        f["t_s"].make_scale("t_s")
    for name in columns:
        dims = ("t_s",) if "t_s" in columns and name != "t_s" else ()
        describe(f[name], Variable(long_names.get(name) or name.replace("_", " ")), dims)


class TimeseriesWriter:
    """``TimeseriesWriter(path, columns, attrs)`` starts a new file (replacing one there);
    ``TimeseriesWriter.resume(path, after)`` continues one. ``append`` a row per sample; every
    ``flush_every`` rows (and on ``flush``/``close``) the buffer goes to the file and to the OS.
    ``long_names``: what each column is (its ``long_name``; default the name)."""

    def __init__(self, path: Path, columns: list[str], attrs: dict | None = None, *, flush_every: int = 50,
                 initial_rows: dict[str, np.ndarray] | None = None, long_names: dict[str, str] | None = None):
        import h5py

        if not columns or len(set(columns)) != len(columns):
            raise ValueError(f"columns {columns!r}: expected distinct names")
        if flush_every < 1:
            raise ValueError(f"flush_every = {flush_every}: expected at least 1")
        self.path = Path(path)
        self.columns = list(columns)
        self.flush_every = flush_every
        self._buffer: list[list[float]] = []
        rows = initial_rows or {}
        # created complete (the rows kept by a resume included) beside the old file, then renamed
        with replacing(self.path) as tmp, new_hdf5(tmp) as f:
            for name in self.columns:
                dtype = column_dtype(name)
                f.create_dataset(name, data=rows.get(name, np.zeros(0, dtype)), maxshape=(None,), chunks=(CHUNK_ROWS,),
                                 dtype=dtype)
            describe_columns(f, self.columns, long_names)
            set_attrs(f, {**(attrs or {}), "columns": self.columns})
        try:
            self._file = h5py.File(self.path, "r+")
        except OSError as err:
            raise output_error(self.path, err) from None
        self.rows_written = len(rows.get(self.columns[0], ()))

    @classmethod
    def resume(cls, path: Path, after: float, *, flush_every: int = 50) -> "TimeseriesWriter":
        """Reopen ``path`` for appending, without the rows whose key (first column) is above ``after``
        (those the resumed run computes again): the resumed series has no duplicates and no gaps."""
        import h5py

        path = Path(path)
        try:
            with h5py.File(path, "r") as f:
                columns = list(f.attrs["columns"])
                data = {name: f[name][()] for name in columns}
                long_names = {name: f[name].attrs.get("long_name") for name in columns}
                # "stopped" said how the interrupted run ended; the resumed one goes on
                attrs = {k: v for k, v in f.attrs.items() if k not in ("columns", "stopped")}
        except (OSError, KeyError) as err:
            raise ConfigError(f"--resume: the time series {path} cannot be read ({error_reason(err)}); expected "
                              "the file the interrupted run wrote (move it away to resume without its rows)") from None
        n = min(len(v) for v in data.values())  # equal unless a kill hit a flush between two columns
        keep = data[columns[0]][:n] <= after
        return cls(path, columns, attrs, flush_every=flush_every,
                   initial_rows={k: v[:n][keep] for k, v in data.items()}, long_names=long_names)

    def append(self, row: dict[str, float]) -> None:
        if row.keys() != set(self.columns):
            raise ValueError(f"row keys {sorted(row)}: expected exactly {sorted(self.columns)}")
        self._buffer.append([float(row[name]) for name in self.columns])
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows and hand them to the OS: from here a killed process keeps them."""
        if not self._buffer:
            return
        block = np.asarray(self._buffer, dtype=np.float64)
        n = self.rows_written
        try:
            for j, name in enumerate(self.columns):
                dataset = self._file[name]
                dataset.resize((n + len(block),))
                dataset[n:] = block[:, j].astype(dataset.dtype)
            self._file.flush()
        except (OSError, RuntimeError) as err:
            os_err = err if isinstance(err, OSError) else hdf5_os_error(err)
            if os_err is None:
                raise
            raise output_error(self.path, os_err) from None
        self.rows_written = n + len(block)
        self._buffer.clear()

    def set_attrs(self, attrs: dict) -> None:
        """Add or change attributes (e.g. how the run ended); written with the next flush."""
        set_attrs(self._file, attrs)

    def close(self) -> None:
        if self._file.id.valid:
            self.flush()
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_timeseries(path: Path, columns: dict[str, list], attrs: dict,
                     long_names: dict[str, str] | None = None) -> None:
    """Write equal-length columns (one dataset each) and attributes to an HDF5 file at once,
    described as the appending writer describes its columns."""
    with replacing(path) as tmp, new_hdf5(tmp) as f:
        for name, values in columns.items():
            f.create_dataset(name, data=np.asarray(values, dtype=column_dtype(name)))
        describe_columns(f, list(columns), long_names)
        set_attrs(f, attrs)
