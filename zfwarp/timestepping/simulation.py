"""The run loop: a model stepped to a stop time, with writers and callbacks, each on its schedule
(``schedules``): the stability check, the progress line, the checkpointer and the wall-time limit
among them.

    model = FSIModel.from_scene(scene, device="cpu")
    sim = Simulation(model, stop_time_s=0.32, callbacks=[Callback(report, TimeInterval(0.01))])
    sim.run()

After a run of steps the loop, in this order: checks the state where the stability monitor, or
anything on a schedule of steps, is due (before anything reads the device, so nothing non-finite
reaches an output); runs each writer, then each callback, that is due; then each writer that
``saves_state`` (the checkpointer) if it is due, the run has ended or a stop was asked for (SIGINT,
SIGTERM, or a callback's ``request_stop``, as the wall-time limit's); and stops where asked. Between
two stops the model runs the steps as it likes (captured outlet blocks, or one step after another),
since nothing reads the device there: a stop is at the next step anything is due at (the stability
check's every few steps among them), and what has no step of its own (``EveryStop``, a wall-time
schedule, a signal) is looked at there.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from zfwarp.config.errors import InstabilityError, Interrupted, SolverError
from zfwarp.timestepping.schedules import EveryStop
from zfwarp.timestepping.signals import StopRequest
from zfwarp.timestepping.stability import LastGoodState, StabilityMonitor


class WallTimeLimit(Interrupted):
    """A run stopped at its wall-time limit after writing a checkpoint (exit code 75, as sysexits'
    EX_TEMPFAIL: run the same command with --resume to go on)."""

    def __init__(self, message: str):
        super().__init__(message, 75)


class WallTimeStop:
    """A callback that stops the run once ``limit_s`` of wall time has passed since it started (a
    cluster job's limit): the checkpointer writes, then the run raises WallTimeLimit."""

    def __init__(self, limit_s: float):
        if not limit_s > 0:
            raise ValueError(f"WallTimeStop({limit_s}): expected a positive number of seconds")
        self.limit_s = float(limit_s)
        self.schedule = EveryStop()

    def __call__(self, sim) -> None:
        if time.perf_counter() - sim.started > self.limit_s and sim.step < sim.stop_step:
            limit = self.limit_s
            sim.request_stop("wall-time limit", lambda where: WallTimeLimit(
                f"stopped at the wall-time limit of {limit:g} s {where}"))


class Simulation:
    """Steps ``model`` (a ``FSIModel``) until ``stop_step`` or ``stop_time_s``.

    ``writers`` (``callbacks.Writer``s) and ``callbacks`` (``Callback``s): each has a ``schedule``
    and ``__call__(sim)``, run in the order given; a writer also has ``state()``, ``flush()``,
    ``unstable(sim)`` and ``close(stopped)``, and runs after the others, and also at the end and
    at a stop, where it ``saves_state`` (the checkpointer). A ``StabilityMonitor`` among the
    callbacks is the run's stability check (default: ``StabilityMonitor()``), run before anything
    else that is due; ``WallTimeStop`` among them stops the run at a wall-time limit."""

    def __init__(self, model, *, stop_step: int | None = None, stop_time_s: float | None = None, writers=(),
                 callbacks=()):
        if (stop_step is None) == (stop_time_s is None):
            raise ValueError("Simulation: give one of stop_step and stop_time_s")
        self.model = model
        self.stop_step = stop_step if stop_step is not None else model.steps_for(stop_time_s)
        self.writers = list(writers)
        monitors = [c for c in callbacks if isinstance(c, StabilityMonitor)]
        if len(monitors) > 1:
            raise ValueError("Simulation: expected at most one StabilityMonitor among the callbacks")
        self.monitor = monitors[0] if monitors else StabilityMonitor()
        self.callbacks = [c for c in callbacks if not isinstance(c, StabilityMonitor)]
        self.record = model.last  # the last step's StepRecord
        self.max_speed_cm_s = 0.0  # at the last stability check
        for item in (self.monitor, *self.writers, *self.callbacks):
            item.schedule.bind(model.dt_s)
        self.started = None  # the wall time (perf_counter) the run started at
        self.last_good = None  # the state at the last passed check (``stability.LastGoodState``)
        self._stop = None  # (why, the error to raise given where) of a callback's request_stop

    @property
    def step(self) -> int:
        return self.model.step_count

    @property
    def time_s(self) -> float:
        return self.model.time_s

    def request_stop(self, why: str, error: Callable[[str], Interrupted]) -> None:
        """Stop after the steps just taken, once the writers that save state have: ``why`` is what
        the writers' ``close`` is told, ``error(where)`` the Interrupted the run then raises."""
        self._stop = (why, error)

    def check_stability(self) -> float:
        """Check the state now (InstabilityError if it is bad) and keep it as the last good one;
        returns the largest fluid speed (cm/s)."""
        m = self.model
        self.max_speed_cm_s = self.monitor.check(m.step_count, m.time_s, m.dt_s, m.fluid.state.velocity,
                                                 m.integrator.structure.positions if m.integrator else None)
        self.last_good.capture(m.step_count, m.time_s)
        return self.max_speed_cm_s

    def _next_stop(self, n: int) -> int:
        """The next step after ``n`` at which something reads the device."""
        stops = [item.schedule.next_step(n) for item in (self.monitor, *self.writers, *self.callbacks)]
        return min([self.stop_step, *(s for s in stops if s is not None)])

    def run(self) -> None:
        """Step to ``stop_step``. Raises InstabilityError when the state goes bad or a solve fails
        (after each writer's ``unstable``), or Interrupted on SIGINT, SIGTERM or a requested stop
        (after the writers that save state have written)."""
        model = self.model
        self.last_good = LastGoodState(model)  # on the device; read back only if the run fails
        self.last_good.capture(model.step_count, model.time_s)
        self.started = time.perf_counter()
        self._stop = None
        stopped = None
        signals = StopRequest() if threading.current_thread() is threading.main_thread() else _NoSignals()
        saving = [w for w in self.writers if getattr(w, "saves_state", False)]
        looking = [w for w in self.writers if w not in saving]
        try:
            with signals as stop:
                n = model.step_count
                while n < self.stop_step:
                    stop_at = self._next_stop(n)
                    try:
                        # to the stop in one go: what is due is looked for only there, and between
                        # stops the host's part of a step is only the model's own
                        while n < stop_at:
                            records = model.advance(stop_at - n)
                            n += len(records)
                    except SolverError as err:
                        raise InstabilityError(f"unstable at step {model.step_count}, t = {model.time_s:.6g} s: "
                                               f"{err}") from None
                    self.record = records[-1]
                    due = [item for item in (*looking, *self.callbacks) if item.schedule.due(n)]
                    # what is due at every stop (the progress line) only looks: it asks for no check
                    reads = any(not isinstance(item.schedule, EveryStop) for item in due)
                    if reads or self.monitor.schedule.due(n) or n == self.stop_step:
                        self.check_stability()
                    for item in due:
                        item(self)
                    paths = [w(self) for w in saving
                             if w.schedule.due(n) or n == self.stop_step or stop.requested or self._stop]
                    where = f"at step {n}, t = {model.time_s:.6g} s" + _wrote(paths)
                    if stop.requested:
                        stopped = stop.name
                        raise stop.error(where)
                    if self._stop is not None:
                        stopped, error = self._stop
                        raise error(where)
        except InstabilityError:
            stopped = "unstable"
            for writer in self.writers:
                writer.unstable(self)
            raise
        finally:
            for writer in self.writers:
                writer.close(stopped)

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


def _wrote(paths) -> str:
    written = [str(p) for p in paths if p is not None]
    return f"; wrote {', '.join(written)}: continue with --resume" if written else ""
