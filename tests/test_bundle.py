"""A run carried to another directory in pieces (``zfwarp bundle``) goes on there bit for bit, also
chained over several processes, and a missing, cut-short or foreign piece is refused before anything
is written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from zfwarp.config.errors import ConfigError
from zfwarp.output.bundle import pack_run, unpack_run
from zfwarp.output.checkpoint import checkpoint_path, read_checkpoint
from zfwarp.simulate import main as simulate


def _run(out, steps, *more):
    return simulate(["--scene", "zebrafish_small", "--device", "cpu", "--steps", str(steps), "--out", str(out),
                     "--no-progress", "--no-pictures", *more])


@pytest.fixture(scope="module")
def run_at_30(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "a"
    assert _run(out, 30) == 0
    return out


def test_a_run_chained_over_three_processes_through_bundles_equals_an_unbroken_run(run_at_30, run_module, tmp_path):
    """Steps 0-30 here, 30-45 and 45-60 each in a fresh process on a copy unpacked from the last one's
    bundle (pieces of at most 100 kB): the state at step 60 equals an unbroken run's bit for bit."""
    here, steps = run_at_30, 30
    for part, until in (("b", 45), ("c", 60)):
        manifest = pack_run(here, tmp_path / f"bundle_{part}", piece_bytes=100_000)
        assert len(manifest["pieces"]) > 1 and max(p["bytes"] for p in manifest["pieces"]) <= 100_000
        names = {f["name"] for f in manifest["files"]}
        assert {f"checkpoint_{steps:09d}.h5", "timeseries.h5", "structure.h5", "fields.h5", "model.h5"} <= names
        unpack_run(tmp_path / f"bundle_{part}", tmp_path / part)
        for name in names:
            assert (tmp_path / part / name).read_bytes() == (here / name).read_bytes(), name
        done = run_module("zfwarp.simulate", "--scene", "zebrafish_small", "--device", "cpu", "--steps", str(until),
                          "--out", str(tmp_path / part), "--no-progress", "--no-pictures", "--resume")
        assert done.returncode == 0, done.stderr[-2000:]
        here, steps = tmp_path / part, until
    assert _run(tmp_path / "straight", 60) == 0
    moved, straight = (read_checkpoint(checkpoint_path(d, 60)).arrays for d in (here, tmp_path / "straight"))
    assert moved.pop("resumed_from").tolist() == [30, 45] and straight.pop("resumed_from").size == 0
    assert moved.keys() == straight.keys()
    for name, array in straight.items():
        np.testing.assert_array_equal(moved[name], array, err_msg=name)
    summary = json.loads((here / "summary.json").read_text())
    assert summary["resumed_from_steps"] == [30, 45]


def test_a_missing_cut_or_foreign_piece_is_refused_and_nothing_is_written(run_at_30, tmp_path):
    pack_run(run_at_30, tmp_path / "one", piece_bytes=100_000)
    pack_run(run_at_30, tmp_path / "two", piece_bytes=150_000)
    piece = tmp_path / "one" / "run.tar.gz.001"
    data = piece.read_bytes()
    piece.write_bytes(data[:-10])
    with pytest.raises(ConfigError, match="run.tar.gz.001: .* do not match the manifest"):
        unpack_run(tmp_path / "one", tmp_path / "out")
    piece.write_bytes((tmp_path / "two" / "run.tar.gz.001").read_bytes())  # a piece of another bundle
    with pytest.raises(ConfigError, match="run.tar.gz.001"):
        unpack_run(tmp_path / "one", tmp_path / "out")
    piece.unlink()
    with pytest.raises(ConfigError, match="run.tar.gz.001: missing"):
        unpack_run(tmp_path / "one", tmp_path / "out")
    assert not (tmp_path / "out").exists()
    unpack_run(tmp_path / "two", tmp_path / "out")
    with pytest.raises(ConfigError, match="already holds"):  # never over a run without --overwrite
        unpack_run(tmp_path / "two", tmp_path / "out")
