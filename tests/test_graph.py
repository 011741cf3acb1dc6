"""A step captured once and replayed (``FSIModel(graph=True)``; a CUDA graph on the GPU, Warp's
CPU graph here) against the same step launched kernel by kernel, and the pressure solve's loop on
the device (``wp.capture_while``) with its outcomes read afterwards: converged, b = 0, the cap, a
non-finite residual."""

import dataclasses
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
import warp as wp
from test_multigrid import _case, _random_rhs, _solver
from test_resume import SCENE

from zfwarp.config.errors import ConfigError, SolverError
from zfwarp.config.scene import load_scene
from zfwarp.fluid.boundary import cell_flags
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.poisson import PressureSolver
from zfwarp.output.checkpoint import checkpoint_path, read_checkpoint
from zfwarp.timestepping import FSIModel, scene_structure


def _pair(tmp_path, text, device="cpu"):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    scene = load_scene(path)
    model, _ = scene_structure(scene)
    models = [FSIModel.from_scene(scene, device=device, structure=model, graph=graph) for graph in (True, False)]
    return models, scene, model


def _state(sim):
    return [*sim.fluid.velocity_numpy(), sim.fluid.pressure_numpy(), sim.positions_numpy()]


# CUDA's float atomic adds (spreading, the solves' dot products) sum in an order that varies from
# one launch to the next, so two launched runs already differ in the last bits (~1e-13 relative in
# float64, measured on an H200); there a captured step equals a launched one to that rounding, and on
# the CPU, whose launches run in order, bit for bit.
CUDA_RTOL = 1e-9


def _assert_same(x, y, device):
    if device == "cpu":
        np.testing.assert_array_equal(x, y)
    else:
        np.testing.assert_allclose(x, y, rtol=CUDA_RTOL, atol=CUDA_RTOL * float(np.max(np.abs(y))))


def test_a_captured_step_replays_the_launched_step(tmp_path, device):
    """The 24-point valve with the waveform, the RCR and the extrapolated warm start (test_resume's
    scene): 40 steps, every step's record, the fields, the points and every solve's iterations."""
    (captured, launched), _, _ = _pair(tmp_path, SCENE, device)
    assert captured.graph and not launched.graph
    a = [captured.step() for _ in range(40)]
    b = [launched.step() for _ in range(40)]
    if device == "cpu":
        assert a == b
    else:
        assert [r.cg_iterations for r in a] == [r.cg_iterations for r in b]
        _assert_same([dataclasses.astuple(r) for r in a], [dataclasses.astuple(r) for r in b], device)
    assert captured.fluid.poisson.iterations == launched.fluid.poisson.iterations
    assert max(captured.fluid.poisson.iterations) > 0
    for x, y in zip(_state(captured), _state(launched)):
        _assert_same(x, y, device)


def test_a_block_of_steps_as_one_graph_replays_the_steps_one_by_one(tmp_path):
    """[outlet] update_every_steps = 4 and ``advance`` in chunks that a block fits in or not (it runs
    a whole block as one graph only from a block's start): every record, solve and field is that of
    the same steps captured one by one, and of the launched steps."""
    text = SCENE.replace('parameters = "derived"', 'parameters = "derived"\nupdate_every_steps = 4')
    (blocks, launched), scene, model = _pair(tmp_path, text)
    single = FSIModel.from_scene(scene, device="cpu", structure=model, graph=True)
    a = []
    for chunk in (5, 3, 9, 4, 2, 6, 8, 1, 4):
        a += blocks.advance(chunk)
    assert blocks.graphs.block_graph is not None
    assert len(a) == blocks.step_count < 42
    b = [single.step() for _ in range(len(a))]
    c = [launched.step() for _ in range(len(a))]
    strip = lambda records: [(r.p_v_dyn_cm2, r.p_ao_dyn_cm2, r.q_inlet_ml_s, r.q_plane_ml_s,  # noqa: E731
                              r.q_outlet_ml_s) for r in records]
    assert a == b
    assert strip(a) == strip(c)
    assert blocks.fluid.poisson.iterations == single.fluid.poisson.iterations == launched.fluid.poisson.iterations
    for x, y, z in zip(_state(blocks), _state(single), _state(launched)):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)


