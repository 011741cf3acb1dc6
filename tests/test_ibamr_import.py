"""IBAMR's structure files read as IBStandardInitializer reads them: comments, counts, repeated
entries, force functions, targets, beams and units; bad input is one line naming the file, the
line and what was expected; ``zfwarp import-ibamr`` and a scene's [structure] builder = "ibamr"."""

from __future__ import annotations

import logging
import subprocess
import sys

import numpy as np
import pytest

from zfwarp.config.errors import ConfigError
from zfwarp.config.scene import scene_from_dict
from zfwarp.kernels.laws import LAW_EXPONENTIAL, LAW_SPRING
from zfwarp.structure.builders import build_structure
from zfwarp.structure.ibamr import Units, read_ibamr, write_ibamr
from zfwarp.structure.model import load_h5

VERTEX = """4   ! four points, IBAMR's comment characters: ! # %
0.0 0.0 0.0 # the first
1.0 0.0 0.0 % the second
1.0 1.0 0.0
0.0 1.0 2.0
this line is past the count and is not read
"""
SPRING = """4 # i j stiffness rest_length [force_fcn [parameters]]
0 1 2.0 0.5
1 2 3.0 0.0 0 99.0
2 3 4.0 1.5 1 20.0
1 0 7.0 9.0
"""
TARGET = "2\n0 5.0\n3 6.0 0.0\n"
BEAM = "2\n0 1 2 8.0\n1 2 3 9.0 0.1 0.2 0.3\n"


def _files(tmp_path, **texts):
    defaults = {"vertex": VERTEX, "spring": SPRING, "target": TARGET, "beam": BEAM}
    for ext, text in {**defaults, **texts}.items():
        if text is not None:
            (tmp_path / f"s.{ext}").write_text(text)
    return tmp_path


def test_the_files_are_read_as_ibamr_reads_them(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="zfwarp"):
        m = read_ibamr(_files(tmp_path), "s")
    np.testing.assert_array_equal(m.points_cm, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 2]])
    # the fourth spring repeats points 0 and 1 in the other order: skipped, with a warning
    np.testing.assert_array_equal(m.link_ends, [[0, 1], [1, 2], [2, 3]])
    np.testing.assert_array_equal(m.link_law, [LAW_SPRING, LAW_SPRING, LAW_EXPONENTIAL])
    np.testing.assert_array_equal(m.link_kappa_dyn, [2.0, 3.0, 4.0])
    np.testing.assert_array_equal(m.link_rest_length_cm, [0.5, 0.0, 1.5])
    np.testing.assert_array_equal(m.link_eta, [0.0, 0.0, 20.0])
    np.testing.assert_array_equal(m.target_point, [0, 3])
    np.testing.assert_array_equal(m.target_position_cm, m.points_cm[[0, 3]])
    np.testing.assert_array_equal(m.beam_points, [[0, 1, 2], [1, 2, 3]])
    np.testing.assert_array_equal(m.beam_curvature_cm, [[0, 0, 0], [0.1, 0.2, 0.3]])
    warnings = [r.getMessage() for r in caplog.records]
    assert any("line 5: a second spring between points 1 and 0: skipped" in w for w in warnings)
    assert any("lines after the 4 entries" in w for w in warnings)
    # IBAMR's default spring: T = stiffness (L - R), also at rest length 0
    assert m.link_tension()[1] == pytest.approx(3.0 * 1.0)
    assert m.metadata["builder"] == "ibamr" and m.metadata["ibamr_files"] == ".vertex, .spring, .target, .beam"


def test_units_scale_positions_lengths_and_stiffnesses_and_the_offset_moves_them(tmp_path):
    m = read_ibamr(_files(tmp_path), "s", Units(length_unit_cm=0.1, force_unit_dyn=100.0, offset_cm=(1.0, 2.0, 3.0)),
                   exponential_force_function=1)
    np.testing.assert_allclose(m.points_cm[3], [1.0, 2.1, 3.2])
    np.testing.assert_allclose(m.link_rest_length_cm, [0.05, 0.0, 0.15])
    np.testing.assert_allclose(m.link_kappa_dyn, [2.0e3, 3.0e3, 4.0e2])  # dyn/cm, dyn/cm, dyn (exponential)
    np.testing.assert_allclose(m.target_stiffness_dyn_cm, [5.0e3, 6.0e3])
    np.testing.assert_allclose(m.beam_rigidity_dyn_cm, [8.0e3, 9.0e3])
    np.testing.assert_allclose(m.beam_curvature_cm[1], [0.01, 0.02, 0.03])


def test_a_declared_force_function_is_the_exponential_law(tmp_path):
    m = read_ibamr(_files(tmp_path, spring=SPRING.replace("1 20.0", "4 20.0")), "s", exponential_force_function=4)
    assert m.link_law[2] == LAW_EXPONENTIAL and m.link_eta[2] == 20.0
    with pytest.raises(ConfigError, match=r"s.spring, line 4: force function 4: expected 0 \(IBAMR's linear spring\) "
                                          r"or 1 \(zfwarp's exponential law"):
        read_ibamr(tmp_path, "s")


