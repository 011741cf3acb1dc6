"""User code that runs during a run, on a schedule.

    def report(sim):
        print(sim.model.time_s, sim.record.q_plane_ml_s)

    Simulation(model, stop_time_s=0.32, callbacks=[Callback(report, TimeInterval(0.01))]).run()

A callback receives the ``Simulation``; when it runs, the device holds the state of the step just
taken (the loop stops its captured blocks there), so it may read any array of ``sim.model``. It
should not change the state: that is the model's job.
"""

from __future__ import annotations

from collections.abc import Callable


class Callback:
    """``func(sim)`` after every step at which ``schedule`` is due."""

    def __init__(self, func: Callable, schedule, name: str | None = None):
        self.func = func
        self.schedule = schedule
        self.name = name or getattr(func, "__name__", "callback")

    def __call__(self, sim) -> None:
        self.func(sim)

    def __repr__(self) -> str:
        return f"Callback({self.name}, {self.schedule!r})"


class Writer:
    """What the run loop expects of a writer: a ``schedule`` and ``__call__(sim)``, plus ``state()``
    (numbers a checkpoint keeps to resume it), ``flush()`` (before a checkpoint), ``unstable(sim)``
    (the run has gone unstable: ``sim.last_good`` holds the state of its last passed check) and
    ``close(stopped)`` (at the end; ``stopped`` says how the run ended, None if it finished), which
    do nothing unless a writer needs them. A writer that ``saves_state`` (a checkpointer) runs after
    the others, and also at the run's end and whenever it is stopped, before it stops."""

    schedule = None
    saves_state = False

    def __call__(self, sim) -> None:
        raise NotImplementedError

    def state(self) -> dict:
        return {}

    def flush(self) -> None:
        pass

    def unstable(self, sim) -> None:
        pass

    def close(self, stopped: str | None = None) -> None:
        pass
