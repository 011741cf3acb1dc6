"""IBAMR's structure files: a structure written and read back keeps its points, links (ends, rest
lengths, laws, stiffnesses) and targets; the default valve's files hold its counts and tensions."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from zfwarp.config.errors import ConfigError
from zfwarp.config.scene import load_scene
from zfwarp.output.ibamr import read_ibamr, write_ibamr
from zfwarp.structure.body import LagrangianBody
from zfwarp.structure.model import LAW_EXPONENTIAL, LAW_LINEAR, LAW_SPRING
from zfwarp.timestepping import scene_structure


def _tension(body, x):
    """The link laws of kernels/laws.py in numpy: tension (dyn) of every link at positions x."""
    length = np.linalg.norm(x[body.link_ends[:, 1]] - x[body.link_ends[:, 0]], axis=1)
    strain = length / body.link_rest_length_cm - 1.0
    exponential = body.link_kappa_dyn * np.expm1(body.link_eta * np.maximum(strain, 0.0))
    return np.select([body.link_law == LAW_LINEAR, body.link_law == LAW_SPRING],
                     [body.link_kappa_dyn * strain, body.link_kappa_dyn * (length - body.link_rest_length_cm)],
                     exponential)


def _ring(n=12):
    theta = 2 * np.pi * np.arange(n) / n
    x = np.stack([0.01 * np.cos(theta), 0.01 * np.sin(theta), np.zeros(n)], 1)
    ends = np.stack([np.arange(n), np.roll(np.arange(n), -1)], 1)
    rest = 0.9 * np.linalg.norm(x[ends[:, 1]] - x[ends[:, 0]], axis=1)
    law = np.where(np.arange(n) % 2 == 0, LAW_LINEAR, LAW_EXPONENTIAL)
    return LagrangianBody(x, ends, law, rest, np.linspace(1.0, 2.0, n), np.where(law == LAW_LINEAR, 0.0, 40.0),
                          np.array([0, 5]), np.array([3.0, 4.5]), x[[0, 5]])


def test_a_structure_round_trips_through_ibamrs_files(tmp_path):
    body = _ring()
    paths = write_ibamr(body, tmp_path, "ring")
    assert paths["vertex"].read_text().splitlines()[0].split()[0] == "12"
    back = read_ibamr(tmp_path, "ring")
    np.testing.assert_array_equal(back.points_cm, body.points_cm)
    np.testing.assert_array_equal(back.link_ends, body.link_ends)
    # a linear link is IBAMR's default spring, read back as zfwarp's spring law with kappa / R
    linear = body.link_law == LAW_LINEAR
    np.testing.assert_array_equal(back.link_law, np.where(linear, LAW_SPRING, body.link_law))
    np.testing.assert_array_equal(back.link_rest_length_cm, body.link_rest_length_cm)
    np.testing.assert_allclose(back.link_kappa_dyn, np.where(linear, body.link_kappa_dyn / body.link_rest_length_cm,
                                                             body.link_kappa_dyn), rtol=1e-15)
    np.testing.assert_array_equal(back.link_eta, body.link_eta)
    np.testing.assert_array_equal(back.target_point, body.target_point)
    np.testing.assert_array_equal(back.target_stiffness_dyn_cm, body.target_stiffness_dyn_cm)
    stretched = body.points_cm * 1.3
    np.testing.assert_allclose(_tension(back, stretched), _tension(body, stretched), rtol=1e-14)
    # IBAMR's linear spring: stiffness (dyn/cm) x (L - R) is the same tension
    line = paths["spring"].read_text().splitlines()[1].split()
    length = np.linalg.norm(stretched[1] - stretched[0])
    assert float(line[2]) * (length - float(line[3])) == pytest.approx(_tension(body, stretched)[0], rel=1e-14)


def test_bad_files_and_a_target_ibamr_cannot_hold_are_refused(tmp_path):
    body = _ring()
    moved = LagrangianBody(**{**body.__dict__, "target_position_cm": body.target_position_cm + 1e-3})
    with pytest.raises(ConfigError, match="IBAMR tethers targets"):
        write_ibamr(moved, tmp_path, "moved")
    write_ibamr(body, tmp_path, "ring")
    vertex = tmp_path / "ring.vertex"
    vertex.write_text("\n".join(vertex.read_text().splitlines()[:-1]) + "\n")
    with pytest.raises(ConfigError, match="line 1 says 12 entries, the file has 11"):
        read_ibamr(tmp_path, "ring")


def test_the_default_valve_exports_its_counts_and_tensions(tmp_path):
    done = subprocess.run([sys.executable, "-m", "zfwarp", "export-ibamr", "zebrafish_small", "--out",
                           str(tmp_path), "--name", "valve"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    model, _ = scene_structure(load_scene("zebrafish_small"))
    back = read_ibamr(tmp_path, "valve")
    assert (len(back.points_cm), len(back.link_ends), len(back.target_point)) == \
           (model.n_points, model.n_links, model.n_targets)
    x = model.points_cm + 1e-4 * np.sin(np.arange(model.n_points * 3).reshape(-1, 3))
    np.testing.assert_allclose(_tension(back, x), model.link_tension(x), rtol=1e-12, atol=1e-18)
