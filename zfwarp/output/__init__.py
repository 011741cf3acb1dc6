"""Writing results: output directories that never clobber a previous run, JSON, HDF5 time series."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError


def prepare_output_dir(path: str | Path | None, default_stem: str, overwrite: bool) -> Path:
    """The directory a run writes into.

    Without ``path``: a new ``runs/<stem>-<date>-<time>`` that never collides with an earlier run.
    With ``path``: it must be absent or empty, unless ``overwrite`` is given.
    """
    if path is None:
        base = Path("runs") / f"{default_stem}-{time.strftime('%Y%m%d-%H%M%S')}"
        candidate, n = base, 1
        while candidate.exists():
            candidate, n = Path(f"{base}-{n}"), n + 1
        path = candidate
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise ConfigError(f"--out {path}: already holds results (pass --overwrite to replace them)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {path}: cannot create the directory ({err.strerror})") from None
    if not os.access(path, os.W_OK):
        raise ConfigError(f"--out {path}: the directory is not writable")
    return path


def write_json(path: Path, data: dict) -> None:
    """Write JSON through a temporary file and a rename, so a reader never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_plain))
    os.replace(tmp, path)


def write_timeseries(path: Path, columns: dict[str, list], attrs: dict) -> None:
    """Write equal-length columns (one dataset each) and attributes to an HDF5 file."""
    import h5py

    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for name, values in columns.items():
            f.create_dataset(name, data=np.asarray(values, dtype=np.float64))
        for key, value in attrs.items():
            f.attrs[key] = value if not isinstance(value, dict) else json.dumps(value)
    os.replace(tmp, path)


def write_state(path: Path, arrays: dict[str, np.ndarray], attrs: dict) -> None:
    """Write a solver state (named arrays and scalar attributes) to HDF5 through a rename."""
    import h5py

    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for name, value in arrays.items():
            f.create_dataset(name, data=value, compression="gzip", compression_opts=1)
        for key, value in attrs.items():
            f.attrs[key] = value
    os.replace(tmp, path)


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value)}")
