"""A run that goes on elsewhere: the files its resume needs, packed into pieces of at most a given
size with a manifest of hashes, and unpacked on another machine (a cluster job's next node, a GPU
machine that keeps nothing between jobs).

    pack_run(RUN_DIR, BUNDLE_DIR, piece_bytes=16_000_000)   # manifest.json + run.tar.gz.000, .001, ...
    unpack_run(BUNDLE_DIR, RUN_DIR)                          # then: zfwarp simulate --out RUN_DIR --resume

What travels: the newest trustworthy checkpoint and every other file of the run directory that a
resume reopens or a report reads (the time series, the snapshots, the structure model, the inlet
coefficients, the summary), compressed losslessly (gzip). The manifest names every piece with its
size and SHA-256 and every file with its size and SHA-256; unpacking refuses a missing, extra-sized
or changed piece, or pieces of another bundle, with one line naming the piece, and writes nothing.
"""

from __future__ import annotations

import hashlib
import io
import json
import tarfile
from pathlib import Path

from zfwarp import __version__
from zfwarp.config.errors import ConfigError
from zfwarp.output import make_directory, replacing, write_json
from zfwarp.output.checkpoint import newest_checkpoint

MANIFEST = "manifest.json"
FORMAT = "zfwarp-run-bundle"
FORMAT_VERSION = 1
# what a resume reopens or a report reads, beside the newest checkpoint
RUN_FILES = ("timeseries.h5", "structure.h5", "fields.h5", "model.h5", "inlet_waveform_coefficients.txt",
             "summary.json")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pack_run(run_dir: str | Path, bundle_dir: str | Path, piece_bytes: int = 16_000_000) -> dict:
    """Pack ``run_dir`` into ``bundle_dir`` (absent or empty); returns the manifest."""
    run_dir, bundle_dir = Path(run_dir), Path(bundle_dir)
    if piece_bytes < 1024:
        raise ConfigError(f"piece size {piece_bytes} bytes: expected at least 1024")
    if bundle_dir.exists() and any(bundle_dir.iterdir()):
        raise ConfigError(f"{bundle_dir}: already holds files; expected an empty or new directory")
    newest = newest_checkpoint(run_dir)
    if newest is None:
        raise ConfigError(f"{run_dir}: no trustworthy checkpoint_*.h5 to pack (is it a run directory of zfwarp "
                          "simulate?)")
    checkpoint = newest.path
    files = [checkpoint] + [run_dir / name for name in RUN_FILES if (run_dir / name).is_file()]
    archive, listed = io.BytesIO(), []
    with tarfile.open(fileobj=archive, mode="w:gz", compresslevel=6) as tar:
        for path in files:
            data = path.read_bytes()
            listed.append({"name": path.name, "bytes": len(data), "sha256": _sha256(data)})
            info = tarfile.TarInfo(path.name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    data = archive.getvalue()
    make_directory(bundle_dir, str(bundle_dir))
    pieces = []
    for n, start in enumerate(range(0, len(data), piece_bytes)):
        chunk = data[start:start + piece_bytes]
        name = f"run.tar.gz.{n:03d}"
        with replacing(bundle_dir / name) as tmp:
            tmp.write_bytes(chunk)
        pieces.append({"name": name, "bytes": len(chunk), "sha256": _sha256(chunk)})
    manifest = {"format": FORMAT, "format_version": FORMAT_VERSION, "zfwarp": __version__,
                "checkpoint": checkpoint.name, "archive_sha256": _sha256(data), "files": listed, "pieces": pieces}
    write_json(bundle_dir / MANIFEST, manifest)
    return manifest


def read_manifest(bundle_dir: Path) -> dict:
    path = bundle_dir / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot be read ({err.__class__.__name__}); expected the manifest a "
                          "zfwarp bundle pack wrote") from None
    if manifest.get("format") != FORMAT or manifest.get("format_version") != FORMAT_VERSION:
        raise ConfigError(f"{path}: not a zfwarp run bundle of format {FORMAT_VERSION}")
    names = [entry["name"] for entry in manifest["files"] + manifest["pieces"]]
    if any("/" in name or name.startswith(".") for name in names):
        raise ConfigError(f"{path}: names a file outside its directory; expected plain file names")
    return manifest


def unpack_run(bundle_dir: str | Path, run_dir: str | Path, overwrite: bool = False) -> dict:
    """Check every piece against the manifest, then write the run's files into ``run_dir``."""
    bundle_dir, run_dir = Path(bundle_dir), Path(run_dir)
    manifest = read_manifest(bundle_dir)
    chunks = []
    for piece in manifest["pieces"]:
        path = bundle_dir / piece["name"]
        if not path.is_file():
            raise ConfigError(f"{path}: missing; the bundle has {len(manifest['pieces'])} pieces, all needed")
        chunk = path.read_bytes()
        if len(chunk) != piece["bytes"] or _sha256(chunk) != piece["sha256"]:
            raise ConfigError(f"{path}: {len(chunk)} bytes that do not match the manifest's {piece['bytes']} and "
                              "hash (a cut-short copy, or a piece of another bundle)")
        chunks.append(chunk)
    data = b"".join(chunks)
    if _sha256(data) != manifest["archive_sha256"]:
        raise ConfigError(f"{bundle_dir}: the pieces do not join into the archive the manifest names")
    existing = [f["name"] for f in manifest["files"] if (run_dir / f["name"]).exists()]
    if existing and not overwrite:
        raise ConfigError(f"{run_dir}: already holds {', '.join(existing)} (pass --overwrite to replace them)")
    make_directory(run_dir, str(run_dir))
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        members = {m.name: m for m in tar.getmembers()}
        for entry in manifest["files"]:
            content = tar.extractfile(members[entry["name"]]).read()
            if _sha256(content) != entry["sha256"]:
                raise ConfigError(f"{bundle_dir}: {entry['name']} does not match its hash in the manifest")
            with replacing(run_dir / entry["name"]) as tmp:
                tmp.write_bytes(content)
    return manifest
