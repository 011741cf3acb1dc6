"""Writing results: output directories that never clobber a previous run, JSON, HDF5 time series.

Every file is written through :func:`replacing`: into a temporary file beside it, flushed to disk,
then renamed over the old one, so a reader (or a resumed run) sees the old file or the new one,
never half of one; a failed write (disk full, no permission) is an OutputError naming the file.
Appended time series: ``output.timeseries``; checkpoints: ``output.checkpoint``.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import time
from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError, OutputError

_HINTS = {errno.ENOSPC: "the disk is full: free space, then run again",
          errno.EDQUOT: "the disk quota is used up: free space, then run again",
          errno.EACCES: "no permission: choose a writable directory",
          errno.EROFS: "a read-only file system: choose a writable directory"}


def error_reason(err: Exception) -> str:
    """One line for an error: an OSError's system words for its errno (h5py's own messages span
    lines and repeat the file name), else the first line of its message."""
    if isinstance(err, OSError) and err.errno:
        return os.strerror(err.errno)
    return (str(err).strip().splitlines() or [type(err).__name__])[0]


def output_error(path: Path, err: OSError) -> OutputError:
    """The one-line error for a failed write of ``path``: the reason and what to do about it."""
    hint = _HINTS.get(err.errno)
    return OutputError(f"{path}: cannot write ({error_reason(err)})" + (f"; {hint}" if hint else ""))


def hdf5_os_error(err: RuntimeError) -> OSError | None:
    """The OSError behind an HDF5 RuntimeError (a full disk often shows only when h5py closes the
    file, as "... errno = 28 ..."), or None for a RuntimeError of another kind."""
    found = re.search(r"errno = (\d+)", str(err))
    return None if found is None else OSError(int(found.group(1)), os.strerror(int(found.group(1))))


@contextlib.contextmanager
def new_hdf5(path: Path, **options):
    """``h5py.File(path, "w", **options)``, with HDF5's write failures raised as OSError."""
    import h5py

    try:
        with h5py.File(path, "w", **options) as f:
            yield f
    except RuntimeError as err:
        os_err = hdf5_os_error(err)
        if os_err is None:
            raise
        raise os_err from None


def fsync_path(path: Path) -> None:
    """Flush a closed file (or a directory's entries, after a rename) from the OS cache to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def replacing(path: Path):
    """Yield a temporary path beside ``path`` to write; when the block ends it is flushed to disk and
    renamed over ``path``. On any failure the temporary file is removed and ``path`` is untouched;
    an OSError becomes an OutputError naming ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        fsync_path(tmp)
        os.replace(tmp, path)
        fsync_path(path.parent)
    except OSError as err:
        raise output_error(path, err) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def make_directory(path: Path, label: str) -> None:
    """``mkdir -p path``; a one-line ConfigError starting with ``label`` (e.g. "--out DIR") if it
    cannot be made."""
    blocker = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise ConfigError(f"{label}: {blocker} is a file, expected a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{label}: cannot create the directory ({error_reason(err)})") from None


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
    make_directory(path, f"--out {path}")
    if not os.access(path, os.W_OK):
        raise ConfigError(f"--out {path}: the directory is not writable")
    return path


def prepare_output_file(path: Path | None, option: str, overwrite: bool) -> None:
    """Check, before any work, that a command can write the file ``path`` named by ``option``
    (e.g. ``--json``): absent unless ``overwrite``, in a directory that exists (or can be made)
    and is writable."""
    if path is None:
        return
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a directory, expected a file name")
    if path.exists() and not overwrite:
        raise ConfigError(f"{option} {path}: the file exists (pass --overwrite to replace it)")
    make_directory(path.parent, f"{option} {path}")
    if not os.access(path.parent, os.W_OK):
        raise ConfigError(f"{option} {path}: the directory {path.parent} is not writable")


def write_json(path: Path, data: dict) -> None:
    """Write JSON through a temporary file and a rename, so a reader never sees half a file."""
    text = json.dumps(data, indent=1, default=_plain)
    with replacing(path) as tmp:
        tmp.write_text(text)


def write_state(path: Path, arrays: dict[str, np.ndarray], attrs: dict) -> None:
    """Write a solver state (named arrays and scalar attributes) to HDF5 through a rename."""
    with replacing(path) as tmp, new_hdf5(tmp) as f:
        for name, value in arrays.items():
            f.create_dataset(name, data=value, compression="gzip", compression_opts=1)
        set_attrs(f, attrs)


def set_attrs(h5, attrs: dict) -> None:
    """HDF5 attributes; a dict (a scene's configuration) is stored as its JSON text."""
    for key, value in attrs.items():
        h5.attrs[key] = json.dumps(value) if isinstance(value, dict) else value


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value)}")
