"""``zfwarp info``: the versions, the devices Warp sees, its kernel cache and the optional packages.

    zfwarp info [--json]

Names zfwarp, Python, numpy, scipy, h5py and Warp with their versions, the CUDA driver and the
toolkit Warp was built with (or, in one line, that there is no CUDA here), each device with its
memory (and compute capability for CUDA), Warp's kernel cache with its size, which optional
packages are installed, and the device ``--device auto`` takes. ``--json``: the same as one JSON
object on stdout.
"""

from __future__ import annotations

import json
import os
import platform
from importlib import metadata

from zfwarp import __version__
from zfwarp.cli import command_parser, run

LIBRARIES = ("numpy", "scipy", "h5py")
OPTIONAL = ("pyvista", "xarray", "dask", "matplotlib", "imageio", "tqdm")


def package_version(name: str) -> str | None:
    """The installed version of the distribution ``name``, None where it is not installed (read
    from its metadata: nothing is imported)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def directory_size(path: str | None) -> dict:
    """``path``, the bytes and the number of the files under it (0 where it does not exist)."""
    size = count = 0
    for folder, _, names in os.walk(path) if path else ():
        for name in names:
            try:
                size += os.lstat(os.path.join(folder, name)).st_size
            except OSError:  # removed while walked (another process cleaning the cache)
                continue
            count += 1
    return {"path": path, "bytes": size, "files": count}


def version_line() -> str:
    """One line: zfwarp's version, Warp's and, where a CUDA driver is installed, its CUDA version."""
    import warp as wp

    from zfwarp.config.device import cuda_versions

    cuda = cuda_versions()
    line = f"zfwarp {__version__}, Warp {wp.__version__}"
    return line + (f", CUDA driver {cuda['driver']}, toolkit {cuda['toolkit']}" if cuda["driver"] else "")


def environment() -> dict:
    """Everything ``zfwarp info`` reports, as plain values."""
    import warp as wp

    from zfwarp.config.device import cuda_versions, device_description, devices, resolve_device

    auto = resolve_device("auto")
    return {"zfwarp": __version__,
            "python": {"version": platform.python_version(), "implementation": platform.python_implementation(),
                       "platform": platform.platform()},
            "packages": {name: package_version(name) for name in LIBRARIES},
            "warp": {"version": wp.__version__, "cuda": cuda_versions(),
                     "kernel_cache": directory_size(wp.config.kernel_cache_dir)},
            "devices": devices(),
            "optional": {name: package_version(name) for name in OPTIONAL},
            "default_device": {"alias": auto, "name": device_description(auto)}}


def _gib(n: int | None) -> str:
    return "memory unknown" if n is None else f"{n / 2**30:.1f} GiB"


def _cuda_line(cuda: dict, n_cuda: int) -> str:
    if cuda["toolkit"] is None:
        return "CUDA: none (this Warp was built without CUDA; it runs on the CPU only)"
    if cuda["driver"] is None:
        return f"CUDA: none (no NVIDIA CUDA driver found; Warp runs on the CPU only; toolkit {cuda['toolkit']})"
    return (f"CUDA: driver {cuda['driver']}, toolkit {cuda['toolkit']} (Warp's build), "
            f"{n_cuda} device{'s' if n_cuda != 1 else ''}")


def text(env: dict) -> str:
    """``environment()`` as the lines ``zfwarp info`` prints."""
    py, warp, cache = env["python"], env["warp"], env["warp"]["kernel_cache"]
    found = [d for d in env["devices"] if "compute_capability" in d]
    lines = [f"zfwarp {env['zfwarp']}",
             f"Python {py['version']} ({py['implementation']}, {py['platform']})",
             ", ".join(f"{name} {version or 'not installed'}" for name, version in env["packages"].items()),
             f"Warp {warp['version']}",
             _cuda_line(warp["cuda"], len(found)),
             "devices:"]
    for d in env["devices"]:
        more = (f", compute capability {d['compute_capability']}, {d['multiprocessors']} multiprocessors"
                if "compute_capability" in d else "")
        lines.append(f"  {d['alias']:<8} {d['name']}, {_gib(d['memory_bytes'])}{more}")
    lines.append(f"Warp kernel cache: {cache['path']} ({cache['bytes'] / 1e6:.1f} MB in {cache['files']} files)")
    lines.append("optional packages: " + ", ".join(f"{name} {version}" if version else f"{name} (not installed)"
                                                   for name, version in env["optional"].items()))
    lines.append(f"--device auto takes: {env['default_device']['alias']} ({env['default_device']['name']})")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = command_parser("zfwarp info", __doc__, "zfwarp info --json")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")
    args = parser.parse_args(argv)
    env = environment()
    print(json.dumps(env, indent=1) if args.json else text(env))
    return 0


if __name__ == "__main__":
    run(main, "zfwarp info")