@pytest.mark.parametrize("ext, text, words", [
    ("vertex", "", "s.vertex, line 1: '': expected the number of entries"),
    ("vertex", "three\n", "s.vertex, line 1: 'three': expected the number of entries"),
    ("vertex", "0\n", "s.vertex, line 1: 0 entries: expected a positive number"),
    ("vertex", "4\n0 0 0\n1 0 0\n", "s.vertex, line 4: the file ends: line 1 says 4 entries, the file has 2"),
    ("vertex", "4\n0 0 0\n1 0\n1 1 0\n0 1 0\n", "s.vertex, line 3: 2 numbers: expected x y z (zfwarp's structures are 3D)"),
    ("vertex", "4\n0 0 0\n1 0 nan\n1 1 0\n0 1 0\n", "s.vertex, line 3: z nan: expected a finite number"),
    ("spring", "1\n0 4 1.0 1.0\n", "s.spring, line 2: point index 4: expected 0 .. 3 (the vertex file's 4 points)"),
    ("spring", "1\n0 1.5 1.0 1.0\n", "s.spring, line 2: '1.5': expected a point index (an integer) in column 2"),
    ("spring", "1\n0 1 -1.0 1.0\n", "s.spring, line 2: the spring constant -1.0: expected a finite number >= 0"),
    ("spring", "1\n0 1 1.0\n", "s.spring, line 2: expected the rest length in column 4"),
    ("spring", "1\n0 1 1.0 0.0 1 20.0\n", "s.spring, line 2: rest length 0: zfwarp's exponential law needs a positive"),
    ("spring", "1\n0 1 1.0 1.0 1\n", "s.spring, line 2: expected eta, the exponential law's parameter, in column 6"),
    ("target", "1\n2 1.0 0.5\n", "s.target, line 2: damping 0.5: zfwarp's targets have no damping"),
    ("beam", "1\n0 1 2 1.0 0.5\n", "s.beam, line 2: 5 columns: expected previous centre next rigidity, then"),
])
def test_bad_input_is_one_line_naming_the_file_the_line_and_what_was_expected(tmp_path, ext, text, words):
    _files(tmp_path, **{ext: text})
    with pytest.raises(ConfigError) as err:
        read_ibamr(tmp_path, "s")
    assert words in str(err.value) and "\n" not in str(err.value)


def test_files_zfwarp_cannot_hold_are_refused_and_the_vertex_file_is_required(tmp_path):
    _files(tmp_path)
    (tmp_path / "s.anchor").write_text("1\n0\n")
    with pytest.raises(ConfigError, match=r"s.anchor: IBAMR's anchor points, which zfwarp's structures do not have"):
        read_ibamr(tmp_path, "s")
    with pytest.raises(ConfigError, match=r"other.vertex: no such file"):
        read_ibamr(tmp_path, "other")


def test_written_files_read_back_as_the_same_forces(tmp_path):
    m = read_ibamr(_files(tmp_path), "s")
    write_ibamr(m, tmp_path / "out", "s")
    back = read_ibamr(tmp_path / "out", "s")
    for name in ("points_cm", "link_ends", "link_law", "link_rest_length_cm", "link_kappa_dyn", "link_eta",
                 "target_point", "target_stiffness_dyn_cm", "beam_points", "beam_rigidity_dyn_cm", "beam_curvature_cm"):
        np.testing.assert_array_equal(getattr(back, name), getattr(m, name))


def test_import_ibamr_writes_a_model_file_and_refuses_bad_input_in_one_line(tmp_path):
    _files(tmp_path)
    run = lambda *args: subprocess.run([sys.executable, "-m", "zfwarp", "import-ibamr", *args],  # noqa: E731
                                       capture_output=True, text=True, timeout=300)
    done = run(str(tmp_path / "s"), "--out", str(tmp_path / "s.h5"), "--length-unit-cm", "0.01")
    assert done.returncode == 0, done.stderr
    assert "read 4 points, 3 springs, 2 targets and 2 beams" in done.stdout
    np.testing.assert_allclose(load_h5(tmp_path / "s.h5").points_cm, read_ibamr(tmp_path, "s").points_cm * 0.01)
    again = run(str(tmp_path / "s"), "--out", str(tmp_path / "s.h5"))
    assert again.returncode == 2 and "exists (pass --overwrite" in again.stderr
    (tmp_path / "s.target").write_text("1\n7 1.0\n")
    bad = run(str(tmp_path / "s"), "--out", str(tmp_path / "t.h5"))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    # the warnings about the repeated spring and the unread line, then the error's one line
    assert bad.stderr.strip().splitlines()[-1] == (f"zfwarp import-ibamr: error: {tmp_path / 's.target'}, line 2: "
                                                   "point index 7: expected 0 .. 3 (the vertex file's 4 points)")


def test_a_scene_runs_the_files_as_they_are(tmp_path):
    """[structure] builder = "ibamr", the stem relative to the scene file's folder."""
    _files(tmp_path)
    table = {"name": "ibamr", "grid": {"cells": [4, 4, 4], "h_cm": 1.0}, "ib": {},
             "structure": {"builder": "ibamr", "ibamr": {"stem": "s", "offset_cm": [0.5, 0.5, 0.5]}}}
    scene = scene_from_dict(table)
    object.__setattr__(scene, "source", str(tmp_path / "scene.toml"))
    model, source = build_structure(scene)
    np.testing.assert_allclose(model.points_cm, read_ibamr(tmp_path, "s").points_cm + 0.5)
    assert source == f"read from {tmp_path / 's'} (.vertex, .spring, .target, .beam)"
