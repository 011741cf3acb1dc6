"""Checkpoints, the appended time series and the stop signal (zfwarp.output; docs/checkpoints.md)."""

import errno
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from zfwarp.config.errors import ConfigError, Interrupted, OutputError
from zfwarp.output.checkpoint import checkpoint_path, list_checkpoints, load_latest_checkpoint, write_checkpoint
from zfwarp.timestepping.signals import StopRequest
from zfwarp.output.timeseries import TimeseriesWriter

HASH = "0123456789abcdef"


def state(seed: int) -> tuple[dict, dict]:
    """A solver-like state: float64 fluid arrays with the awkward values, float32 points, integers."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((5, 4, 6))
    u.flat[:4] = [np.nan, -0.0, np.inf, 5e-324]  # NaN, negative zero, infinity, a subnormal
    arrays = {"u_cm_s": u, "adv_prev_w": rng.standard_normal((4, 4, 7)), "points_cm": rng.random((9, 3), np.float32),
              "link_ends": rng.integers(0, 9, (4, 2)).astype(np.int32), "fixed": rng.random(9) > 0.5,
              "empty": np.zeros((0, 3)), "p_wk_dyn_cm2": np.float64(1676.5)}
    scalars = {"time_s": 0.1 + 0.2, "step": 7 + seed, "scheme": "midpoint", "startup": True, "q_prev": -1e-300}
    return arrays, scalars


def write_steps(directory, steps, keep=3):
    for step in steps:
        arrays, scalars = state(step)
        write_checkpoint(directory, step, arrays, scalars, scene_hash=HASH, keep=keep)


def assert_bitwise(arrays, expected):
    assert arrays.keys() == expected.keys()
    for name, a in expected.items():
        got = arrays[name]
        assert got.dtype == a.dtype and got.shape == a.shape and got.tobytes() == a.tobytes(), name


def test_round_trip_is_bitwise_with_dtypes_and_scalar_types(tmp_path):
    arrays, scalars = state(1)
    path = write_checkpoint(tmp_path, 12, arrays, scalars, scene_hash=HASH)
    assert path == tmp_path / "checkpoint_000000012.h5"
    checkpoint = load_latest_checkpoint(tmp_path, HASH)
    assert checkpoint.step == 12 and checkpoint.path == path and checkpoint.scene_hash == HASH
    assert_bitwise(checkpoint.arrays, {k: np.asarray(v) for k, v in arrays.items()})
    assert checkpoint.scalars == scalars
    assert {k: type(v) for k, v in checkpoint.scalars.items()} == {k: type(v) for k, v in scalars.items()}
    with h5py.File(path) as f:  # no filter (compression) on any dataset: what is stored is the bytes
        assert all(f["arrays"][name].compression is None for name in f["arrays"])
        assert f.attrs["zfwarp_version"] == "0.1.0" and len(f.attrs["sha256"]) == 64


def test_only_the_newest_are_kept_and_no_temporary_file_remains(tmp_path):
    write_steps(tmp_path, [10, 20, 30, 40, 50], keep=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"checkpoint_0000000{s}.h5" for s in (30, 40, 50)]


def test_writing_an_earlier_step_drops_the_later_history(tmp_path):
    """After a resume from step 20 (30 was damaged), the run's next checkpoint replaces that history."""
    write_steps(tmp_path, [10, 20, 30])
    write_steps(tmp_path, [25])
    assert [s for s, _ in list_checkpoints(tmp_path)] == [10, 20, 25]


