"""Stopping a run that has gone unstable, before a non-finite number reaches any output.

The explicit IB coupling has a time-step limit set by the stiffness of the structure and h; past
it the velocity grows by a large factor every step. ``StabilityMonitor.check`` looks every few
steps at the largest fluid speed and the point positions and raises InstabilityError (exit code 3)
naming the step, the time, the quantity, the value and a smaller time step to try.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import option
from .errors import InstabilityError


@dataclass(frozen=True)
class StabilityConfig:
    """Scene block ``[stability]``: when a run counts as unstable and is stopped (exit code 3)."""

    max_speed_cm_s: float = option(500.0, doc="largest fluid speed allowed (cm/s); the valve's jets reach ~20",
                                   gt=0.0)
    check_every: int = option(10, doc="steps between checks (each check reads the velocity back)", ge=1)


class StabilityMonitor:
    @classmethod
    def from_config(cls, cfg: StabilityConfig) -> "StabilityMonitor":
        return cls(cfg.max_speed_cm_s, cfg.check_every)

    def __init__(self, max_speed_cm_s: float, every: int = 10):
        self.max_speed_cm_s = max_speed_cm_s
        self.every = max(1, every)

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def check(self, step: int, time_s: float, dt_s: float, velocity, positions=None) -> float:
        """Raise InstabilityError if the state is bad; return the largest speed (cm/s) otherwise.

        ``velocity`` (the face components) and ``positions`` are device arrays, or host copies a
        caller already holds (then nothing is copied again)."""
        speed = max(float(np.abs(_host(q)).max()) for q in velocity)
        finite = math.isfinite(speed) and (positions is None or bool(np.isfinite(_host(positions)).all()))
        if not finite or speed > self.max_speed_cm_s:
            what = ("the velocity or the point positions are no longer finite" if not finite else
                    f"the largest speed {speed:.3g} cm/s exceeds the bound {self.max_speed_cm_s:.3g} cm/s")
            raise InstabilityError(f"unstable at step {step}, t = {time_s:.6g} s: {what}; the explicit coupling "
                                   f"is past its time-step limit, try dt = {dt_s / 2:.3g} s (half of {dt_s:.3g} s)")
        return speed


def _host(array) -> np.ndarray:
    return array if isinstance(array, np.ndarray) else array.numpy()
