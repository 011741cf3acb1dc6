"""What a run writes while it goes (``python -m zfwarp.simulate``): the recorder of time-series rows,
leaflet positions and field snapshots, and the checkpointer of the whole state. Both read the
simulation's state through its host-side accessors; neither changes it."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..units import dyn_cm2_to_mmhg
from .checkpoint import write_checkpoint
from .snapshots import SnapshotRecorder
from .timeseries import TimeseriesWriter

# the time series; its first column is the key a resume cuts the rows after the checkpoint on
COLUMNS = ("step", "t_s", "p_v_mmhg", "p_ao_mmhg", "q_inlet_ml_s", "q_valve_ml_s", "q_outlet_ml_s", "cg_iterations",
           "max_speed_cm_s", "leaflet_kinetic_energy_erg")
EVENTS = ("sample", "structure", "fields", "checkpoint")  # what the recorder does every so many steps


def _every(interval_s: float, default_s: float | None, dt_s: float, fallback: int) -> int:
    """Steps between two events ``interval_s`` apart (``default_s`` when 0; ``fallback`` without either)."""
    seconds = interval_s or default_s
    return fallback if not seconds else max(1, int(round(seconds / dt_s)))


class Recorder:
    """Everything written while the run goes: time-series rows (appended to timeseries.h5), leaflet
    positions (structure.h5), field snapshots (fields.h5). With ``resumed`` (the checkpoint a run
    continues from) the files are reopened without what came after it, and its cadences are kept."""

    def __init__(self, sim, out: Path, steps: int, attrs: dict, resumed=None):
        scene, dt, cycle = sim.scene, sim.dt_s, sim.cycle_s
        self.sim = sim
        out_cfg = scene.output
        if resumed is None:
            self.every = {
                "sample": out_cfg.sample_every_steps or _every(0.0, cycle and cycle / 2000, dt, max(1, steps // 200)),
                "structure": _every(out_cfg.structure_every_s, cycle and cycle / 64, dt, max(1, steps // 16)),
                "fields": _every(out_cfg.fields_every_s, cycle and cycle / 16, dt, max(1, steps // 16)),
                "checkpoint": out_cfg.checkpoint_every_steps or _every(0.0, cycle and cycle / 16, dt, 10000)}
        else:  # the interrupted run's: the fallbacks above depend on --steps, which a resume may change
            self.every = {k: int(resumed.scalars[f"every_{k}"]) for k in EVENTS}
        after_s = None if resumed is None else resumed.scalars["time_s"]
        path = out / "timeseries.h5"
        self.series = (TimeseriesWriter(path, list(COLUMNS), attrs) if resumed is None
                       else TimeseriesWriter.resume(path, resumed.step))
        self.max_speed_cm_s = 0.0
        self.structure = self.leaflets = None
        model = sim.model
        attrs = {"scene": scene.name, "scene_hash": scene.hash}
        if sim.integrator is not None and hasattr(model, "point_kind"):
            from ..simulation import leaflet_tissue_volume_cm3
            from ..valve.model import KIND_LEAFLET

            self.leaflets = np.flatnonzero(model.point_kind == KIND_LEAFLET)
            thickness_cm = scene.valve.thickness_um * 1e-4 if scene.valve is not None else 0.0
            volume = leaflet_tissue_volume_cm3(model, thickness_cm) if thickness_cm > 0 else 0.0
            self.point_mass_g = scene.fluid.density_g_cm3 * volume / max(1, len(self.leaflets))
            self.structure = SnapshotRecorder(out / "structure.h5", {"positions_cm": (len(self.leaflets), 3)}, "f8",
                                              {"point_index": self.leaflets}, attrs, resume_after=after_s)
        self.fields_from_step = int(round(out_cfg.fields_from_s / dt))
        grid = sim.fluid.grid
        shapes = {"u_cm_s": grid.face_shape(0), "v_cm_s": grid.face_shape(1), "w_cm_s": grid.face_shape(2),
                  "p_dyn_cm2": grid.shape}
        if sim.integrator is not None:
            shapes["points_cm"] = (sim.structure.n_points, 3)
        self.fields = SnapshotRecorder(out / "fields.h5", shapes, "f4", None,
                                       {**attrs, "h_cm": grid.h_cm, "origin_cm": grid.origin_cm, "cells": grid.shape},
                                       resume_after=after_s)

    def after_step(self, n: int, record, speed: float | None) -> bool:
        """Record what is due at step n; True when a time-series row was written."""
        sim = self.sim
        if speed is not None:
            self.max_speed_cm_s = speed
        if self.structure is not None and n % self.every["structure"] == 0:
            self.structure.add(sim.time_s, positions_cm=sim.positions_numpy()[self.leaflets])
        if n % self.every["fields"] == 0 and n >= self.fields_from_step:
            self.fields.add(sim.time_s, **sim.state_arrays())
        if n % self.every["sample"]:
            return False
        kinetic = 0.0
        if self.leaflets is not None:
            u = sim.point_velocities_numpy()[self.leaflets]
            kinetic = 0.5 * self.point_mass_g * float(np.sum(u * u))
        row = (n, sim.time_s, dyn_cm2_to_mmhg(record.p_v_dyn_cm2), dyn_cm2_to_mmhg(record.p_ao_dyn_cm2),
               record.q_inlet_ml_s, record.q_valve_ml_s, record.q_outlet_ml_s, record.cg_iterations,
               self.max_speed_cm_s, kinetic)
        self.series.append(dict(zip(COLUMNS, row)))
        return True

    def state(self) -> dict[str, int]:
        """What a checkpoint keeps of the recorder (the files hold the rest; flush them first)."""
        return {f"every_{k}": v for k, v in self.every.items()}

    def flush(self) -> None:
        """Every row so far to the file (the snapshots are flushed as they are added): a checkpoint
        written after this never points past what the files hold."""
        self.series.flush()

    def close(self, stopped: str | None = None) -> None:
        """Flush and close the files; ``stopped`` (e.g. "unstable", "SIGTERM") says how the run ended."""
        if stopped:
            self.series.set_attrs({"stopped": stopped})
        self.series.close()
        for recorder in (self.structure, self.fields):
            if recorder is not None:
                recorder.close()


class Checkpointer:
    """Writes the run's checkpoints: the simulation's state, the recorder's cadences, the wall time
    and the steps resumed from so far (a resumed run adds its own time to the earlier parts')."""

    def __init__(self, sim, recorder: Recorder, out: Path, resumed):
        self.sim, self.recorder, self.out = sim, recorder, out
        self.wall_before_s = resumed.scalars["wall_time_s"] if resumed else 0.0
        self.resumed_from = [*resumed.arrays["resumed_from"].tolist(), resumed.step] if resumed else []
        self.started = time.perf_counter()

    def wall_time_s(self) -> float:
        """Seconds in the time loop over all parts of the run (steps lost to a kill, done twice, count
        once: the time after the last checkpoint of a killed part is not known)."""
        return self.wall_before_s + time.perf_counter() - self.started

    def write(self, step: int) -> Path:
        self.recorder.flush()
        state = {**self.sim.state_dict(), **self.recorder.state(), "wall_time_s": self.wall_time_s(),
                 "resumed_from": np.asarray(self.resumed_from, dtype=np.int64)}
        arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
        scalars = {k: v for k, v in state.items() if k not in arrays}
        scene = self.sim.scene
        return write_checkpoint(self.out, step, arrays, scalars, scene_hash=scene.hash,
                                keep=scene.output.checkpoint_keep)
