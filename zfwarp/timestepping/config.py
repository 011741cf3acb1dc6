"""Scene block ``[stability]``: when a run counts as unstable and is stopped."""

from __future__ import annotations

from dataclasses import dataclass

from zfwarp.config.parse import option


@dataclass(frozen=True)
class StabilityConfig:
    """Scene block ``[stability]``: when a run counts as unstable and is stopped (exit code 3)."""

    max_speed_cm_s: float = option(500.0, doc="the largest fluid speed a run may reach (cm/s); the shipped "
                                   "scenes' jets reach ~20", gt=0.0)
    check_every: int = option(10, doc="steps between checks (each reduces the velocity on the device)", ge=1)
