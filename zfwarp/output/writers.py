"""What a run writes while it goes, each on its schedule: time-series rows (timeseries.h5), leaflet
positions (structure.h5), field snapshots (fields.h5) and checkpoints of the whole state. Each is a
writer of ``timestepping.Simulation``: it reads the model through its host-side accessors and never
changes it. ``scene_writers`` makes the ones a scene's [output] block asks for."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from zfwarp.config.units import dyn_cm2_to_mmhg
from zfwarp.output import write_state
from zfwarp.output.checkpoint import write_checkpoint
from zfwarp.output.labels import Variable, component_coordinate
from zfwarp.output.snapshots import SnapshotRecorder
from zfwarp.output.summary import series_attrs
from zfwarp.output.timeseries import TimeseriesWriter
from zfwarp.output.xdmf import StructureCells, XdmfFields
from zfwarp.structure.leaflets import KIND_LEAFLET, is_valve, leaflet_tissue_volume_cm3
from zfwarp.timestepping.callbacks import Writer
from zfwarp.timestepping.schedules import IterationInterval, TimeInterval

# the time series, each column with what it is; its first column is the key a resume cuts the rows
# after the checkpoint on
COLUMNS = {"step": "time step", "t_s": "time", "p_v_mmhg": "ventricular (inlet) pressure P_V",
           "p_ao_mmhg": "aortic (outlet) pressure P_Ao", "q_inlet_ml_s": "flow rate through the inlet",
           "q_valve_ml_s": "flow rate through the valve (annulus plane)",
           "q_outlet_ml_s": "flow rate through the outlet",
           "cg_iterations": "pressure solver iterations of the step", "max_speed_cm_s": "largest fluid speed",
           "leaflet_kinetic_energy_erg": "kinetic energy of the leaflet points"}
EVENTS = ("sample", "structure", "fields", "checkpoint")  # the writers' cadences, as a checkpoint keeps them
MIN_FIELD_SNAPSHOTS = 4  # a run of the default cadence, however short, has at least these
MIN_STRUCTURE_SNAPSHOTS = 16  # and these leaflet snapshots (small: positions only), for its mechanics


def scene_cadences(scene, model, steps: int) -> dict[str, int]:
    """Steps between two events of each writer, from the scene's [output] (0 there: ~2000 rows,
    64 leaflet snapshots, 16 field snapshots and 16 checkpoints a cycle; without a cycle, fractions
    of the run's ``steps``). Field snapshots by default are also at least MIN_FIELD_SNAPSHOTS from
    ``fields_from_s`` to the run's end, and leaflet snapshots at least MIN_STRUCTURE_SNAPSHOTS, so a
    run shorter than a cycle has some."""
    out, dt, cycle = scene.output, model.dt_s, model.cycle_s

    def every(interval_s: float, default_s: float | None, fallback: int) -> int:
        seconds = interval_s or default_s
        return TimeInterval(seconds).bind(dt).steps if seconds else fallback

    fields = every(out.fields_every_s, cycle and cycle / 16, max(1, steps // 16))
    if not out.fields_every_s:
        fields = min(fields, max(1, (steps - first_step(out.fields_from_s, dt)) // MIN_FIELD_SNAPSHOTS))
    structure = every(out.structure_every_s, cycle and cycle / 64, max(1, steps // 16))
    if not out.structure_every_s:
        structure = min(structure, max(1, steps // MIN_STRUCTURE_SNAPSHOTS))
    return {"sample": out.sample_every_steps or every(0.0, cycle and cycle / 2000, max(1, steps // 200)),
            "structure": structure,
            "fields": fields,
            "checkpoint": out.checkpoint_every_steps or every(0.0, cycle and cycle / 16, 10000)}


def first_step(from_s: float, dt_s: float) -> int:
    """The first step a field snapshot may be at: [output] fields_from_s in steps."""
    return int(round(from_s / dt_s))


class AndAtStep(IterationInterval):
    """Due every ``steps`` steps and at step ``last`` (a run's end, so its final state is saved)."""

    def __init__(self, steps: int, last: int):
        super().__init__(steps)
        self.last = int(last)

    def due(self, step: int) -> bool:
        return super().due(step) or step == self.last

    def next_step(self, step: int) -> int:
        regular = super().next_step(step)
        return min(regular, self.last) if step < self.last else regular

    def __repr__(self) -> str:
        return f"AndAtStep({self.steps}, {self.last})"


class TimeSeriesRecorder(Writer):
    """A row of COLUMNS every ``schedule``: the step's pressures, fluxes and CG iterations, the speed
    at the stability check and the leaflets' kinetic energy."""

    def __init__(self, model, path: Path, schedule, attrs: dict, resume_step: int | None = None,
                 leaflet_thickness_cm: float = 0.0):
        """``leaflet_thickness_cm``: a valve's leaflet thickness, from which its points' mass is
        the fluid's density times the leaflets' volume (0: no kinetic energy)."""
        self.schedule = schedule
        self.series = (TimeseriesWriter(path, list(COLUMNS), attrs, long_names=COLUMNS) if resume_step is None
                       else TimeseriesWriter.resume(path, resume_step))
        self.leaflets, self.point_mass_g = None, 0.0
        structure = model.structure_model
        if model.integrator is not None and is_valve(structure):
            self.leaflets = np.flatnonzero(structure.point_kind == KIND_LEAFLET)
            volume = (leaflet_tissue_volume_cm3(structure, leaflet_thickness_cm) if leaflet_thickness_cm > 0
                      else 0.0)
            self.point_mass_g = model.fluid.rho * volume / max(1, len(self.leaflets))

    def __call__(self, sim) -> None:
        record, model = sim.record, sim.model
        kinetic = 0.0
        if self.leaflets is not None:
            u = model.point_velocities_numpy()[self.leaflets]
            kinetic = 0.5 * self.point_mass_g * float(np.sum(u * u))
        row = (model.step_count, model.time_s, dyn_cm2_to_mmhg(record.p_v_dyn_cm2),
               dyn_cm2_to_mmhg(record.p_ao_dyn_cm2), record.q_inlet_ml_s, record.q_plane_ml_s, record.q_outlet_ml_s,
               record.cg_iterations, sim.max_speed_cm_s, kinetic)
        self.series.append(dict(zip(COLUMNS, row)))

    def state(self) -> dict[str, int]:
        return {"every_sample": self.schedule.steps}

    def flush(self) -> None:
        """Every row so far to the file: a checkpoint written after this never points past it."""
        self.series.flush()

    def close(self, stopped: str | None = None) -> None:
        """``stopped`` (e.g. "unstable", "SIGTERM") says how the run ended."""
        if stopped:
            self.series.set_attrs({"stopped": stopped})
        self.series.close()


class StructureRecorder(Writer):
    """The leaflet points' positions every ``schedule`` (structure.h5), for a valve."""

    def __init__(self, model, path: Path, schedule, attrs: dict, resume_after_s: float | None = None):
        self.schedule = schedule
        self.leaflets = np.flatnonzero(model.structure_model.point_kind == KIND_LEAFLET)
        self.snapshots = SnapshotRecorder(
            path, {"positions_cm": Variable("positions of the leaflet points", ("point_index", "component"))}, "f8",
            {"point_index": point_index(self.leaflets), "component": component_coordinate()}, None, attrs,
            resume_after=resume_after_s)

    def __call__(self, sim) -> None:
        self.snapshots.add(sim.model.time_s, positions_cm=sim.model.positions_numpy()[self.leaflets])

    def state(self) -> dict[str, int]:
        return {"every_structure": self.schedule.steps}

    def close(self, stopped: str | None = None) -> None:
        self.snapshots.close()


def point_index(ids) -> Variable:
    """The dimension of a structure's points, labelled by their numbers in the structure model."""
    return Variable("structure point (its index in the structure model)", data=np.asarray(ids, dtype=np.int64))


def grid_coordinates(grid) -> dict[str, Variable]:
    """The dimensions of the fields on the grid: the cell centres ``x_cm``, ``y_cm``, ``z_cm`` and
    the faces ``x_face_cm``, ... (cm)."""
    centres = {f"{a}_cm": Variable(f"{a} of the cell centres", data=grid.cell_centres(i)) for i, a in enumerate("xyz")}
    faces = {f"{a}_face_cm": Variable(f"{a} of the {a} faces", data=grid.face_coordinates(i)[i])
             for i, a in enumerate("xyz")}
    return centres | faces


CELL_DIMS = ("x_cm", "y_cm", "z_cm")
FIELDS = {"u_cm_s": Variable("x velocity, on the x faces", ("x_face_cm", "y_cm", "z_cm")),
          "v_cm_s": Variable("y velocity, on the y faces", ("x_cm", "y_face_cm", "z_cm")),
          "w_cm_s": Variable("z velocity, on the z faces", ("x_cm", "y_cm", "z_face_cm")),
          "p_dyn_cm2": Variable("pressure, at the cell centres", CELL_DIMS)}


class FieldRecorder(Writer):
    """The fluid's velocity and pressure and all points every ``schedule`` from ``from_s`` on
    (fields.h5, float32, labelled for netCDF readers), with the solid cells once (``solid_cells``,
    where the scene has any) and fields.xdmf beside it, rewritten after every snapshot so ParaView
    opens the run at any time. The cadence (steps, the first step, whether the run's last step is
    one) is kept in fields.h5's attributes, so a reader can tell why it holds none."""

    def __init__(self, model, path: Path, schedule, attrs: dict, from_s: float = 0.0,
                 resume_after_s: float | None = None):
        self.schedule = schedule
        self.from_step = first_step(from_s, model.dt_s)
        grid = model.fluid.grid
        variables, coordinates = dict(FIELDS), grid_coordinates(grid)
        structure = None
        if model.integrator is not None:
            variables["points_cm"] = Variable("positions of the structure points", ("point_index", "component"))
            coordinates.update(point_index=point_index(np.arange(model.structure.n_points)),
                               component=component_coordinate())
            structure = StructureCells.of(model.structure_model)
        solid = model.fluid.boundary.solid_cells(grid.shape)
        solid = solid if solid.any() else None
        constants = None if solid is None else {
            "solid_cells": Variable("1 a solid cell (outside the lumen), 0 fluid", CELL_DIMS, solid.astype(np.uint8))}
        self.snapshots = SnapshotRecorder(path, variables, "f4", coordinates, constants,
                                          {**attrs, "h_cm": grid.h_cm, "origin_cm": grid.origin_cm,
                                           "cells": grid.shape}, resume_after=resume_after_s)
        # this part's cadence (a resumed run may end elsewhere)
        self.snapshots.file.attrs.update({"dt_s": model.dt_s, "snapshot_every_steps": schedule.bind(model.dt_s).steps,
                                          "snapshot_from_step": self.from_step,
                                          "snapshot_at_step": getattr(schedule, "last", -1)})
        self.xdmf = XdmfFields(self.snapshots.file, Path(path).with_suffix(".xdmf"), grid, solid, structure)

    def __call__(self, sim) -> None:
        if sim.model.step_count >= self.from_step:
            arrays = sim.model.state_arrays()
            self.xdmf.add(self.snapshots.count, arrays["u_cm_s"], arrays["v_cm_s"], arrays["w_cm_s"],
                          arrays["p_dyn_cm2"], arrays.get("points_cm"))
            self.snapshots.add(sim.model.time_s, **arrays)
            self.xdmf.write()

    def state(self) -> dict[str, int]:
        return {"every_fields": self.schedule.steps}

    def close(self, stopped: str | None = None) -> None:
        self.snapshots.close()


class Checkpointer(Writer):
    """Writes checkpoint_<step>.h5: the model's state, the writers' cadences, the wall time and the
    steps resumed from so far (a resumed run adds its own time to the earlier parts'); on its
    schedule, at the run's end and when it is stopped (it ``saves_state``)."""

    saves_state = True

    def __init__(self, out: Path, schedule, scene_hash: str, keep: int, resumed=None):
        self.out, self.schedule, self.scene_hash, self.keep = out, schedule, scene_hash, keep
        self.wall_before_s = resumed.scalars["wall_time_s"] if resumed else 0.0
        self.resumed_from = [*resumed.arrays["resumed_from"].tolist(), resumed.step] if resumed else []
        self.started = time.perf_counter()

    def wall_time_s(self) -> float:
        """Seconds in the time loop over all parts of the run (steps lost to a kill, done twice, count
        once: the time after the last checkpoint of a killed part is not known)."""
        return self.wall_before_s + time.perf_counter() - self.started

    def __call__(self, sim) -> Path:
        model = sim.model
        state = {**model.state_dict(), **sim.writer_state(), "every_checkpoint": self.schedule.steps,
                 "wall_time_s": self.wall_time_s(), "resumed_from": np.asarray(self.resumed_from, dtype=np.int64)}
        arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
        scalars = {k: v for k, v in state.items() if k not in arrays}
        return write_checkpoint(self.out, model.step_count, arrays, scalars, scene_hash=self.scene_hash,
                                keep=self.keep)


class LastGoodStateWriter(Writer):
    """When the run goes unstable: the state of its last passed check to last_good_state.h5 (the
    arrays, with the step, time and scene hash as attributes); the time series written so far stops
    there too, every row being at a check."""

    def __init__(self, out: Path, scene_hash: str):
        self.path, self.scene_hash = Path(out) / "last_good_state.h5", scene_hash
        self.schedule = _Never()

    def unstable(self, sim) -> None:
        good = sim.last_good
        write_state(self.path, good.host_arrays(), {"step": good.step, "time_s": good.time_s,
                                                    "scene_hash": self.scene_hash})
        print(f"wrote the last good state (step {good.step}) to {self.path} and the time series up to it to "
              f"{self.path.parent}/timeseries.h5", file=sys.stderr)


class _Never:
    """The schedule of a writer that only answers the run's end."""

    def bind(self, dt_s: float) -> "_Never":
        return self

    def due(self, step: int) -> bool:
        return False

    def next_step(self, step: int) -> None:
        return None


def scene_writers(scene, model, out: Path, steps: int, attrs: dict | None = None, resumed=None) -> list:
    """The writers of a run into ``out`` as the scene's [output] asks: the time series, the
    structure's and the fields' snapshots, the checkpointer (the last) and the last good state of
    a run gone unstable. With ``resumed`` (the checkpoint a run continues from) the files are
    reopened without what came after it, and the interrupted run's cadences are kept (the defaults
    depend on --steps, which a resume may change). ``attrs``: timeseries.h5's attributes (default
    ``summary.series_attrs``, which the report reads)."""
    attrs = series_attrs(scene, model) if attrs is None else attrs
    every = (scene_cadences(scene, model, steps) if resumed is None else
             {k: int(resumed.scalars.get(f"every_{k}", 1)) for k in EVENTS})
    after_s = None if resumed is None else resumed.scalars["time_s"]
    tags = {"scene": scene.name, "scene_hash": scene.hash}
    thickness_cm = scene.valve.thickness_um * 1e-4 if scene.valve is not None else 0.0
    writers = [TimeSeriesRecorder(model, out / "timeseries.h5", IterationInterval(every["sample"]), attrs,
                                  None if resumed is None else resumed.step, thickness_cm)]
    # the default cadences also save the run's final state; an explicit one is kept as it is
    def schedule(name: str, explicit_s: float):
        return IterationInterval(every[name]) if explicit_s else AndAtStep(every[name], steps)

    if model.integrator is not None and is_valve(model.structure_model):
        writers.append(StructureRecorder(model, out / "structure.h5",
                                         schedule("structure", scene.output.structure_every_s), tags, after_s))
    writers.append(FieldRecorder(model, out / "fields.h5", schedule("fields", scene.output.fields_every_s), tags,
                                 scene.output.fields_from_s, after_s))
    writers.append(LastGoodStateWriter(out, scene.hash))
    writers.append(Checkpointer(out, IterationInterval(every["checkpoint"]), scene.hash, scene.output.checkpoint_keep,
                                resumed))
    return writers
