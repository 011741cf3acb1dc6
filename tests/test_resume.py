"""Stopping and resuming ``python -m zfwarp.simulate``: a run killed (SIGKILL), stopped (SIGTERM) or
left with a damaged newest checkpoint, then resumed with --resume, ends bit for bit where an
uninterrupted run of the same scene ends (CPU, float64); --resume refuses what it cannot continue.

The scene: a 12 x 12 x 16 box with a 24-point valve, the inlet waveform and the RCR outlet, 150
steps (about 1.5 s on the CPU), a checkpoint every 20 steps.
"""

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from zfwarp.output.checkpoint import checkpoint_path, list_checkpoints, read_checkpoint

ROOT = Path(__file__).resolve().parent.parent
STEPS = 150
SCENE = f"""
name = "resume_valve"
precision = "float64"
[grid]
cells = [12, 12, 16]
h_cm = 4.0e-3
origin_cm = [-0.024, -0.024, -0.02]
[fluid]
viscosity_poise = 0.04
[time]
dt_s = 2.0e-5
end_time_s = {STEPS * 2.0e-5}
[pressure_solver]
rtol = 1e-10
warm_start = "extrapolate"
[boundary.inlet]
shape = "disc"
radius_cm = 0.01815
[boundary.outlet]
shape = "disc"
radius_cm = 0.01815
[damping]
outside_radius_cm = 0.01815
[inlet]
waveform_file = "{ROOT / 'configs' / 'ventricular_pressure_reconstruction.csv'}"
cycle_s = 0.004
[outlet]
parameters = "derived"
[ib]
delta = "IB_4"
[valve]
n_circumferential = 24
n_layers = 1
[output]
checkpoint_every_steps = 20
pictures = false
"""
# what differs between an uninterrupted run and a resumed one: the clock, the record of resumes, the
# directory (model_file is in it)
UNSHARED = {"wall_time_s", "ms_per_step", "resumed_from_steps", "resumed_from", "model_file"}


def simulate(scene: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "zfwarp.simulate", "--config", str(scene), "--out", str(out),
                             "--no-progress", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finished(process: subprocess.Popen) -> subprocess.CompletedProcess:
    stdout, stderr = process.communicate(timeout=300)
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)


def stop_after_checkpoint(process: subprocess.Popen, out: Path, step: int, sig: int) -> subprocess.CompletedProcess:
    """Send ``sig`` as soon as a checkpoint of ``step`` or later exists, while the run still goes."""
    deadline = time.monotonic() + 300
    while not any(s >= step for s, _ in list_checkpoints(out)):
        assert process.poll() is None, finished(process).stderr
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.002)
    assert process.poll() is None, "the run ended before it could be stopped"
    process.send_signal(sig)
    return finished(process)


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "scene.toml"
    path.write_text(SCENE)
    return path


@pytest.fixture(scope="module")
def reference(scene, tmp_path_factory) -> Path:
    """The uninterrupted run."""
    out = tmp_path_factory.mktemp("reference") / "run"
    result = finished(simulate(scene, out))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def killed(scene, tmp_path_factory) -> Path:
    """A run killed by SIGKILL once its checkpoint of step 60 or later exists."""
    out = tmp_path_factory.mktemp("killed") / "run"
    result = stop_after_checkpoint(simulate(scene, out), out, 60, signal.SIGKILL)
    assert result.returncode == -signal.SIGKILL
    assert 60 <= list_checkpoints(out)[-1][0] < STEPS and not (out / "summary.json").exists()
    return out


def error_lines(result: subprocess.CompletedProcess) -> list[str]:
    """stderr without Warp's note on machines without a CUDA driver."""
    return [line for line in result.stderr.strip().splitlines() if not line.startswith("Warp CUDA warning")]


def copy_of(run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run, tmp_path / "run"))


def assert_same_datasets(path: Path, expected_path: Path) -> None:
    """Every dataset, also those in groups (fields.h5's xdmf/ copies), and no other."""
    def datasets(h5):
        names = []
        h5.visititems(lambda name, item: names.append(name) if isinstance(item, h5py.Dataset) else None)
        return names

    with h5py.File(path) as f, h5py.File(expected_path) as g:
        assert set(datasets(f)) == set(datasets(g)), path.name
        for name in datasets(g):
            a, b = f[name][()], g[name][()]
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f"{path.name} {name}"