def truncate(path):
    with open(path, "r+b") as fh:
        fh.truncate(os.path.getsize(path) // 2)


def flip_dataset_byte(path):
    with h5py.File(path) as f:
        offset = f["arrays"]["u_cm_s"].id.get_offset() + 17
    with open(path, "r+b") as fh:
        fh.seek(offset)
        byte = fh.read(1)
        fh.seek(offset)
        fh.write(bytes([byte[0] ^ 0x10]))


def foreign_hdf5(path):
    path.unlink()
    with h5py.File(path, "w") as f:
        f["x"] = np.arange(3)


def renamed_from_another_step(path):
    os.replace(checkpoint_path(path.parent, 10), path)


@pytest.mark.parametrize("damage, reason", [(truncate, "unreadable"), (flip_dataset_byte, "checksum mismatch"),
                                            (lambda p: p.write_bytes(b""), "unreadable"),
                                            (foreign_hdf5, "not a zfwarp checkpoint"),
                                            (renamed_from_another_step, "not the step 20 of its name")])
def test_a_damaged_newest_checkpoint_is_skipped_with_a_warning(tmp_path, capsys, damage, reason):
    write_steps(tmp_path, [5, 10, 20])
    newest = checkpoint_path(tmp_path, 20)
    damage(newest)
    checkpoint = load_latest_checkpoint(tmp_path, HASH)
    fallback = 5 if damage is renamed_from_another_step else 10
    assert checkpoint.step == fallback
    assert_bitwise(checkpoint.arrays, {k: np.asarray(v) for k, v in state(fallback)[0].items()})
    warning = capsys.readouterr().err.strip().splitlines()
    assert len(warning) == 1 and str(newest) in warning[0] and reason in warning[0], warning


def test_no_byte_flip_anywhere_in_the_file_gives_wrong_data(tmp_path, capsys):
    """Damage at 150 places over the whole file (metadata included): the load returns the newest
    state bitwise (the byte was unused) or the one before, and raises nothing."""
    write_steps(tmp_path, [10, 20])
    newest = checkpoint_path(tmp_path, 20)
    original = newest.read_bytes()
    expected = {step: {k: np.asarray(v) for k, v in state(step)[0].items()} for step in (10, 20)}
    fallbacks = 0
    for offset in np.random.default_rng(0).choice(len(original), 150, replace=False):
        damaged = bytearray(original)
        damaged[offset] ^= 0xFF
        newest.write_bytes(bytes(damaged))
        checkpoint = load_latest_checkpoint(tmp_path, HASH)
        assert_bitwise(checkpoint.arrays, expected[checkpoint.step])
        fallbacks += checkpoint.step == 10
    assert fallbacks > 50  # most bytes of the file matter, and each such flip was caught
    capsys.readouterr()


def test_a_checkpoint_of_another_scene_is_refused(tmp_path):
    write_steps(tmp_path, [10])
    with pytest.raises(ConfigError) as err:
        load_latest_checkpoint(tmp_path, "fedcba9876543210")
    message = str(err.value)
    assert HASH in message and "fedcba9876543210" in message and "another scene" in message and "\n" not in message


def test_no_checkpoint_is_none_or_a_clear_error(tmp_path, capsys):
    assert load_latest_checkpoint(tmp_path / "absent", HASH) is None
    with pytest.raises(ConfigError, match="no checkpoint_"):
        load_latest_checkpoint(tmp_path, HASH, require=True)
    write_steps(tmp_path, [10])
    truncate(checkpoint_path(tmp_path, 10))
    with pytest.raises(ConfigError, match="none of its 1 checkpoint files is readable"):
        load_latest_checkpoint(tmp_path, HASH, require=True)
    capsys.readouterr()


@pytest.mark.parametrize("code, words", [(errno.ENOSPC, "(No space left on device); the disk is full"),
                                         (errno.EACCES, "(Permission denied); no permission")])
def test_a_failed_write_leaves_the_old_checkpoints_and_no_temporary_file(tmp_path, monkeypatch, code, words):
    write_steps(tmp_path, [10, 20])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def fail(fd):  # where a full disk shows on file systems that allocate late (ext4, XFS)
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(OutputError) as err:
        write_steps(tmp_path, [30], keep=1)
    message = str(err.value)
    assert str(checkpoint_path(tmp_path, 30)) in message and words in message and "\n" not in message
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    monkeypatch.undo()
    assert load_latest_checkpoint(tmp_path, HASH).step == 20


def test_a_real_write_failure_inside_hdf5_is_one_line_and_harmless(tmp_path):
    """The file-size limit makes HDF5's own write fail part way (EFBIG), as a full disk does."""
    write_steps(tmp_path, [10])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    script = textwrap.dedent(f"""
        import resource, sys, numpy as np
        from zfwarp.cli import run
        from zfwarp.output.checkpoint import write_checkpoint
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
        run(lambda argv: write_checkpoint(sys.argv[1], 20, {{"u": np.ones(100_000)}}, {{}}, scene_hash="{HASH}"),
            "test")
    """)
    result = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 4, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("test: error: ") and "File too large" in lines[0], lines
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


KILLED_WRITER = """
import sys
from zfwarp.output.timeseries import TimeseriesWriter
writer = TimeseriesWriter(sys.argv[1], ["step", "t_s", "q_ml_s"], {"scene": "x", "config": {"a": 1}}, flush_every=5)
step = 0
while True:
    step += 1
    writer.append({"step": step, "t_s": step * 1e-6, "q_ml_s": 2.0 * step})
    if step % 5 == 0:
        print(step, flush=True)  # after the flush: these rows are on the OS's side
"""


def test_a_sigkilled_writer_keeps_every_flushed_row_and_resumes_without_duplicates(tmp_path):
    path = tmp_path / "timeseries.h5"
    child = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    for line in child.stdout:
        if int(line) >= 400:
            break
    child.kill()
    child.wait(timeout=30)
    flushed = int(line)
    with h5py.File(path, "r") as f:
        steps = f["step"][()]
        assert len(steps) >= flushed and f.attrs["scene"] == "x"
        assert np.array_equal(steps, np.arange(1, len(steps) + 1))
        np.testing.assert_array_equal(f["q_ml_s"][()], 2.0 * steps)
    # a resume from the checkpoint of step 397 drops the rows after it and appends the recomputed ones
    with TimeseriesWriter.resume(path, 397, flush_every=3) as writer:
        for step in range(398, 411):
            writer.append({"step": step, "t_s": step * 1e-6, "q_ml_s": 2.0 * step})
    with h5py.File(path, "r") as f:
        assert np.array_equal(f["step"][()], np.arange(1, 411)) and f.attrs["config"] == '{"a": 1}'
        assert np.array_equal(f["t_s"][()], np.arange(1, 411) * 1e-6)


def test_rows_reach_the_file_every_k_rows(tmp_path):
    writer = TimeseriesWriter(tmp_path / "ts.h5", ["step", "x"], flush_every=4)
    counts = []
    for step in range(1, 11):
        writer.append({"step": step, "x": -step})
        counts.append(writer.rows_written)
    assert counts == [0, 0, 0, 4, 4, 4, 4, 8, 8, 8]
    writer.set_attrs({"stopped": "done"})
    writer.close()
    with h5py.File(tmp_path / "ts.h5") as f:
        assert list(f["x"][()]) == [-s for s in range(1, 11)] and f.attrs["stopped"] == "done"
    with pytest.raises(ValueError, match="expected exactly"):
        TimeseriesWriter(tmp_path / "other.h5", ["step", "x"]).append({"step": 1})


def test_resuming_a_missing_series_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot be read"):
        TimeseriesWriter.resume(tmp_path / "absent.h5", 10)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_becomes_a_flag_and_the_handlers_come_back(sig, code):
    before = signal.getsignal(sig)
    with StopRequest() as stop:
        assert not stop.requested
        os.kill(os.getpid(), sig)  # delivered to this (main) thread before the next line
        assert stop.requested and stop.signal == sig and stop.exit_code == code
        err = stop.error("at step 7")
        assert isinstance(err, Interrupted) and err.exit_code == code
        assert str(err) == f"stopped by {signal.Signals(sig).name} at step 7"
        with pytest.raises(Interrupted, match="second"):  # a second signal stops at once
            os.kill(os.getpid(), sig)
    assert signal.getsignal(sig) is before


INTERRUPTED_LOOP = f"""
import sys, time, numpy as np
from zfwarp.cli import run
from zfwarp.output.checkpoint import write_checkpoint
from zfwarp.timestepping.signals import StopRequest

def main(argv):
    with StopRequest() as stop:
        for step in range(1, 10**9):
            time.sleep(0.001)  # a time step
            if step == 3:
                print("running", flush=True)
            if stop.requested:
                path = write_checkpoint(sys.argv[1], step, {{"u": np.full(4, step)}}, {{"step": step}},
                                        scene_hash="{HASH}")
                raise stop.error(f"at step {{step}}; wrote {{path}}")

run(main, "zfwarp simulate")
"""


def test_a_loop_stopped_by_sigterm_saves_a_checkpoint_and_exits_143(tmp_path):
    child = subprocess.Popen([sys.executable, "-c", INTERRUPTED_LOOP, str(tmp_path)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline() == "running\n"
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=30)
    assert child.returncode == 143
    checkpoint = load_latest_checkpoint(tmp_path, HASH, require=True)
    assert err.strip() == f"zfwarp simulate: error: stopped by SIGTERM at step {checkpoint.step}; " \
                          f"wrote {checkpoint.path}"
    assert checkpoint.scalars["step"] == checkpoint.step and (checkpoint.arrays["u"] == checkpoint.step).all()
