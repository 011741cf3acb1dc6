"""The stability check on the device: the reductions of kernels/arrays.py against numpy, the monitor's
device path against its host path, and the last good state kept on the device and written on failure."""

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
import warp as wp
from zfwarp.kernels import arrays as k

from zfwarp.config.errors import InstabilityError
from zfwarp.timestepping.stability import DeviceReduction, LastGoodState, StabilityMonitor


def _random_field(rng, shape, dtype):
    """Values over 12 decades, both signs: the largest |value| is one entry, not a tie."""
    return (rng.standard_normal(shape) * 10.0 ** rng.uniform(-6, 6, shape)).astype(dtype)


def _stats(device, fields, points=None):
    out = wp.zeros(3, dtype=wp.float64, device=device)
    for f in fields:
        a = wp.array(f, device=device)
        wp.launch(k.max_abs_3d, dim=(f.shape[0], f.shape[2]), inputs=[a, out, 0], device=device)
    if points is not None:
        vec = wp.vec3f if points.dtype == np.float32 else wp.vec3d
        wp.launch(k.count_nonfinite, dim=len(points), inputs=[wp.array(points, dtype=vec, device=device), out, 2],
                  device=device)
    return out.numpy()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_device_reduction_is_numpys_largest_finite_value_and_counts_nan_and_inf(device, dtype):
    rng = np.random.default_rng(3)
    fields = [_random_field(rng, shape, dtype) for shape in [(8, 7, 9), (7, 8, 9), (7, 7, 10), (1, 1, 5)]]
    largest = max(np.abs(f).astype(np.float64).max() for f in fields)
    stats = _stats(device, fields)
    assert stats[0] == largest and stats[1] == 0 and stats[2] == 0  # exactly: |x| and the cast are exact
    assert _stats(device, fields[2:3])[0] == np.abs(fields[2]).astype(np.float64).max()

    bad = [f.copy() for f in fields]
    bad[0][3, 0, 8] = np.nan
    bad[1][6, 7, 0] = np.inf
    bad[1][0, 2, 4] = -np.inf
    bad[3][0, 0, 0] = np.nan
    finite = max(np.abs(f[np.isfinite(f)]).astype(np.float64).max() for f in bad)
    stats = _stats(device, bad)
    assert stats[1] == 4 and stats[0] == finite
    one = np.zeros((2, 3, 4), dtype)
    one[1, 2, 3] = np.nan  # a NaN alone, where atomic_max would see nothing but it and zeros
    assert _stats(device, [one]).tolist() == [0.0, 1.0, 0.0]

    points = rng.standard_normal((50, 3)).astype(dtype)
    assert _stats(device, [], points)[2] == 0
    points[4, 2] = np.nan
    points[17, 0] = -np.inf
    points[30] = [np.nan, np.inf, 1.0]
    assert _stats(device, [], points).tolist() == [0.0, 0.0, 3.0]


def test_the_monitor_on_device_arrays_answers_as_on_their_host_copies(device):
    rng = np.random.default_rng(5)
    host = [_random_field(rng, s, np.float32) * 1e-3 for s in [(5, 4, 6), (4, 5, 6), (4, 4, 7)]]
    points = rng.standard_normal((20, 3)).astype(np.float32)
    monitor = StabilityMonitor(max_speed_cm_s=np.abs(np.concatenate([h.ravel() for h in host])).max() * 1.5)

    def both(velocity, positions):
        """(speed or error message) of the host path and of the device path."""
        answers = []
        for arrays, pts in ((velocity, positions),
                            ([wp.array(v, device=device) for v in velocity],
                             None if positions is None else wp.array(positions, dtype=wp.vec3f, device=device))):
            try:
                answers.append(monitor.check(20, 4e-5, 2e-6, arrays, pts))
            except InstabilityError as err:
                answers.append(str(err))
        return answers

    fine = both(host, points)
    assert fine[0] == fine[1] == np.abs(np.concatenate([h.ravel() for h in host])).astype(np.float64).max()
    assert both(host, None)[1] == fine[0]
    fast = [h * 2.0 for h in host]
    too_fast = both(fast, points)
    assert too_fast[0] == too_fast[1] and "largest speed" in too_fast[0] and "step 20, t = 4e-05 s" in too_fast[0]
    for where in range(3):
        nan = [h.copy() for h in host]
        nan[where][1, 1, 1] = np.nan
        answers = both(nan, points)
        assert answers[0] == answers[1] and "no longer finite" in answers[0] and "dt = 1e-06 s" in answers[0]
    inf = [h.copy() for h in host]
    inf[2][0, 0, 0] = -np.inf
    answers = both(inf, points)
    assert answers[0] == answers[1] and "no longer finite" in answers[0]
    lost = points.copy()
    lost[7, 1] = np.nan
    answers = both(host, lost)
    assert answers[0] == answers[1] and "no longer finite" in answers[0]


