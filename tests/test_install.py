"""zfwarp as a user installs it: a non-editable install of this checkout into a folder of its own,
run from an empty folder elsewhere (the shipped scenes and waveforms must come with the package)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                           "--target", str(target), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return target


def _zfwarp(installed, cwd, *args):
    env = {**os.environ, "PYTHONPATH": str(installed)}
    return subprocess.run([str(installed / "bin" / "zfwarp"), *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


def test_the_installed_command_names_its_version(installed, tmp_path):
    from zfwarp import __version__

    done = _zfwarp(installed, tmp_path, "--version")
    assert done.returncode == 0 and done.stdout.startswith(f"zfwarp {__version__}, Warp ")
    assert _zfwarp(installed, tmp_path, "no-such-command").returncode == 2


def test_the_installed_package_runs_a_shipped_scene_by_name_from_an_empty_folder(installed, tmp_path):
    done = _zfwarp(installed, tmp_path, "simulate", "--scene", "zebrafish_small", "--steps", "40", "--device", "cpu",
                   "--out", "run", "--no-pictures")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["steps"] == 40 and summary["scene"] == "zebrafish_small"
    assert summary["scene_file"] == "zebrafish_small" and summary["format_version"] == 2
    assert str(installed / "zfwarp" / "configs" / "zebrafish_small.toml") in done.stdout  # the package's own copy
    assert "ventricular_pressure_calibrated.csv" in done.stdout  # the shipped waveform, found beside it


def test_every_summary_key_is_documented(installed, tmp_path):
    """A duct run and a short valve run: each key of summary.json is named in docs/outputs.md."""
    import re

    documented = set(re.findall(r"`([a-z_0-9]+)`", (ROOT / "docs" / "outputs.md").read_text()))
    for scene, steps in (("duct", "20"), ("zebrafish_small", "20")):
        done = _zfwarp(installed, tmp_path, "simulate", "--scene", scene, "--steps", steps, "--device", "cpu",
                       "--out", scene, "--no-pictures")
        assert done.returncode == 0, done.stderr[-2000:]
        summary = json.loads((tmp_path / scene / "summary.json").read_text())
        assert set(summary) - documented == set(), scene
