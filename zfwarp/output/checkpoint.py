"""Checkpoints: a run's full state in one HDF5 file, written so that a crash never costs more than
the steps since the last one (docs/checkpoints.md).

A checkpoint ``DIR/checkpoint_{step:09d}.h5`` holds the group ``arrays`` (one uncompressed dataset
per array, dtype and shape as given, so a resume is bitwise) and the group ``scalars`` (attributes),
with the root attributes ``format``, ``format_version``, ``zfwarp_version``, ``scene_hash``, ``step``
and ``sha256``: a checksum of everything else, checked on reading, so a truncated or damaged file is
never resumed from.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp import __version__
from zfwarp.config.errors import ConfigError
from zfwarp.output import error_reason, new_hdf5, output_error, replacing

FORMAT = "zfwarp-checkpoint"
FORMAT_VERSION = 1
_NAME = re.compile(r"checkpoint_(\d{9,})\.h5")
# what a damaged HDF5 file makes h5py raise, besides a checksum mismatch
_UNREADABLE = (OSError, KeyError, ValueError, TypeError, RuntimeError)


@dataclass(frozen=True)
class Checkpoint:
    path: Path
    step: int
    arrays: dict[str, np.ndarray]
    scalars: dict[str, float | int | str | bool]
    scene_hash: str
    zfwarp_version: str


class DamagedCheckpoint(Exception):
    """A checkpoint file that cannot be trusted: unreadable, incomplete or failing its checksum."""


def checkpoint_path(directory: Path, step: int) -> Path:
    return Path(directory) / f"checkpoint_{step:09d}.h5"


def list_checkpoints(directory: Path) -> list[tuple[int, Path]]:
    """(step, path) of every checkpoint file in ``directory``, oldest first; temporary files excluded."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := _NAME.fullmatch(p.name))]
    return sorted(found)


def _checksum(step: int, scene_hash: str, version: str, arrays: dict, scalars: dict) -> str:
    """SHA-256 over the step, hash, version, each array's name, dtype, shape and bytes, and the scalars."""
    digest = hashlib.sha256(json.dumps([FORMAT_VERSION, step, scene_hash, version]).encode())
    for name in sorted(arrays):
        a = arrays[name]
        digest.update(json.dumps([name, a.dtype.str, list(a.shape)]).encode())
        digest.update(np.ascontiguousarray(a).data)  # the bytes, without a copy when already contiguous
    typed = [[k, type(v).__name__, v] for k, v in sorted(scalars.items())]
    digest.update(json.dumps(typed).encode())
    return digest.hexdigest()


def _check_contents(arrays: dict, scalars: dict) -> tuple[dict, dict]:
    """The arrays as numpy arrays and the scalars as plain Python values; anything else is a bug."""
    plain_arrays = {}
    for name, value in arrays.items():
        a = np.asarray(value)
        if not name or "/" in name or a.dtype.kind not in "biufc":
            raise TypeError(f"checkpoint array {name!r} ({a.dtype}): expected a numeric array and a name without '/'")
        plain_arrays[name] = a
    plain_scalars = {}
    for key, value in scalars.items():
        value = value.item() if isinstance(value, np.generic) else value
        if not isinstance(value, (bool, int, float, str)):
            raise TypeError(f"checkpoint scalar {key!r} = {value!r}: expected a number, a string or a bool")
        plain_scalars[key] = value
    return plain_arrays, plain_scalars


