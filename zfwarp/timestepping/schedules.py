"""When something happens during a run: every N steps, every T seconds of simulated time, every T
seconds of wall time, or at every stop of the loop. One idea for the writers, the checkpoints, the
stability check, the progress line, the wall-time limit and user callbacks.

A schedule is bound to the run's time step once (``bind``) and then answers two questions: is it
due after step ``n`` (``due``), and at which step is it next due (``next_step``), so that the run
loop can stop the device there and run the steps in between as captured blocks. A wall-time
schedule, and ``EveryStop``, have no next step: they are looked at whenever the loop has stopped
anyway.
"""

from __future__ import annotations

import time


class IterationInterval:
    """Due after every ``steps``-th step (step counts from the run's start, as checkpoints do)."""

    def __init__(self, steps: int):
        if int(steps) < 1:
            raise ValueError(f"IterationInterval({steps}): expected a positive number of steps")
        self.steps = int(steps)

    def bind(self, dt_s: float) -> "IterationInterval":
        return self

    def due(self, step: int) -> bool:
        return step % self.steps == 0

    def next_step(self, step: int) -> int:
        return (step // self.steps + 1) * self.steps

    def __repr__(self) -> str:
        return f"IterationInterval({self.steps})"


class TimeInterval(IterationInterval):
    """Due every ``interval_s`` of simulated time, rounded to whole steps (at least one)."""

    def __init__(self, interval_s: float):
        if not interval_s > 0:
            raise ValueError(f"TimeInterval({interval_s}): expected a positive interval in seconds")
        self.interval_s = float(interval_s)
        self.steps = None

    def bind(self, dt_s: float) -> "TimeInterval":
        self.steps = max(1, int(round(self.interval_s / dt_s)))
        return self

    def __repr__(self) -> str:
        return f"TimeInterval({self.interval_s:g} s)"


class EveryStop:
    """Due whenever the run loop stops the device (every check, sample or snapshot, and the end):
    for what only looks, as the progress line and the wall-time limit do. It has no step of its own."""

    def bind(self, dt_s: float) -> "EveryStop":
        return self

    def due(self, step: int) -> bool:
        return True

    def next_step(self, step: int) -> None:
        return None

    def __repr__(self) -> str:
        return "EveryStop()"


class WallTimeInterval:
    """Due once ``interval_s`` of wall time has passed since it was last due (or bound)."""

    def __init__(self, interval_s: float):
        if not interval_s > 0:
            raise ValueError(f"WallTimeInterval({interval_s}): expected a positive interval in seconds")
        self.interval_s = float(interval_s)
        self._last = time.perf_counter()

    def bind(self, dt_s: float) -> "WallTimeInterval":
        self._last = time.perf_counter()
        return self

    def due(self, step: int) -> bool:
        now = time.perf_counter()
        if now - self._last < self.interval_s:
            return False
        self._last = now
        return True

    def next_step(self, step: int) -> None:
        return None

    def __repr__(self) -> str:
        return f"WallTimeInterval({self.interval_s:g} s)"