def assert_same_run(out: Path, reference: Path) -> None:
    """The final state (the checkpoint at the end: every array a step reads, bit for bit, and the
    scalars), the time series, structure.h5, fields.h5 and the summary, but for the clock."""
    mine, theirs = read_checkpoint(checkpoint_path(out, STEPS)), read_checkpoint(checkpoint_path(reference, STEPS))
    assert mine.arrays.keys() == theirs.arrays.keys()
    for name in theirs.arrays.keys() - UNSHARED:
        a, b = mine.arrays[name], theirs.arrays[name]
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert {k: v for k, v in mine.scalars.items() if k not in UNSHARED} == \
           {k: v for k, v in theirs.scalars.items() if k not in UNSHARED}
    for name in ("timeseries.h5", "structure.h5", "fields.h5"):
        assert_same_datasets(out / name, reference / name)
    summary, expected = (json.loads((d / "summary.json").read_text()) for d in (out, reference))
    assert {k: v for k, v in summary.items() if k not in UNSHARED} == \
           {k: v for k, v in expected.items() if k not in UNSHARED}


def test_a_run_killed_by_sigkill_resumes_to_the_same_state_bit_for_bit(scene, reference, killed, tmp_path):
    out = copy_of(killed, tmp_path)
    newest = list_checkpoints(out)[-1][0]
    result = finished(simulate(scene, out, "--resume"))
    assert result.returncode == 0, result.stderr
    assert f"resumed from {checkpoint_path(out, newest)} (step {newest}" in result.stdout
    assert_same_run(out, reference)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_from_steps"] == [newest] and summary["steps"] == STEPS
    assert [s for s, _ in list_checkpoints(out)] == [120, 140, STEPS]  # the newest 3 (the scene's keep)


def test_a_damaged_newest_checkpoint_is_skipped_and_the_one_before_used(scene, reference, killed, tmp_path):
    out = copy_of(killed, tmp_path)
    (newest, damaged), (before, _) = list_checkpoints(out)[-1], list_checkpoints(out)[-2]
    with h5py.File(damaged) as f:  # one bit of the velocity: only the checksum can tell
        offset = f["arrays"]["fluid_velocity_w"].id.get_offset() + 100
    data = bytearray(damaged.read_bytes())
    data[offset] ^= 0x10
    damaged.write_bytes(data)
    result = finished(simulate(scene, out, "--resume"))
    assert result.returncode == 0, result.stderr
    assert f"zfwarp: warning: {damaged}: checksum mismatch" in result.stderr
    assert f"(step {before}," in result.stdout and newest > before
    assert_same_run(out, reference)


def test_sigterm_writes_a_checkpoint_and_exits_143_then_resume_finishes(scene, reference, tmp_path):
    out = tmp_path / "run"
    result = stop_after_checkpoint(simulate(scene, out), out, 20, signal.SIGTERM)
    assert result.returncode == 143, result.stderr
    lines = error_lines(result)
    assert len(lines) == 1 and lines[0].startswith("zfwarp simulate: error: stopped by SIGTERM at step "), lines
    step = int(lines[0].split("at step ")[1].split(",")[0])
    assert f"wrote {checkpoint_path(out, step)}: continue with --resume" in lines[0]
    assert list_checkpoints(out)[-1][0] == step < STEPS
    with h5py.File(out / "timeseries.h5") as f:  # every row up to the step, then the mark of how it ended
        assert f.attrs["stopped"] == "SIGTERM" and f["step"][-1] == step and len(f["step"]) == step
    result = finished(simulate(scene, out, "--resume"))
    assert result.returncode == 0, result.stderr
    with h5py.File(out / "timeseries.h5") as f:
        assert "stopped" not in f.attrs
    assert_same_run(out, reference)


def test_resume_refuses_another_scenes_checkpoint_and_a_directory_without_one(scene, killed, tmp_path):
    other = tmp_path / "other.toml"
    other.write_text(SCENE.replace("viscosity_poise = 0.04", "viscosity_poise = 0.05"))
    before = sorted(p.name for p in killed.iterdir())
    for config, out, expected in ((other, killed, "a checkpoint of another scene"),
                                  (scene, tmp_path / "empty", "no checkpoint_*.h5 files")):
        result = finished(simulate(config, out, "--resume"))
        lines = error_lines(result)
        assert result.returncode == 2 and len(lines) == 1 and expected in lines[0], result.stderr
    assert sorted(p.name for p in killed.iterdir()) == before and not (tmp_path / "empty").exists()