def write_checkpoint(directory: Path, step: int, arrays: dict[str, np.ndarray],
                     scalars: dict[str, float | int | str | bool], *, scene_hash: str, keep: int = 3) -> Path:
    """Write the checkpoint of ``step``; then remove all but the newest ``keep`` (>= 1) checkpoints up
    to this step, and any of a later step (left by a history that a resume from an earlier one
    replaced, e.g. a damaged newest checkpoint).

    The file appears under its name only once it is complete and on the disk; a failed write (disk
    full, no permission) raises OutputError and leaves the earlier checkpoints as they were.
    """
    if keep < 1:
        raise ValueError(f"keep = {keep}: expected at least 1")
    arrays, scalars = _check_contents(arrays, scalars)
    path = checkpoint_path(directory, step)
    with replacing(path) as tmp, new_hdf5(tmp, libver="latest") as f:  # latest: checksummed metadata
        f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "zfwarp_version": __version__,
                        "scene_hash": scene_hash, "step": step,
                        "sha256": _checksum(step, scene_hash, __version__, arrays, scalars)})
        group = f.create_group("arrays")
        for name, a in arrays.items():
            group.create_dataset(name, data=a)
        f.create_group("scalars").attrs.update(scalars)
    # later steps than this one are from a history that a resume from an earlier checkpoint abandoned
    found = list_checkpoints(directory)
    kept = [p for s, p in found if s <= step][-keep:]
    for old in (p for _, p in found if p not in kept):
        try:
            old.unlink()
        except OSError as err:
            raise output_error(old, err) from None
    return path


def read_checkpoint(path: Path) -> Checkpoint:
    """Read and verify one checkpoint; DamagedCheckpoint (with the reason) if it cannot be trusted."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: np.asarray(v).item() for k, v in f.attrs.items()}  # numpy scalars -> Python
            if attrs.get("format") != FORMAT:
                raise DamagedCheckpoint("not a zfwarp checkpoint")
            arrays = {name: f["arrays"][name][()] for name in f["arrays"]}
            scalars = {k: np.asarray(v).item() for k, v in f["scalars"].attrs.items()}
    except _UNREADABLE as err:
        raise DamagedCheckpoint(f"unreadable ({error_reason(err)})") from None
    step, scene_hash, version = attrs.get("step"), attrs.get("scene_hash"), attrs.get("zfwarp_version")
    expected = _checksum(step, scene_hash, version, arrays, scalars)
    if attrs.get("sha256") != expected:
        raise DamagedCheckpoint("checksum mismatch (the file was changed or cut short)")
    return Checkpoint(path, step, arrays, scalars, scene_hash, version)


def newest_checkpoint(directory: Path) -> Checkpoint | None:
    """The newest trustworthy checkpoint in ``directory`` (None if none): a damaged one, or one whose
    step is not its name's, is skipped with a one-line warning on stderr and the one before tried."""
    for step, path in reversed(list_checkpoints(directory)):
        try:
            checkpoint = read_checkpoint(path)
            if checkpoint.step != step:
                raise DamagedCheckpoint(f"holds step {checkpoint.step}, not the step {step} of its name")
        except DamagedCheckpoint as err:
            print(f"zfwarp: warning: {path}: {err}; skipped, trying the one before", file=sys.stderr)
            continue
        return checkpoint
    return None


def load_latest_checkpoint(directory: Path, scene_hash: str, *, require: bool = False) -> Checkpoint | None:
    """The newest trustworthy checkpoint in ``directory``, for a resume of the scene ``scene_hash``.

    A damaged one is skipped with a one-line warning on stderr and the one before it is tried. The
    newest trustworthy one must be of this scene (else ConfigError naming both hashes). No usable
    checkpoint: None, or with ``require`` a ConfigError saying what was found.
    """
    checkpoint = newest_checkpoint(directory)
    if checkpoint is not None:
        path = checkpoint.path
        if checkpoint.scene_hash != scene_hash:
            raise ConfigError(f"{path}: a checkpoint of another scene (scene hash {checkpoint.scene_hash}, this "
                              f"scene's is {scene_hash}): resume with the scene that wrote it, or use a new --out")
        if checkpoint.zfwarp_version != __version__:
            print(f"zfwarp: warning: {path}: written by zfwarp {checkpoint.zfwarp_version}, this is {__version__}; "
                  "the resumed run may differ from an uninterrupted one", file=sys.stderr)
        return checkpoint
    if require:
        found = list_checkpoints(directory)
        what = f"none of its {len(found)} checkpoint files is readable" if found else "no checkpoint_*.h5 files"
        raise ConfigError(f"--resume {directory}: {what}; expected the directory of a run of this scene (it writes "
                          "checkpoints every [output] checkpoint_every_steps)")
    return None

