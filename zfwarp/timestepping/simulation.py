"""The run loop: a model stepped to a stop time, with writers, callbacks, a stability check, a
progress line and checkpoints, each on its schedule (``schedules``).

    model = FSIModel(scene, "cpu", structure)
    sim = Simulation(model, stop_time_s=0.32, callbacks=[Callback(report, TimeInterval(0.01))])
    sim.run()

After step n the loop, in this order: checks the state (the stability monitor's schedule, and
before anything reads the device, so nothing non-finite reaches an output); runs each writer, then
each callback, that is due; after a run of steps, updates the progress and writes a checkpoint if
one is due, the run has ended, a stop was asked for (SIGINT, SIGTERM) or the wall-time limit has
passed. Between two such steps the model runs as many steps as it likes at once (captured outlet
blocks), since nothing reads the device there.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

from zfwarp.config.errors import InstabilityError, Interrupted, SolverError
from zfwarp.output.signals import StopRequest
from zfwarp.timestepping.schedules import IterationInterval
from zfwarp.timestepping.stability import LastGoodState, StabilityMonitor


class WallTimeLimit(Interrupted):
    """A run stopped at its wall-time limit after writing a checkpoint (exit code 75, as sysexits'
    EX_TEMPFAIL: run the same command with --resume to go on)."""

    def __init__(self, message: str):
        super().__init__(message, 75)


class Simulation:
    """Steps ``model`` (a ``FSIModel``) until ``stop_step`` or ``stop_time_s``.

    ``writers`` (``callbacks.Writer``s) and ``callbacks`` (``Callback``s): each has a ``schedule``
    and ``__call__(sim)``, run in the order given; a writer also has ``state()``, ``flush()`` and
    ``close(stopped)``. ``checkpointer``: an ``output.writers.Checkpointer``, or None for no
    checkpoints. ``stability``: a StabilityMonitor (default: the scene's [stability]); ``out``: where
    a failed run writes ``last_good_state.h5`` (None: nowhere). ``progress``: an object with
    ``update(sim, steps)`` and ``close()``, or None. ``wall_time_limit_s``: stop with a checkpoint
    once this much wall time has passed (a cluster job's limit)."""

    def __init__(self, model, *, stop_step: int | None = None, stop_time_s: float | None = None, writers=(),
                 callbacks=(), checkpointer=None, stability: StabilityMonitor | None = None,
                 out: Path | None = None, progress=None, wall_time_limit_s: float | None = None):
        if (stop_step is None) == (stop_time_s is None):
            raise ValueError("Simulation: give one of stop_step and stop_time_s")
        self.model = model
        self.stop_step = stop_step if stop_step is not None else model.steps_for(stop_time_s)
        self.writers, self.callbacks = list(writers), list(callbacks)
        self.checkpointer = checkpointer
        self.monitor = stability or StabilityMonitor.from_config(model.scene.stability)
        self.monitor_schedule = IterationInterval(self.monitor.every)
        self.out = out
        self.progress = progress
        self.wall_time_limit_s = wall_time_limit_s
        self.record = model.last  # the last step's StepRecord
        self.max_speed_cm_s = 0.0  # at the last stability check
        for item in (*self.writers, *self.callbacks, *([checkpointer] if checkpointer else [])):
            item.schedule.bind(model.dt_s)
        self._last_good = None

    @property
    def step(self) -> int:
        return self.model.step_count

    @property
    def time_s(self) -> float:
        return self.model.time_s

    def check_stability(self) -> float:
        """Check the state now (InstabilityError if it is bad) and keep it as the last good one;
        returns the largest fluid speed (cm/s)."""
        m = self.model
        self.max_speed_cm_s = self.monitor.check(m.step_count, m.time_s, m.dt_s, m.fluid.state.velocity,
                                                 m.integrator.structure.positions if m.integrator else None)
        self._last_good.capture(m.step_count, m.time_s)
        return self.max_speed_cm_s

    def _next_stop(self, n: int) -> int:
        """The next step after ``n`` at which something reads the device."""
        schedules = [self.monitor_schedule, *(item.schedule for item in (*self.writers, *self.callbacks))]
        if self.checkpointer is not None:
            schedules.append(self.checkpointer.schedule)
        stops = [s.next_step(n) for s in schedules]
        return min([self.stop_step, *(s for s in stops if s is not None)])

    def run(self) -> None:
        """Step to ``stop_step``. Raises InstabilityError when the state goes bad or a solve fails
        (after writing the last good state where ``out`` is given), or Interrupted on SIGINT, SIGTERM
        or the wall-time limit (after writing a checkpoint where there is a checkpointer)."""
        model = self.model
        self._last_good = LastGoodState(model)  # on the device; read back only if the run fails
        self._last_good.capture(model.step_count, model.time_s)
        started = time.perf_counter()
        stopped = None
        signals = StopRequest() if threading.current_thread() is threading.main_thread() else _NoSignals()
        try:
            with signals as stop:
                n = model.step_count
                while n < self.stop_step:
                    path = None
                    try:
                        records = model.advance(self._next_stop(n) - n)
                    except SolverError as err:
                        raise InstabilityError(f"unstable at step {model.step_count}, t = {model.time_s:.6g} s: "
                                               f"{err}") from None
                    n += len(records)
                    self.record = records[-1]
                    self._after_step(n)
                    if self.progress is not None:
                        self.progress.update(self, len(records))
                    late = self.wall_time_limit_s is not None and time.perf_counter() - started > self.wall_time_limit_s
                    if self.checkpointer is not None and (self.checkpointer.schedule.due(n) or n == self.stop_step
                                                          or stop.requested or late):
                        path = self.checkpointer(self)
                    if stop.requested:
                        stopped = stop.name
                        raise stop.error(f"at step {n}, t = {model.time_s:.6g} s" + _wrote(path))
                    if late and n < self.stop_step:
                        stopped = "wall-time limit"
                        raise WallTimeLimit(f"stopped at the wall-time limit of {self.wall_time_limit_s:g} s at step "
                                            f"{n}, t = {model.time_s:.6g} s" + _wrote(path))
        except InstabilityError:
            stopped = "unstable"
            if self.out is not None:
                # what was computed up to the last good check is kept (every time-series row is at a check)
                self._last_good.write(self.out / "last_good_state.h5", model.scene.hash)
                print(f"wrote the last good state (step {self._last_good.step}) to {self.out}/last_good_state.h5 "
                      f"and the time series up to it to {self.out}/timeseries.h5", file=sys.stderr)
            raise
        finally:
            if self.progress is not None:
                self.progress.close()
            for writer in self.writers:
                writer.close(stopped)

    def _after_step(self, n: int) -> None:
        """What is due after step ``n`` (the loop stops there whenever anything is)."""
        due = [item for item in (*self.writers, *self.callbacks) if item.schedule.due(n)]
        if due or self.monitor_schedule.due(n) or n == self.stop_step:
            self.check_stability()
        for item in due:
            item(self)

    def writer_state(self) -> dict:
        """What a checkpoint keeps of the writers (their files hold the rest; flushed first)."""
        state = {}
        for writer in self.writers:
            writer.flush()
            state.update(writer.state())
        return state


class _NoSignals:
    """StopRequest's interface off the main thread (Python lets only the main thread take signals)."""

    requested = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _wrote(path) -> str:
    return f"; wrote {path}: continue with --resume" if path is not None else ""