def test_simulate_with_graphs_of_whole_blocks_writes_the_launched_runs_files(tmp_path):
    """``python -m zfwarp.simulate`` with a block outlet: its time loop stops the blocks' graphs at
    every check, sample, snapshot and checkpoint (a checkpoint every 10 steps, blocks of 4); the time
    series (but the solves' iterations inside a block) and the last checkpoint are those of the run
    launched kernel by kernel, bit for bit."""
    text = SCENE.replace('parameters = "derived"', 'parameters = "derived"\nupdate_every_steps = 4').replace(
        "checkpoint_every_steps = 20", "checkpoint_every_steps = 10\nsample_every_steps = 6\n"
        "structure_every_s = 1.0\nfields_every_s = 1.0")
    path = tmp_path / "scene.toml"
    path.write_text(text)
    series = {}
    for graph in ("on", "off"):
        out = tmp_path / graph
        done = subprocess.run([sys.executable, "-m", "zfwarp.simulate", "--config", str(path), "--out", str(out),
                               "--steps", "46", "--no-progress", "--graph", graph], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        with h5py.File(out / "timeseries.h5") as f:
            series[graph] = {name: f[name][()] for name in f if isinstance(f[name], h5py.Dataset)}
        series[graph]["checkpoint"] = read_checkpoint(checkpoint_path(out, 46)).arrays
        series[graph]["blocks"] = json.loads((out / "summary.json").read_text())["steps_in_block_graphs"]
    # the blocks that start at a block's start and end by the next check (every 10 steps) or sample
    # (every 6): 13-16, 21-24, 25-28, 33-36, 37-40
    assert (series["on"].pop("blocks"), series["off"].pop("blocks")) == (20, 0)
    assert series["on"].keys() == series["off"].keys() and len(series["on"]["t_s"]) > 5
    for name, values in series["on"].items():
        if name not in ("checkpoint", "cg_iterations"):
            np.testing.assert_array_equal(values, series["off"][name], err_msg=name)
    # with a graph the solves are read at a block's end (a row inside a block has the last read)
    block_end = series["on"]["step"] % 4 == 0
    assert block_end.sum() >= 3
    np.testing.assert_array_equal(series["on"]["cg_iterations"][block_end], series["off"]["cg_iterations"][block_end])
    for name in ("fluid_velocity_w", "ib_positions"):
        np.testing.assert_array_equal(series["on"]["checkpoint"][name], series["off"]["checkpoint"][name])


def test_with_a_block_outlet_the_graph_reads_the_solves_once_a_block_and_a_resume_is_exact(tmp_path):
    """[outlet] update_every_steps = 4: the captured run reads the CG outcome at the end of each block
    (inside it a record carries the last one read); the solves' iterations, the pressures, the fluxes
    and the fields are the launched run's. A state saved two steps into a block resumes bit for bit."""
    text = SCENE.replace('parameters = "derived"', 'parameters = "derived"\nupdate_every_steps = 4')
    (captured, launched), scene, model = _pair(tmp_path, text)
    a = [captured.step() for _ in range(18)]
    b = [launched.step() for _ in range(18)]
    strip = lambda records: [(r.p_v_dyn_cm2, r.p_ao_dyn_cm2, r.q_inlet_ml_s, r.q_plane_ml_s,  # noqa: E731
                              r.q_outlet_ml_s) for r in records]
    assert strip(a) == strip(b)
    assert [r.cg_iterations for r in a[3::4]] == [r.cg_iterations for r in b[3::4]]
    saved = captured.state_dict()  # two steps into the fifth block: the solves not yet read are kept
    assert captured.fluid.poisson.iterations == launched.fluid.poisson.iterations
    resumed = FSIModel.from_scene(scene, device="cpu", structure=model, graph=True)
    resumed.load_state_dict(saved)
    c = [captured.step() for _ in range(9)]
    d = [resumed.step() for _ in range(9)]
    assert c == d
    for x, y in zip(_state(captured), _state(resumed)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("spreading", ["chunked", "gather"])
def test_a_captured_step_with_sorted_spreading_replays_the_launched_step(tmp_path, spreading):
    """The spreadings that sort the points each step (Warp's radix sort and scan, captured too)."""
    text = SCENE.replace('delta = "IB_4"', f'delta = "IB_4"\nspreading = "{spreading}"')
    (captured, launched), _, _ = _pair(tmp_path, text)
    assert captured.graph and not launched.graph
    assert [captured.step() for _ in range(12)] == [launched.step() for _ in range(12)]
    for x, y in zip(_state(captured), _state(launched)):
        np.testing.assert_array_equal(x, y)


def test_a_graph_is_refused_with_the_reason_where_the_step_must_synchronise(tmp_path):
    """A closed box (no lumen): the pressure's mean is removed on the host every solve."""
    text = SCENE.replace('[boundary.inlet]\nshape = "disc"', '[boundary.inlet]\nshape = "none"').replace(
        '[boundary.outlet]\nshape = "disc"', '[boundary.outlet]\nshape = "none"')
    path = tmp_path / "closed.toml"
    path.write_text(text)
    scene = load_scene(path)
    model, _ = scene_structure(scene)
    assert not FSIModel.from_scene(scene, device="cpu", structure=model).graph  # auto: launched
    with pytest.raises(ConfigError, match="closed box"):
        FSIModel.from_scene(scene, device="cpu", structure=model, graph=True)


def _captured_solve(solver):
    """One solve captured in a graph (the loop on the device), replayed, and its outcome read."""
    with wp.ScopedCapture(device=solver.device) as capture:
        solver.enqueue()
    wp.capture_launch(capture.graph)
    return solver.finish()


@pytest.mark.parametrize("preconditioner", ["jacobi", "multigrid"])
def test_a_captured_solve_converges_to_the_launched_answer(device, preconditioner):
    fluid, lo, hi = _case("lumens")
    b = _random_rhs(fluid, False, seed=4)
    answers = []
    for captured in (True, False):
        solver = _solver(device, fluid, lo, hi, preconditioner=preconditioner)
        solver.rhs.assign(b)
        iterations = _captured_solve(solver) if captured else solver.solve()
        answers.append((iterations, solver.solution.numpy()))
    assert answers[0][0] == answers[1][0] > 0
    _assert_same(answers[0][1], answers[1][1], device)


def test_a_zero_right_hand_side_gives_zero_whatever_the_start(device):
    fluid, lo, hi = _case("lumens")
    solver = _solver(device, fluid, lo, hi)
    solver.solution.fill_(3.0)
    assert _captured_solve(solver) == 0
    assert not solver.solution.numpy().any()
    assert solver.residuals[-1] == 0.0


def test_the_iteration_cap_and_a_non_finite_residual_are_solver_errors(device):
    fluid, lo, hi = _case("lumens")
    as_int = lambda m: wp.array(m.astype(np.int32), dtype=wp.int32, device=device)  # noqa: E731
    solver = PressureSolver(Grid(fluid.shape, 1e-3), as_int(lo), as_int(hi), wp.float64, device, rtol=1e-10,
                            max_iterations=3, check_every=1, flags=wp.array(cell_flags(fluid), dtype=wp.uint8, device=device))
    solver.rhs.assign(_random_rhs(fluid, False, seed=5))
    with pytest.raises(SolverError, match="cap of 3 iterations"):
        _captured_solve(solver)
    b = _random_rhs(fluid, False, seed=5)
    b[7] = np.nan
    solver.rhs.assign(b)
    with pytest.raises(SolverError, match="not finite after 0 CG iterations"):
        solver.solve()


def test_a_device_readback_reads_a_copy_and_clears_the_device_array():
    """The solve log's and the flux sums' reader (``DeviceReadback``): each read gives the values a
    device write left (on the CPU through a view made once, so it must not be stale), as a copy that
    a later clear or write leaves alone; clear zeroes the array the device reads."""
    from zfwarp.config.device import DeviceReadback

    array = wp.array([1.5, -2.0, 3.25], dtype=wp.float64, device="cpu")
    values = DeviceReadback(array)
    first = values.read()
    array.fill_(7.0)
    second = values.read()
    values.clear()
    assert first.tolist() == [1.5, -2.0, 3.25] and second.tolist() == [7.0, 7.0, 7.0]
    assert array.numpy().tolist() == [0.0, 0.0, 0.0] and values.read().tolist() == [0.0, 0.0, 0.0]
