"""A run's physics in one object: the fluid, an optional immersed structure, and the pressure
models at the inlet and outlet lumens, advanced together; plus the fluxes a run reports.

The model is made from its parts, each made by hand or from its scene block::

    fluid = FluidSolver.from_scene(scene, "cpu", grid=Grid.from_scene(scene))
    inlet = inlet_from_scene(scene)
    structure, _ = scene_structure(scene)
    model = FSIModel(fluid, dt_s=8e-6, structure=structure, ib=IBConfig(delta="IB_4"), inlet=inlet,
                     outlet=outlet_from_scene(scene, inlet))

or in one line, ``FSIModel.from_scene(scene, device="cpu")``. The model itself reads no scene.

One step t_n -> t_n + dt:
1. P_V = the inlet pressure at t_n + dt (a waveform, or a constant);
   P_Ao = the outlet's pressure at t_n (the RCR from the flux of the block before, with its
   start-up ramp; or a constant). The fluid step imposes both as lumen pressures.
2. The coupled IB step (or the fluid step alone).
3. The fluxes through the inlet lumen, the disc of the plane z = 0 (the structure's) and the
   outlet lumen, summed on the device in float64 over a block of ``outlet_every_steps`` steps; at
   the block's end the host reads them and the outlet advances with the outlet flux.

Steps 2 and 3 are device work only (``_enqueue_step``), so a step, or a whole outlet block, can be
one captured graph (``graphs.StepGraphs``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from zfwarp.boundary.lumens import ConstantInlet, ConstantOutlet, inlet_from_scene, outlet_from_scene
from zfwarp.config.device import DeviceReadback, host_float64
from zfwarp.config.errors import ConfigError
from zfwarp.coupling.config import IBConfig
from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.boundary import lumen_mask
from zfwarp.fluid.config import LumenConfig
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.solver import FluidSolver
from zfwarp.kernels import fluxes
from zfwarp.structure.body import IBStructure, LagrangianBody
from zfwarp.structure.builders import build_structure, scene_chamber
from zfwarp.timestepping.graphs import StepGraphs
from zfwarp.timestepping.integrator import IBIntegrator

FLUX_BLOCK_CUDA = 256  # threads a block of the fluxes' reduction
FLUX_BLOCKS_CUDA = 16  # blocks a plane (one block a plane is slower: docs/performance.md)


@dataclass
class StepRecord:
    """What one step did (CGS: dyn/cm^2, ml/s = cm^3/s)."""

    cg_iterations: int
    p_v_dyn_cm2: float
    p_ao_dyn_cm2: float
    q_inlet_ml_s: float
    q_plane_ml_s: float  # through the disc of the plane z = 0
    q_outlet_ml_s: float


def scene_structure(scene, built=None):
    """The scene's structure: (model, where it came from); (None, None) without an [ib] block.

    Made by the builder the scene names (``zfwarp.structure.builders.scene_builder``), or for any
    builder but a file's read from ``built`` (the model.h5 of a run being resumed: the very
    structure its first part used)."""
    return build_structure(scene, built)


def scene_end_time_s(scene, cycles: float | None = None) -> float:
    """A run's simulated time: ``cycles`` (the command line's) of the [inlet] cycle, else the
    scene's [time]."""
    cycles = cycles if cycles is not None else scene.time.cycles
    if cycles is None:
        return scene.time.end_time_s
    if scene.inlet is None:
        raise ConfigError(f"{scene.source}: a duration in cycles needs an [inlet] waveform (its cycle_s)")
    return cycles * scene.inlet.cycle_s


