"""Bad input to every command but simulate, and to simulate's input readers: one line naming what is
wrong and what was expected, a non-zero exit code, never a traceback, nothing half written."""

import errno
import os
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from zfwarp import build_valve, verify
from zfwarp.boundary.waveform import load_waveform
from zfwarp.cli import run
from zfwarp.config.errors import ConfigError
from zfwarp.structure.body import load_body
from zfwarp.structure.model import StructureModel, save_h5

VALVE = 'name = "small"\n[valve]\nn_circumferential = 24\n'


def one_line(result, code, *words):
    """The subprocess failed with ``code`` and one error line on stderr holding ``words`` (besides
    Warp's notice on machines without CUDA)."""
    assert result.returncode == code, result.stdout + result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("Warp CUDA warning")]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def run_in_process(capsys, main, prog, *argv):
    """A command run the way ``python -m`` runs it, in this process (so that tests can patch it):
    (exit code, the lines on stderr)."""
    with pytest.raises(SystemExit) as stop:
        run(main, prog, list(argv))
    return stop.value.code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("text, words", [
    (VALVE + "bogus = 1\n", ["[valve]", "unknown key 'bogus'"]),
    (VALVE.replace("24", '"many"'), ["n_circumferential", "expected an integer"]),
    ("name = [", ["not valid TOML"]),
    ('name = "v"\n', ["missing block [valve]"]),
])
def test_build_valve_bad_scene(tmp_path, run_module, text, words):
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    one_line(run_module("zfwarp.build_valve", "--config", str(scene), "--out", str(tmp_path / "out")), 2,
             str(scene), *words)
    assert not (tmp_path / "out").exists()


def test_build_valve_scene_that_is_not_a_file(tmp_path, run_module):
    one_line(run_module("zfwarp.build_valve", "--config", str(tmp_path)), 2, "is a directory")
    one_line(run_module("zfwarp.build_valve", "--config", str(tmp_path / "none.toml")), 2, "no such scene file")


def test_build_valve_unwritable_out_fails_before_the_build(tmp_path, run_module):
    scene = tmp_path / "scene.toml"
    scene.write_text(VALVE)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    one_line(run_module("zfwarp.build_valve", "--config", str(scene), "--out", str(blocker / "out")), 2,
             f"--out {blocker / 'out'}: {blocker} is a file, expected a directory")
    one_line(run_module("zfwarp.build_valve", "--config", str(scene), "--out", str(blocker)), 2,
             "exists and is not a directory")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any directory")
def test_build_valve_read_only_parent(tmp_path, run_module):
    scene = tmp_path / "scene.toml"
    scene.write_text(VALVE)
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    one_line(run_module("zfwarp.build_valve", "--config", str(scene), "--out", str(locked / "out")), 2,
             "Permission denied")


def test_build_valve_full_disk(tmp_path, capsys, monkeypatch):
    """Before writing (too little space: VTK would abort the process) and while writing (the HDF5
    model): exit 4, one line, and neither the output nor its staging directory left behind."""
    scene = tmp_path / "scene.toml"
    scene.write_text(VALVE)
    out = tmp_path / "out"
    args = ("--config", str(scene), "--out", str(out), "--no-pictures")
    monkeypatch.setattr(build_valve.shutil, "disk_usage", lambda path: SimpleNamespace(free=1000))
    code, lines = run_in_process(capsys, build_valve.main, "zfwarp build-valve", *args)
    assert code == 4 and len(lines) == 1 and "MB needed, 0.0 MB free" in lines[0] and "disk is full" in lines[0]
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]
    monkeypatch.undo()

    def full(model, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr("zfwarp.structure.model.save_h5", full)
    code, lines = run_in_process(capsys, build_valve.main, "zfwarp build-valve", *args)
    assert code == 4 and lines == [f"zfwarp build-valve: error: {out / 'model.h5'}: cannot write (No space left "
                                   "on device); the disk is full: free space, then run again"]
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]


@pytest.mark.parametrize("args, words", [
    (["--cells", "8,8"], ["--cells 8,8", "three integers"]),
    (["--repeat", "-2"], ["--repeat -2", "expected"]),
    (["--points", "600k"], ["--points 600k", "counts >= 1000"]),
    (["--device", "tpu"], ["--device tpu", "'cpu'"]),
])
def test_bench_bad_arguments(run_module, args, words):
    one_line(run_module("zfwarp.bench", *args), 2, *words)


@pytest.mark.parametrize("command", ["zfwarp.bench", "zfwarp.verify"])
def test_unwritable_json_is_refused_before_any_work(tmp_path, run_module, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    one_line(run_module(command, "--json", str(blocker / "r.json")), 2,
             f"--json {blocker / 'r.json'}: {blocker} is a file")
    one_line(run_module(command, "--json", str(tmp_path)), 2, "is a directory, expected a file name")
    one_line(run_module(command, "--json", str(blocker)), 2, "the file exists (pass --overwrite")


def test_verify_full_disk_keeps_the_old_json(tmp_path, capsys, monkeypatch):
    from zfwarp.verification import registry
    from zfwarp.verification.rows import Row

    row = Row("fake", "cpu", "float64", "1", 0.0, 1.0, None, True)
    monkeypatch.setattr(registry, "problems", lambda: {"fake": lambda device, precision, quick: [row]})
    path = tmp_path / "verify.json"
    path.write_text("{}")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    code, lines = run_in_process(capsys, verify.main, "zfwarp verify", "--precision", "float64", "--json", str(path),
                                 "--overwrite")
    assert code == 4 and lines[-1] == f"zfwarp verify: error: {path}: cannot write (No space left on device); " \
                                      "the disk is full: free space, then run again"
    assert path.read_text() == "{}" and sorted(os.listdir(tmp_path)) == ["verify.json"]


def test_an_unforeseen_file_error_is_still_one_line(capsys):
    def main(argv):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), "/some/file")

    assert run_in_process(capsys, main, "zfwarp.x") == (1, ["zfwarp.x: error: /some/file: Permission denied"])


