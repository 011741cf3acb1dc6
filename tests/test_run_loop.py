"""The run loop (``zfwarp.timestepping.Simulation``): schedules, user callbacks, the wall-time limit
and the public API, on the small ring scene of test_stability."""

from __future__ import annotations

import numpy as np
import pytest
from test_stability import _ring, _ring_simulation

import zfwarp
from zfwarp.config.errors import Interrupted
from zfwarp.timestepping import Callback, IterationInterval, Simulation, TimeInterval, WallTimeInterval
from zfwarp.timestepping.schedules import EveryStop
from zfwarp.timestepping.simulation import WallTimeLimit, WallTimeStop
from zfwarp.timestepping.stability import StabilityMonitor


def test_schedules_say_when_they_are_due_and_when_next():
    every = IterationInterval(4)
    assert [n for n in range(1, 13) if every.due(n)] == [4, 8, 12]
    assert (every.next_step(0), every.next_step(4), every.next_step(5)) == (4, 8, 8)
    seconds = TimeInterval(1.0e-5).bind(2.0e-6)  # 5 steps of 2 us
    assert seconds.steps == 5 and seconds.next_step(7) == 10
    assert TimeInterval(1.0e-7).bind(2.0e-6).steps == 1  # never less than a step
    wall = WallTimeInterval(3600.0).bind(2.0e-6)
    assert not wall.due(10) and wall.next_step(10) is None
    for bad in (lambda: IterationInterval(0), lambda: TimeInterval(0.0), lambda: WallTimeInterval(-1.0)):
        with pytest.raises(ValueError):
            bad()


def test_a_callback_runs_on_its_schedule_with_the_state_of_its_step(tmp_path):
    """Two callbacks, every 3 steps and every 1e-5 s (5 steps): each sees the step it is due at, and
    the model's state then is that of a model stepped one step at a time to the same step."""
    seen = {"steps": [], "times": [], "w": {}}

    def by_steps(sim):
        seen["steps"].append(sim.step)
        seen["w"][sim.step] = sim.model.fluid.state.velocity[2].numpy().copy()

    def by_time(sim):
        seen["times"].append(round(sim.time_s / 2.0e-6))

    scene, model = _ring(tmp_path, bound=1e4)
    sim = Simulation(model, stop_step=20, callbacks=[StabilityMonitor.from_scene(scene),
                                                     Callback(by_steps, IterationInterval(3)),
                                                     Callback(by_time, TimeInterval(1.0e-5))])
    sim.run()
    assert seen["steps"] == [3, 6, 9, 12, 15, 18] and seen["times"] == [5, 10, 15, 20]
    assert model.step_count == 20
    (tmp_path / "reference").mkdir()
    reference = _ring_simulation(tmp_path / "reference", bound=1e4)
    for n in range(1, 19):
        reference.step()
        if n in seen["w"]:
            np.testing.assert_array_equal(seen["w"][n], reference.fluid.state.velocity[2].numpy(), err_msg=str(n))


def test_the_loop_runs_to_the_next_stop_and_looks_only_there(tmp_path):
    """Checks every 5 steps and a callback every 7 (the ring's outlet advances every step): the model
    is stepped to each stop in one go, so what is due at every stop (``EveryStop``) runs only at the
    stops, 5, 7, 10, 14, 15, 20, 21 and the end, 23, not after every step."""
    seen = []
    scene, model = _ring(tmp_path, bound=1e4)
    assert model.outlet_every_steps == 1
    sim = Simulation(model, stop_step=23, callbacks=[StabilityMonitor(1e4, every=5),
                                                     Callback(lambda s: None, IterationInterval(7)),
                                                     Callback(lambda s: seen.append(s.step), EveryStop())])
    sim.run()
    assert seen == [5, 7, 10, 14, 15, 20, 21, 23]
    assert sim.record == model.last and model.step_count == 23


def test_the_wall_time_limit_stops_with_a_checkpoint_that_resumes(tmp_path):
    """A limit already passed after the first step: the run stops there with a checkpoint and exit
    code 75; a second Simulation from that checkpoint's state ends where an uninterrupted one does."""
    from zfwarp.output.checkpoint import read_checkpoint
    from zfwarp.output.writers import scene_writers

    for part in "abc":
        (tmp_path / part).mkdir()
    scene, model = _ring(tmp_path / "a", bound=1e4)
    monitor = StabilityMonitor.from_scene(scene)
    writers = scene_writers(scene, model, tmp_path / "a", 12)
    with pytest.raises(WallTimeLimit) as err:
        Simulation(model, stop_step=12, writers=writers, callbacks=[monitor, WallTimeStop(1e-9)]).run()
    assert isinstance(err.value, Interrupted) and err.value.exit_code == 75
    assert "wall-time limit" in str(err.value) and "--resume" in str(err.value)
    saved = read_checkpoint(sorted((tmp_path / "a").glob("checkpoint_*.h5"))[-1])
    assert saved.step == model.step_count < 12
    resumed = _ring_simulation(tmp_path / "b", bound=1e4)
    resumed.load_state_dict({**saved.arrays, **saved.scalars})
    Simulation(resumed, stop_step=12, callbacks=[monitor]).run()
    straight = _ring_simulation(tmp_path / "c", bound=1e4)
    Simulation(straight, stop_step=12, callbacks=[monitor]).run()
    for name, a in straight.state_arrays().items():
        np.testing.assert_array_equal(resumed.state_arrays()[name], a, err_msg=name)


def test_the_api_names_what_a_script_needs():
    for name in ("load_scene", "FSIModel", "Simulation", "Callback", "TimeInterval", "scene_structure",
                 "scene_writers"):
        assert getattr(zfwarp, name) is not None
    with pytest.raises(AttributeError):
        zfwarp.no_such_name
    with pytest.raises(ValueError, match="one of stop_step and stop_time_s"):
        Simulation(object())
