"""The captured step and the captured outlet block of a model: device work recorded once and
replayed (a CUDA graph on the GPU, Warp's recorded launches on the CPU), bit for bit the same as
launching it again on the CPU; on CUDA to the rounding of its float atomic sums, whose order varies
from one launch to the next anyway (~1e-13 relative in float64).

A captured step replays one step's device work; the lumen pressures are device values the host
sets before each replay. A captured block replays ``k`` steps: each step's pair of lumen pressures
is copied from a row of one device table (written once a block) into the fluid's lumen pressures
before its step, so the host's part of a block is one write and one launch.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import warp as wp

from zfwarp.config.device import HostValues
from zfwarp.kernels import arrays


class StepGraphs:
    """Captures ``enqueue(dt_s)`` once as a step and once as a block of ``block_steps`` steps."""

    def __init__(self, enqueue: Callable[[float], None], lumen_pressure: wp.array, block_steps: int, device: str):
        self._enqueue = enqueue
        self._lumen_pressure = lumen_pressure
        self.block_steps = block_steps
        self.device = device
        self._step = self._block = None
        self._pressures = wp.zeros((block_steps, 2), dtype=lumen_pressure.dtype, device=device)
        self._pressure_values = HostValues(self._pressures.flatten())

    @property
    def step_graph(self):
        """The captured step (None before the first replay), for profiling its replay alone."""
        return self._step

    @property
    def block_graph(self):
        """The captured block (None before the first), for profiling."""
        return self._block

    def step(self, dt_s: float) -> None:
        """One step's device work, captured the first time."""
        if self._step is None:
            with wp.ScopedCapture(device=self.device) as capture:
                self._enqueue(dt_s)
            self._step = capture.graph
        wp.capture_launch(self._step)

    def block(self, dt_s: float, pressures: Sequence[tuple[float, float]]) -> None:
        """``block_steps`` steps' device work with the (inlet, outlet) pressures of each, captured the
        first time."""
        self._pressure_values.write(np.asarray(pressures, dtype=np.float64).ravel())
        if self._block is None:
            with wp.ScopedCapture(device=self.device) as capture:
                for row in range(self.block_steps):
                    wp.launch(arrays.copy_row, dim=2, inputs=[self._pressures, row, self._lumen_pressure],
                              device=self.device)
                    self._enqueue(dt_s)
            self._block = capture.graph
        wp.capture_launch(self._block)

    def reset(self) -> None:
        """Forget the captures (they hold the step count's advection weights of when they were made)."""
        self._step = self._block = None