def test_a_reduction_is_recorded_once_for_a_set_of_arrays():
    velocity = [wp.full((3, 2, 4), 1.0, dtype=wp.float32) for _ in range(3)]
    monitor = StabilityMonitor(max_speed_cm_s=10.0)
    assert monitor.check(10, 1e-5, 2e-6, velocity) == 1.0
    reduction = monitor._reductions[tuple(id(a) for a in (*velocity, None))]
    velocity[1].fill_(-3.0)  # the recorded launches see the arrays' new values
    assert monitor.check(20, 2e-5, 2e-6, velocity) == 3.0
    assert len(monitor._reductions) == 1 and isinstance(reduction, DeviceReduction)


RING_SCENE = """
name = "ring"
precision = "{precision}"
[grid]
cells = [10, 10, 8]
h_cm = 4.0e-3
origin_cm = [-0.02, -0.02, -0.014]
[fluid]
[time]
dt_s = 2.0e-6
end_time_s = 1.0e-4
[pressure_solver]
rtol = {rtol}
[stability]
check_every = 5
max_speed_cm_s = {bound}
[output]
sample_every_steps = 5
fields_every_s = {fields_every_s}
pictures = false
[ib]
spreading = "{spreading}"
"""


def _ring_simulation(tmp_path, precision="float64", bound=500.0, spreading="atomic", rtol=None,
                     fields_every_s=1.0):
    """The model of ``_ring``."""
    return _ring(tmp_path, precision, bound, spreading, rtol, fields_every_s)[1]


def _ring(tmp_path, precision="float64", bound=500.0, spreading="atomic", rtol=None, fields_every_s=1.0):
    """(scene, model): a stretched ring of 60 linked points that pulls the fluid (the CG's rtol by
    default 1e-10 in float64, 1e-5 in float32)."""
    from zfwarp.config.scene import load_scene
    from zfwarp.structure.body import LagrangianBody
    from zfwarp.structure.model import LAW_LINEAR
    from zfwarp.timestepping import FSIModel

    n = 60
    theta = 2 * np.pi * np.arange(n) / n
    points = np.stack([0.01 * np.cos(theta), 0.012 * np.sin(theta), np.full(n, 0.002)], 1)
    links = np.stack([np.arange(n), np.roll(np.arange(n), -1)], 1)
    rest = 0.5 * np.linalg.norm(points[links[:, 1]] - points[links[:, 0]], axis=1)
    body = LagrangianBody(points, links, np.full(n, LAW_LINEAR), rest, np.full(n, 50.0), np.zeros(n),
                          np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))
    path = tmp_path / f"ring_{precision}_{bound:g}_{spreading}.toml"
    if rtol is None:
        rtol = 1e-10 if precision == "float64" else 1e-5
    path.write_text(RING_SCENE.format(precision=precision, bound=repr(bound), rtol=rtol, spreading=spreading,
                                      fields_every_s=fields_every_s))
    scene = load_scene(path)
    return scene, FSIModel.from_scene(scene, device="cpu", structure=body)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_last_good_state_on_the_device_is_state_arrays_at_its_capture(tmp_path, precision):
    sim = _ring_simulation(tmp_path, precision)
    for _ in range(3):
        sim.step()
    kept = LastGoodState(sim)
    kept.capture(sim.step_count, sim.time_s)
    then = sim.state_arrays()
    for _ in range(2):
        sim.step()
    assert not np.array_equal(sim.state_arrays()["points_cm"], then["points_cm"])  # the state moved on
    saved = kept.host_arrays()
    assert list(saved) == list(then) and kept.step == 3
    for name, value in then.items():
        assert saved[name].dtype == value.dtype == np.float64 and saved[name].shape == value.shape
        np.testing.assert_array_equal(saved[name], value, err_msg=name)


