"""Stopping a run that has gone unstable, before a non-finite number reaches any output.

The explicit IB coupling has a time-step limit set by the stiffness of the structure and h; past
it the velocity grows by a large factor every step. ``StabilityMonitor.check`` looks every few
steps at the largest fluid speed and the point positions and raises InstabilityError (exit code 3)
naming the step, the time, the quantity, the value and a smaller time step to try. Given device
arrays it reduces them on the device (``kernels/arrays.py``) and reads back three numbers, not the
state. ``LastGoodState`` keeps a device copy of the state at the last passed check, copied to the
host only when a run fails (``output.writers.LastGoodStateWriter`` writes it, last_good_state.h5).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from zfwarp.config.device import host_float64
from zfwarp.config.errors import InstabilityError
from zfwarp.kernels import arrays as k
from zfwarp.timestepping.config import StabilityConfig
from zfwarp.timestepping.schedules import IterationInterval


class StabilityMonitor:
    """The run's stability check, on its ``schedule`` (every ``every`` steps; the run loop checks at
    every other stop too); among ``Simulation``'s callbacks, it replaces the default one."""

    @classmethod
    def from_config(cls, cfg: StabilityConfig) -> "StabilityMonitor":
        return cls(cfg.max_speed_cm_s, cfg.check_every)

    @classmethod
    def from_scene(cls, scene) -> "StabilityMonitor":
        """The check of the scene's [stability] block."""
        return cls.from_config(scene.stability)

    def __init__(self, max_speed_cm_s: float = StabilityConfig.max_speed_cm_s,
                 every: int = StabilityConfig.check_every):
        self.max_speed_cm_s = max_speed_cm_s
        self.every = max(1, every)
        self.schedule = IterationInterval(self.every)
        self._reductions = {}  # the DeviceReduction of each set of arrays checked, by their identity

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def check(self, step: int, time_s: float, dt_s: float, velocity, positions=None) -> float:
        """Raise InstabilityError if the state is bad; return the largest speed (cm/s) otherwise.

        ``velocity`` (the face components) and ``positions`` are device arrays (wp.array: reduced on
        their device, three numbers read back) or host copies a caller already holds (numpy)."""
        velocity = tuple(velocity)
        if all(isinstance(q, wp.array) for q in velocity) and (positions is None or isinstance(positions, wp.array)):
            speed, bad_velocity, bad_points = self._reduction(velocity, positions)()
            finite = bad_velocity == 0 and bad_points == 0
        else:
            # np.max, not Python's max: that one drops a NaN which is not first (a NaN in v alone passed)
            speed = float(np.max([np.abs(_host(q)).max() for q in velocity]))
            finite = math.isfinite(speed) and (positions is None or bool(np.isfinite(_host(positions)).all()))
        if not finite or speed > self.max_speed_cm_s:
            what = ("the velocity or the point positions are no longer finite" if not finite else
                    f"the largest speed {speed:.3g} cm/s exceeds the bound {self.max_speed_cm_s:.3g} cm/s")
            raise InstabilityError(f"unstable at step {step}, t = {time_s:.6g} s: {what}; the explicit coupling "
                                   f"is past its time-step limit, try dt = {dt_s / 2:.3g} s (half of {dt_s:.3g} s)")
        return speed

    def _reduction(self, velocity, positions) -> DeviceReduction:
        key = tuple(id(a) for a in (*velocity, positions))
        reduction = self._reductions.get(key)
        if reduction is None:
            if len(self._reductions) >= 8:  # arrays made for one check each (tests): don't keep them all
                self._reductions.clear()
            reduction = self._reductions[key] = DeviceReduction(velocity, positions)
        return reduction


class DeviceReduction:
    """The largest finite |value| of a set of face arrays and the number of non-finite entries in them
    and in the point positions, reduced on their device into three float64 numbers (one launch an
    array, recorded once and replayed; the arrays are kept, so the recorded pointers stay valid)."""

    def __init__(self, velocity, positions=None):
        self.arrays = (*velocity, positions)
        device = velocity[0].device
        self.stats = wp.zeros(3, dtype=wp.float64, device=device)  # [max |u|, non-finite u, non-finite points]
        self._launches = []
        for q in velocity:
            q3 = q if q.ndim == 3 else q.reshape((1, 1, q.size))
            self._launches.append(wp.launch(k.max_abs_3d, dim=(q3.shape[0], q3.shape[2]), inputs=[q3, self.stats, 0],
                                            device=device, record_cmd=True))
        if positions is not None:
            self._launches.append(wp.launch(k.count_nonfinite, dim=positions.shape[0],
                                            inputs=[positions, self.stats, 2], device=device, record_cmd=True))

    def __call__(self) -> tuple[float, int, int]:
        """(largest finite |value|, non-finite values, non-finite points) of the arrays now."""
        self.stats.zero_()
        for launch in self._launches:
            launch.launch()
        largest, bad_values, bad_points = self.stats.numpy().tolist()  # the only read back
        return largest, int(bad_values), int(bad_points)


class LastGoodState:
    """The simulation's state at the last passed check, kept on its device.

    ``capture`` copies the arrays device to device into arrays made once (no host copy a check);
    ``host_arrays`` gives what ``Simulation.state_arrays`` gave at that step (float64 numpy arrays,
    the same names), read back only when a run has failed and ``write`` puts it on disk."""

    def __init__(self, sim):
        self._sim = sim
        self._copies = {name: wp.empty_like(a) for name, a in sim.state_device_arrays().items()}
        self.step: int | None = None
        self.time_s: float | None = None

    def capture(self, step: int, time_s: float) -> None:
        for name, a in self._sim.state_device_arrays().items():
            wp.copy(self._copies[name], a)
        self.step, self.time_s = step, time_s

    def host_arrays(self) -> dict[str, np.ndarray]:
        return host_float64(self._copies)


def _host(array) -> np.ndarray:
    return array if isinstance(array, np.ndarray) else array.numpy()
