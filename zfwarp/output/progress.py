"""A run's progress: a tqdm bar on a terminal; elsewhere (a batch job's log, a pipe) a line of the
``zfwarp`` logger (INFO) every ``every_s`` seconds of wall time, so that logs do not fill with
redrawn bars and a run log keeps the lines."""

from __future__ import annotations

import logging
import sys
import time

from tqdm import tqdm

from zfwarp.config.units import ML_PER_UL, dyn_cm2_to_mmhg
from zfwarp.timestepping.callbacks import Writer
from zfwarp.timestepping.schedules import EveryStop

LOG = logging.getLogger("zfwarp")


def _state(sim) -> str:
    r = sim.record
    return (f"t={sim.model.time_s * 1e3:.2f} ms P_V={dyn_cm2_to_mmhg(r.p_v_dyn_cm2):.3f} "
            f"P_Ao={dyn_cm2_to_mmhg(r.p_ao_dyn_cm2):.3f} mmHg Q={r.q_plane_ml_s / ML_PER_UL:.3g} ul/s")


class Progress(Writer):
    """A writer at every stop of the run loop (``EveryStop``) that draws the bar or logs the line;
    ``close()`` at the end. ``terminal``: draw the bar on ``stream`` (default: where ``stream`` is a
    terminal); False gives the lines instead."""

    schedule = EveryStop()

    def __init__(self, total_steps: int, initial_step: int = 0, stream=None, every_s: float = 30.0,
                 terminal: bool | None = None):
        self.stream = stream or sys.stderr
        self.total, self.every_s = total_steps, every_s
        self.terminal = self.stream.isatty() if terminal is None else terminal
        self._bar = None
        self._start_step, self._started = initial_step, time.perf_counter()
        self._shown_step = initial_step
        self._last = self._started
        if self.terminal:
            self._bar = tqdm(total=total_steps, initial=initial_step, unit="step", dynamic_ncols=True,
                             file=self.stream)

    def __call__(self, sim) -> None:
        steps, self._shown_step = sim.model.step_count - self._shown_step, sim.model.step_count
        if self._bar is not None:
            self._bar.update(steps)
            self._bar.set_postfix_str(_state(sim), refresh=False)
            return
        now = time.perf_counter()
        if now - self._last >= self.every_s:
            self._last = now
            n = sim.model.step_count
            ms = 1e3 * (now - self._started) / max(1, n - self._start_step)
            LOG.info("step %d/%d (%.0f%%), %.3g ms/step, %.1f min left, %s", n, self.total, 100 * n / self.total,
                     ms, ms * (self.total - n) / 6e4, _state(sim))

    def close(self, stopped: str | None = None) -> None:
        if self._bar is not None:
            self._bar.close()