@pytest.mark.parametrize("spoil", ["velocity", "points", "speed"])
def test_a_failed_run_writes_the_state_of_its_last_passed_check(tmp_path, spoil):
    """The time loop on the device path: a NaN put into the velocity or the points after step 20 (before
    its check; earlier, the CG would stop the run first), or a speed bound the flow passes at step 15,
    stops it at that check; the file holds the state of the check before, equal to a host copy the
    test took at that step, and the time series' speeds are the checks'."""
    from zfwarp.output.summary import series_attrs
    from zfwarp.output.writers import scene_writers
    from zfwarp.timestepping import Simulation

    bound = 500.0
    if spoil == "speed":  # a bound between the speeds at the checks of steps 10 and 15 (the ring speeds up)
        probe = _ring_simulation(tmp_path)
        at = {}
        for _ in range(15):
            probe.step()
            at[probe.step_count] = max(np.abs(q).max() for q in probe.fluid.velocity_numpy())
        assert at[15] > at[10] > at[5]
        bound = float(0.5 * (at[10] + at[15]))
    scene, sim = _ring(tmp_path, bound=bound)
    copies, speeds = {}, {}
    step = sim.step

    def step_and_copy():
        record = step()
        n = sim.step_count
        if n == 20 and spoil == "velocity":
            u = sim.fluid.state.velocity[0].numpy()  # a view on the CPU
            u[4, 5, 3] = np.nan
        if n == 20 and spoil == "points":
            x = sim.integrator.structure.positions.numpy()
            x[11, 2] = np.nan
        copies[n] = sim.state_arrays()
        speeds[n] = max(np.abs(copies[n][q]).max() for q in ("u_cm_s", "v_cm_s", "w_cm_s"))
        return record

    sim.step = step_and_copy
    out = tmp_path / "run"
    out.mkdir()
    writers = scene_writers(scene, sim, out, 40, series_attrs(scene, sim))
    with pytest.raises(InstabilityError) as err:
        Simulation(sim, stop_step=40, writers=writers, callbacks=[StabilityMonitor.from_scene(scene)]).run()
    failed, last = (15, 10) if spoil == "speed" else (20, 15)
    assert f"unstable at step {failed}," in str(err.value)
    assert ("largest speed" if spoil == "speed" else "no longer finite") in str(err.value)
    with h5py.File(out / "last_good_state.h5") as f:
        assert int(f.attrs["step"]) == last and f.attrs["time_s"] == pytest.approx(last * 2.0e-6, rel=1e-12)
        assert f.attrs["scene_hash"] == scene.hash
        assert set(f) == set(copies[last]) == {"u_cm_s", "v_cm_s", "w_cm_s", "p_dyn_cm2", "points_cm"}
        for name, value in copies[last].items():
            assert f[name].dtype == np.float64
            np.testing.assert_array_equal(f[name][:], value, err_msg=name)
    with h5py.File(out / "timeseries.h5") as f:  # the rows' speeds are the checks' (the device's)
        rows = f["max_speed_cm_s"][:]
    np.testing.assert_array_equal(rows, [speeds[n] for n in range(5, last + 1, 5)])


def test_the_state_is_checked_before_a_snapshot_reads_it(tmp_path):
    """A field snapshot every 2 steps (between the monitor's checks every 5): a NaN put into the
    velocity after step 16 stops the run at 16, before fields.h5 holds it; every snapshot written
    is finite."""
    from zfwarp.output.summary import series_attrs
    from zfwarp.output.writers import scene_writers
    from zfwarp.timestepping import Simulation

    scene, sim = _ring(tmp_path, fields_every_s=4.0e-6)
    step = sim.step

    def step_and_spoil():
        record = step()
        if sim.step_count == 16:
            sim.fluid.state.velocity[2].numpy()[3, 4, 2] = np.nan  # a view on the CPU
        return record

    sim.step = step_and_spoil
    out = tmp_path / "run"
    out.mkdir()
    writers = scene_writers(scene, sim, out, 40, series_attrs(scene, sim))
    with pytest.raises(InstabilityError, match="unstable at step 16,"):
        Simulation(sim, stop_step=40, writers=writers, callbacks=[StabilityMonitor.from_scene(scene)]).run()
    with h5py.File(out / "fields.h5") as f:
        assert f["t_s"][:] == pytest.approx(2.0e-6 * np.arange(2, 15, 2), rel=1e-9)
        assert np.isfinite(f["w_cm_s"][:]).all()
        # fields.xdmf, rewritten after each snapshot, lists every one the stopped run kept
        fluid = ET.parse(out / "fields.xdmf").getroot().find("Domain/Grid[@Name='fluid']")
        assert [float(g.find("Time").get("Value")) for g in fluid.findall("Grid")] == f["t_s"][:].tolist()
    with h5py.File(out / "last_good_state.h5") as f:
        assert int(f.attrs["step"]) == 15  # the monitor's check at 15 passed