# -- simulate's inputs: the waveform file and the structure model ------------------------------------
@pytest.mark.parametrize("text, words", [
    ("", [":1:", "0 sample(s): expected at least 2"]),
    ("t_s,p_mmhg\n", ["0 sample(s): expected at least 2"]),
    ("0.0,1.0\n", ["1 sample(s): expected at least 2"]),
    ("0.0,1.0\n0.1,2.0,3.0\n", [":2:", "expected two numbers 't_s, p_mmhg', got 3 fields"]),
    ("0.0,1.0\n0.1,high\n", [":2:", "'0.1,high'", "expected two numbers"]),
    ("0.0,1.0\n0.1,2.0\n0.05,1.0\n", [":3:", "expected strictly increasing times"]),
    ("0.0,1.0\n0.1,nan\n", [":2:", "expected finite numbers"]),
])
def test_malformed_waveform_csv(tmp_path, text, words):
    path = tmp_path / "trace.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_waveform(path)
    message = str(err.value)
    assert message.startswith(str(path)) and "\n" not in message
    for word in words:
        assert word in message, message


def test_waveform_file_that_cannot_be_used(tmp_path):
    cases = {tmp_path / "absent.csv": "no such waveform file", tmp_path: "is a directory",
             tmp_path / "binary.csv": "not a text file",
             tmp_path / "coefficients.txt": "file ends early: expected 'a_3 b_3'"}
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00\x81" * 10)
    # N = a billion pairs announced, three given: an error at the file's end, not a huge allocation
    (tmp_path / "coefficients.txt").write_text("1000000000\n0.32\n1.0\n0.1 0.2\n0.3 0.4\n")
    for path, words in cases.items():
        with pytest.raises(ConfigError, match=words):
            load_waveform(path)
    trace = tmp_path / "trace.csv"
    trace.write_text("0.0,1.0\n0.1,2.0\n")
    with pytest.raises(ConfigError, match="40000 Fourier terms: expected at most 32767"):
        load_waveform(trace, n_terms=40000)


def small_model(**changes) -> StructureModel:
    """Three points, two links, one target: a valid model, with ``changes`` to spoil it."""
    n, m = 3, 2
    fields = dict(points_cm=np.eye(3), point_layer=np.zeros(n, int), point_jk=np.zeros((n, 2), int),
                  point_kind=np.zeros(n, int), point_fixed=np.zeros(n, bool), link_ends=np.array([[0, 1], [1, 2]]),
                  link_law=np.zeros(m, int), link_rest_length_cm=np.ones(m), link_kappa_dyn=np.ones(m),
                  link_eta=np.ones(m), link_direction=np.zeros(m, int), target_point=np.array([0]),
                  target_stiffness_dyn_cm=np.ones(1), target_position_cm=np.zeros((1, 3)),
                  loaded_points_cm=np.eye(3), loaded_jk=np.zeros((n, 2), int))
    return StructureModel(**{**fields, **changes})


@pytest.mark.parametrize("changes, words", [
    (dict(points_cm=np.zeros((3, 2))), "points_cm of shape (3, 2) and dtype float64: expected numbers of shape (n, 3)"),
    (dict(link_law=np.zeros(5, int)), "link_law has 5 rows: expected m = 2"),
    (dict(target_position_cm=np.zeros((2, 3))), "target_position_cm has 2 rows: expected t = 1"),
    (dict(link_ends=np.array([[0, 1], [1, 3]])), "link_ends: expected integer indices of the 3 points"),
    (dict(link_ends=np.array([[0.0, 1.0], [1.0, 2.0]])), "link_ends: expected integer indices"),
    (dict(link_kappa_dyn=np.array([b"a", b"b"])), "link_kappa_dyn of shape (2,) and dtype |S1: expected numbers"),
    (dict(points_cm=np.full((3, 3), np.nan)), "points_cm: expected finite positions"),
])
def test_structure_model_of_the_wrong_shape(tmp_path, changes, words):
    path = tmp_path / "model.h5"
    save_h5(small_model(), path)
    assert len(load_body(path).points_cm) == 3  # the unspoilt model loads
    save_h5(small_model(**changes), path)
    with pytest.raises(ConfigError) as err:
        load_body(path)
    message = str(err.value)
    assert message.startswith(f"[ib] model_file = {str(path)!r}: ") and words in message and "\n" not in message


def test_structure_model_missing_an_array(tmp_path):
    path = tmp_path / "model.h5"
    save_h5(small_model(), path)
    with h5py.File(path, "r+") as f:
        del f["link_eta"]
    with pytest.raises(ConfigError, match=r"not a zfwarp structure model \(.*link_eta.*\)$"):
        load_body(path)