class FSIModel:
    """The fluid, an optional immersed structure and the lumens' pressure models; ``step()``
    advances them together."""

    def __init__(self, fluid: FluidSolver, *, dt_s: float, structure=None, ib: IBConfig | None = None,
                 inlet=None, outlet=None, outlet_every_steps: int = 1, flux_disc_radius_cm: float | None = None,
                 graph: bool | None = None, source: str = "the model"):
        """``fluid``: a FluidSolver on its device (the model's device). ``structure``: a
        StructureModel or a LagrangianBody, immersed as ``ib`` says (its delta function, spreading
        and scheme; default ``IBConfig()``); None for the fluid alone. ``inlet`` / ``outlet``: the
        lumens' pressure models (``boundary.lumens``; default 0 dyn/cm^2 each); the outlet advances
        once every ``outlet_every_steps`` steps with the block's mean outlet flux.
        ``flux_disc_radius_cm``: the disc of the plane z = 0 whose flux a step records
        (``q_plane_ml_s``; None: the whole plane). ``graph``: from the second step on, every step
        (and every outlet block, in ``advance``) is one captured graph, replayed; None: wherever the
        fluid and the device allow it (``graph_obstacle``). ``source``: what error messages name."""
        self.source = source
        self.fluid = fluid
        self.device = fluid.device
        self.dt_s = dt_s
        self.inlet = inlet if inlet is not None else ConstantInlet()
        self.outlet = outlet if outlet is not None else ConstantOutlet()
        grid = fluid.grid

        self.structure_model = structure
        self.ib = None
        self.integrator = None
        self.stepper = self.fluid  # what advances the state: the fluid alone, or the coupled IB step
        if structure is not None:
            self.ib = ib if ib is not None else IBConfig()
            body = structure if isinstance(structure, LagrangianBody) else LagrangianBody.from_model(structure)
            self.structure = IBStructure(body, fluid.precision, self.device)
            coupling = IBCoupling(grid, self.ib.delta, self.device, self.ib.spreading)
            self.integrator = self.stepper = IBIntegrator(self.fluid, self.structure, coupling, self.ib.scheme)

        self.flux_disc_radius_cm = flux_disc_radius_cm
        self.flux_plane = int(np.clip(round(-grid.origin_cm[2] / grid.h_cm), 0, grid.shape[2]))
        self.outlet_every_steps = int(outlet_every_steps)
        self.fluid.poisson.set_log_capacity(self.outlet_every_steps)
        obstacle = self.graph_obstacle()
        if graph and obstacle:
            raise ConfigError(f"{source}: a captured step (--graph on) needs {obstacle}")
        self.graph = not obstacle if graph is None else graph
        self.graphs = StepGraphs(self._enqueue_step, self.fluid.lumen_pressure, self.outlet_every_steps, self.device)
        self.block_graph_steps = 0  # steps run as blocks of one graph (``advance``), since this object was made
        self._fluxes = wp.zeros(3, dtype=wp.float64, device=self.device)
        self._flux_sums = DeviceReadback(self._fluxes)
        self._block_steps = 0
        self._probe = wp.zeros_like(self._fluxes)  # fluxes_ml_s's sums, apart from the block's
        # the z-planes and masks of the fluxes, in the order of their slots: inlet, z = 0, outlet
        self._flux_planes = wp.vec3i(0, self.flux_plane, grid.shape[2])
        masks = (self.fluid.boundary.lumen_lo, self._disc_mask(), self.fluid.boundary.lumen_hi)
        self._flux_masks = wp.array(np.stack(masks).astype(np.int32), dtype=wp.int32, device=self.device)
        block, blocks = (FLUX_BLOCK_CUDA, FLUX_BLOCKS_CUDA) if wp.get_device(self.device).is_cuda else (1, 1)
        self._flux_launch = wp.launch(fluxes.z_plane_fluxes, dim=(3, blocks * block), block_dim=block,
                                      device=self.device, record_cmd=True,
                                      inputs=[self.fluid.state.velocity[2], self._flux_planes, self._flux_masks,
                                              wp.float64(grid.h_cm ** 2), blocks * block, self._fluxes])
        self.last = StepRecord(0, self.inlet.pressure_dyn_cm2(0.0), self.outlet.outlet_pressure_dyn_cm2(),
                               0.0, 0.0, 0.0)

    @classmethod
    def from_scene(cls, scene, *, device: str = "cpu", structure=None, built=None,
                   graph: bool | None = None) -> "FSIModel":
        """The scene's model, each part from its block: the grid, the fluid, the structure (given,
        else its builder's: ``scene_structure``, ``built`` as there), the inlet and the outlet
        (``boundary.lumens``). Where the structure's builder gives a chamber, the fluid's damping
        may follow it and the flux at z = 0 is measured on its disc; else on the outlet lumen's
        disc, else over the whole plane."""
        scene.require("grid", "fluid", "time", command="zfwarp.simulate")
        if scene.ib is None and structure is not None:
            raise ConfigError(f"{scene.source}: a structure was given, but the scene has no [ib] block (the delta "
                              "function and the coupled scheme that immerse it)")
        if scene.ib is not None and structure is None:
            structure, _ = scene_structure(scene, built)
        chamber = scene_chamber(scene)
        fluid = FluidSolver.from_scene(scene, device, grid=Grid.from_scene(scene),
                                       tube_radius_cm=chamber.radius_cm if chamber is not None else None)
        disc = chamber.flux_disc_radius_cm if chamber is not None else None
        if disc is None and scene.boundary.outlet.shape == "disc":
            disc = scene.boundary.outlet.radius_cm
        inlet = inlet_from_scene(scene)
        return cls(fluid, dt_s=scene.time.dt_s, structure=structure, ib=scene.ib, inlet=inlet,
                   outlet=outlet_from_scene(scene, inlet),
                   outlet_every_steps=scene.outlet.update_every_steps if scene.outlet is not None else 1,
                   flux_disc_radius_cm=disc, graph=graph, source=scene.source)

    # -- times ------------------------------------------------------------------------------------
    @property
    def cycle_s(self) -> float | None:
        """The inlet's cycle (a waveform's period), or None for an inlet without one."""
        return getattr(self.inlet, "period_s", None)

    def steps_for(self, end_time_s: float) -> int:
        return int(math.ceil(end_time_s / self.dt_s - 1e-9))

    @property
    def time_s(self) -> float:
        return self.fluid.state.time_s

    @property
    def step_count(self) -> int:
        return self.fluid.state.step

    @property
    def steps_into_block(self) -> int:
        """Steps since the outlet's last update (0 at the start of an outlet block)."""
        return self._block_steps

    # -- the step ---------------------------------------------------------------------------------
    def step(self) -> StepRecord:
        """One step. With ``graph``, the device work of every step after the first (whose advection
        weights differ) is captured once and replayed: the lumen pressures are device values set
        before each replay, the solve's loop runs on the device, and the host reads the CG outcome
        and the fluxes once a block of ``outlet_every_steps`` steps (without a graph, the CG outcome
        every step)."""
        dt = self.dt_s
        p_v = self.inlet.pressure_dyn_cm2(self.time_s + dt)
        p_ao = self.outlet.outlet_pressure_dyn_cm2()
        self.fluid.set_lumen_pressures(p_v, p_ao)
        if self.graph and self.step_count >= 1:
            self.graphs.step(dt)
        else:
            self._enqueue_step(dt)
        return self._account(p_v, p_ao)

    def advance(self, max_steps: int) -> list[StepRecord]:
        """Up to ``max_steps`` steps (at least one), the same as as many ``step`` calls, bit for bit
        (on CUDA, to the rounding of its atomic sums: ``timestepping.graphs``).
        Where a whole outlet block fits, with ``graph``, it is one captured graph of its steps: the
        device state is then that of the block's end until the last step's record is returned, so
        read the device only between calls. Returns each step's record."""
        k, dt = self.outlet_every_steps, self.dt_s
        if not (self.graph and k > 1 and self._block_steps == 0 and self.step_count >= 1 and max_steps >= k):
            return [self.step()]
        p_ao = self.outlet.outlet_pressure_dyn_cm2()  # held over the block: the RCR advances at its end
        t, p_v = self.time_s, []
        for _ in range(k):
            t += dt  # as the step count's time accumulates, so each P_V is the one ``step`` computes
            p_v.append(self.inlet.pressure_dyn_cm2(t))
        self.graphs.block(dt, [(p, p_ao) for p in p_v])
        self.block_graph_steps += k
        return [self._account(p, p_ao) for p in p_v]

    def _account(self, p_v: float, p_ao: float) -> StepRecord:
        """The host's part of a step after its device work: the step count and, at the end of an
        outlet block, the read-back of the block's fluxes and solves and the RCR's advance."""
        dt = self.dt_s
        self.stepper.account_step(dt)
        iterations = self.last.cg_iterations if self.graph else self.fluid.poisson.finish()
        self._block_steps += 1
        q_in, q_plane, q_out = self.last.q_inlet_ml_s, self.last.q_plane_ml_s, self.last.q_outlet_ml_s
        if self._block_steps == self.outlet_every_steps:
            q_in, q_plane, q_out = (q / self._block_steps for q in self._flux_sums.read().tolist())
            if self.graph:
                iterations = self.fluid.poisson.finish()
            self.outlet.advance(self._block_steps * dt, q_out)
            self._flux_sums.clear()
            self._block_steps = 0
        self.last = StepRecord(iterations, p_v, p_ao, q_in, q_plane, q_out)
        return self.last

    def graph_obstacle(self) -> str | None:
        """What keeps this model's step from being captured, or None."""
        if self.fluid.poisson.singular:
            return "a pressure system with a lumen (a closed box removes the mean on the host)"
        if wp.get_device(self.device).is_cuda and not wp.is_conditional_graph_supported():
            return "CUDA 12.4 or newer for the solve's loop on the device (conditional graph nodes)"
        return None

    def _enqueue_step(self, dt_s: float) -> None:
        self.stepper.enqueue_step(dt_s)
        self._flux_launch.launch()

    def fluxes_ml_s(self) -> tuple[float, float, float]:
        """(inlet, disc of z = 0, outlet) volume fluxes along +z (cm^3/s = ml/s) of the present velocity;
        the block's running sums are left as they are."""
        self._probe.zero_()
        self._flux_launch.set_param_by_name("out", self._probe)
        self._flux_launch.launch()
        self._flux_launch.set_param_by_name("out", self._fluxes)
        return tuple(float(q) for q in self._probe.numpy())

    def _disc_mask(self) -> np.ndarray:
        grid = self.fluid.grid
        if self.flux_disc_radius_cm is None:
            return np.ones(grid.shape[:2], dtype=bool)
        return lumen_mask(grid, LumenConfig(shape="disc", radius_cm=self.flux_disc_radius_cm))

    # -- diagnostics --------------------------------------------------------------------------------
    def positions_numpy(self) -> np.ndarray | None:
        return None if self.integrator is None else self.integrator.positions_numpy()

    def point_velocities_numpy(self) -> np.ndarray | None:
        """Velocity (cm/s) of every point over the last step: the interpolated fluid velocity."""
        return None if self.integrator is None else self.integrator.point_velocity_numpy()

    def state_device_arrays(self) -> dict[str, wp.array]:
        """The fluid and structure state on the device, by the names of ``state_arrays``."""
        u, v, w = self.fluid.state.velocity
        arrays = {"u_cm_s": u, "v_cm_s": v, "w_cm_s": w, "p_dyn_cm2": self.fluid.state.pressure}
        if self.integrator is not None:
            arrays["points_cm"] = self.integrator.structure.positions
        return arrays

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Host copies of the fluid and structure state (the last good state of a failed run)."""
        return host_float64(self.state_device_arrays())

    # -- checkpoints --------------------------------------------------------------------------------
    def _device_state(self) -> dict[str, wp.array]:
        arrays = {f"fluid_{k}": a for k, a in self.fluid.checkpoint_arrays().items()}
        arrays["flux_block_sums"] = self._fluxes
        if self.integrator is not None:
            arrays.update({f"ib_{k}": a for k, a in self.integrator.checkpoint_arrays().items()})
        return arrays

    def state_dict(self) -> dict:
        """Everything a step reads and the run's summary aggregates: host arrays in the run's own
        precision and Python numbers. ``load_state_dict`` puts it back, after which the run goes on
        bit for bit as if never stopped (on the CPU; docs/checkpoints.md)."""
        fluid, poisson = self.fluid.state, self.fluid.poisson
        poisson.finish()  # the outcome of solves the host has not read yet (mid-block, with a graph)
        state = {name: a.numpy() for name, a in self._device_state().items()}
        state.update(time_s=fluid.time_s, step=fluid.step, poisson_solves=poisson.solves,
                     flux_block_steps=self._block_steps,
                     cg_iterations=np.asarray(poisson.iterations, dtype=np.int64),
                     cg_residuals=np.asarray(poisson.residuals, dtype=np.float64))
        state.update({f"outlet_{k}": v for k, v in self.outlet.state_dict().items()})
        state.update({f"last_{k}": v for k, v in dataclasses.asdict(self.last).items()})
        if self.integrator is not None:
            state["ib_time_s"] = self.integrator.time_s
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()`` into this model's arrays (on the device, in place); a state of
        another shape or precision, or with a key missing, is a ValueError naming it."""
        self.fluid.poisson.discard_unread()  # solves of the state being replaced
        missing = sorted(set(self.state_dict()) - set(state))
        if missing:
            raise ValueError(f"no {', '.join(missing)} in the saved state")
        for name, array in self._device_state().items():
            mine, saved = array.numpy(), np.asarray(state[name])
            if saved.shape != mine.shape or saved.dtype != mine.dtype:
                raise ValueError(f"{name} is {saved.dtype} of shape {saved.shape}; this run has {mine.dtype} of "
                                 f"shape {mine.shape}")
            array.assign(saved)
        fluid, poisson = self.fluid.state, self.fluid.poisson
        fluid.time_s, fluid.step = float(state["time_s"]), int(state["step"])
        self._block_steps = int(state["flux_block_steps"])
        poisson.solves = int(state["poisson_solves"])
        poisson.iterations = [int(n) for n in state["cg_iterations"]]
        poisson.residuals = [float(r) for r in state["cg_residuals"]]
        self.outlet.load_state_dict({k[len("outlet_"):]: v for k, v in state.items() if k.startswith("outlet_")})
        self.last = StepRecord(**{f.name: state[f"last_{f.name}"] for f in dataclasses.fields(StepRecord)})
        if self.integrator is not None:
            self.integrator.time_s = float(state["ib_time_s"])
        self.graphs.reset()  # captured for the step count they had
