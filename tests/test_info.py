"""``zfwarp info`` and ``zfwarp --version``: what they name, as text and as JSON."""

from __future__ import annotations

import json
import platform

import h5py
import numpy as np
import pytest
import scipy
import tqdm
import warp as wp

from zfwarp import __version__, info
from zfwarp.cli import main as zfwarp_main
from zfwarp.cli import run
from zfwarp.config.device import NO_DRIVER_LINE

CUDA = wp.is_cuda_available()


def test_info_names_the_versions_devices_and_cache_in_lines(run_module):
    result = run_module("zfwarp", "info")
    assert result.returncode == 0 and result.stderr == ""
    lines = result.stdout.splitlines()
    assert lines[0] == f"zfwarp {__version__}" and lines[3] == f"Warp {wp.__version__}"
    assert lines[1].startswith(f"Python {platform.python_version()} ")
    assert lines[2] == f"numpy {np.__version__}, scipy {scipy.__version__}, h5py {h5py.__version__}"
    cuda = [line for line in lines if line.startswith("CUDA")]
    assert len(cuda) == 1
    if not CUDA:  # one line says so, and Warp's own warning is not there
        assert cuda[0].startswith("CUDA: none (") and NO_DRIVER_LINE.decode() not in result.stdout
        assert lines[-1] == "--device auto takes: cpu (CPU)"
    devices = lines[lines.index("devices:") + 1:][:len(wp.get_devices())]
    assert [line.split()[0] for line in devices] == [d.alias for d in wp.get_devices()]
    assert f"Warp kernel cache: {wp.config.kernel_cache_dir} (" in result.stdout
    assert f"tqdm {tqdm.__version__}" in next(line for line in lines if line.startswith("optional packages: "))


def test_info_json(capsys):
    with pytest.raises(SystemExit) as stop:
        run(info.main, "zfwarp info", ["--json"])
    assert stop.value.code == 0
    env = json.loads(capsys.readouterr().out)
    assert env["zfwarp"] == __version__ and env["python"]["version"] == platform.python_version()
    assert env["packages"] == {"numpy": np.__version__, "scipy": scipy.__version__, "h5py": h5py.__version__}
    assert env["warp"]["version"] == wp.__version__
    assert env["warp"]["cuda"]["driver"] == (None if wp.get_cuda_driver_version() is None
                                             else "%d.%d" % wp.get_cuda_driver_version())
    assert env["warp"]["kernel_cache"]["path"] == wp.config.kernel_cache_dir
    assert [d["alias"] for d in env["devices"]] == [d.alias for d in wp.get_devices()]
    for d in env["devices"]:
        if d["alias"].startswith("cuda"):
            device = wp.get_device(d["alias"])
            assert d["memory_bytes"] == device.total_memory
            assert d["compute_capability"] == f"{device.arch // 10}.{device.arch % 10}"
    assert set(env["optional"]) == {"pyvista", "xarray", "dask", "matplotlib", "imageio", "tqdm"}
    assert env["optional"]["tqdm"] == tqdm.__version__  # a dependency: always there
    assert env["default_device"]["alias"] == ("cuda:0" if CUDA else "cpu")


def test_a_package_not_installed_has_no_version():
    assert info.package_version("zfwarp-no-such-package") is None


def test_directory_size_counts_every_file_below(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "x.bin").write_bytes(b"0" * 10)
    (tmp_path / "a" / "b" / "y.bin").write_bytes(b"0" * 20)
    assert info.directory_size(str(tmp_path)) == {"path": str(tmp_path), "bytes": 30, "files": 2}
    assert info.directory_size(str(tmp_path / "missing"))["files"] == 0


def test_version_names_zfwarp_and_warp_in_one_line(capsys):
    with pytest.raises(SystemExit) as stop:
        zfwarp_main(["--version"])
    assert stop.value.code == 0
    line = capsys.readouterr().out
    assert line.count("\n") == 1
    expected = f"zfwarp {__version__}, Warp {wp.__version__}"
    if wp.get_cuda_driver_version() is None:
        assert line == expected + "\n"
    else:
        assert line.startswith(expected + ", CUDA driver ")
