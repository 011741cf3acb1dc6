"""A run's physics in one object: the fluid, an optional immersed structure, and the pressure
models at the inlet and outlet lumens, advanced together; plus the fluxes a run reports.

One step t_n -> t_n + dt:
1. P_V = the inlet pressure at t_n + dt (a waveform, or the scene's constant);
   P_Ao = the outlet's pressure at t_n (the RCR from the flux of the block before, with its
   start-up ramp; or the constant). The fluid step imposes both as lumen pressures.
2. The coupled IB step (or the fluid step alone).
3. The fluxes through the inlet lumen, the annulus ring (z = 0) and the outlet lumen, summed on
   the device in float64 over a block of ``[outlet] update_every_steps`` steps; at the block's
   end the host reads them and the RCR advances by backward Euler with the outlet flux.

Steps 2 and 3 are device work only (``_enqueue_step``), so a step, or a whole outlet block, can be
one captured graph (``graphs.StepGraphs``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from zfwarp.config.device import host_float64
from zfwarp.config.errors import ConfigError
from zfwarp.config.units import mmhg_to_dyn_cm2
from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.boundary import lumen_mask
from zfwarp.fluid.config import LumenConfig
from zfwarp.fluid.solver import FluidSolver
from zfwarp.kernels import fluxes
from zfwarp.structure.body import IBStructure, LagrangianBody
from zfwarp.structure.builders import build_structure
from zfwarp.structure.leaflets import is_valve
from zfwarp.timestepping.graphs import StepGraphs
from zfwarp.timestepping.integrator import IBIntegrator
from zfwarp.valve.tube import tube_radius

FLUX_BLOCK_CUDA = 256  # threads a block of the fluxes' reduction
FLUX_BLOCKS_CUDA = 16  # blocks a plane (one block a plane is slower: docs/performance.md)


class ConstantInlet:
    def __init__(self, p_dyn_cm2: float):
        self.p_dyn_cm2 = p_dyn_cm2

    def pressure_dyn_cm2(self, t_s: float) -> float:
        return self.p_dyn_cm2


class ConstantOutlet:
    """The outlet interface of ``boundary.rcr.RCROutlet`` for a fixed pressure."""

    def __init__(self, p_dyn_cm2: float):
        self.p_dyn_cm2 = p_dyn_cm2

    def outlet_pressure_dyn_cm2(self) -> float:
        return self.p_dyn_cm2

    def advance(self, dt_s: float, q_ml_s: float) -> float:
        return self.p_dyn_cm2

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


@dataclass
class StepRecord:
    """What one step did (CGS: dyn/cm^2, ml/s = cm^3/s)."""

    cg_iterations: int
    p_v_dyn_cm2: float
    p_ao_dyn_cm2: float
    q_inlet_ml_s: float
    q_valve_ml_s: float
    q_outlet_ml_s: float


def tube_profile(scene):
    """z (cm) -> the test chamber's inner radius (cm), from [tube] and [valve]; None without them."""
    if scene.tube is None or scene.valve is None:
        return None
    return lambda z: tube_radius(scene.tube, scene.valve, np.asarray(z, dtype=float))


def scene_structure(scene, built=None):
    """The scene's structure: (model, where it came from); (None, None) without an [ib] block.

    Made by the builder the scene names ([structure] builder; without [structure], the file of
    [ib] model_file, else the valve of [valve] and [tube]: ``zfwarp.structure.builders``), or for
    any builder but a file's read from ``built`` (the model.h5 of a run being resumed: the very
    structure its first part used)."""
    return build_structure(scene, built)


class FSIModel:
    """Owns the solvers and the boundary models of one scene; ``step()`` advances everything."""

    def __init__(self, scene, device: str, structure=None, graph: bool | None = None):
        """``structure``: a StructureModel or a LagrangianBody, for a scene with an
        [ib] block (``scene_structure`` loads or builds the scene's). ``graph``: from the second step
        on, every step (and every outlet block, in ``advance``) is one captured graph, replayed; None:
        wherever the scene and the device allow it (``graph_obstacle``)."""
        self.scene = scene
        self.device = device
        self.dt_s = scene.time.dt_s
        self.fluid = FluidSolver.from_scene(scene, device, tube_radius_cm=tube_profile(scene))
        grid = self.fluid.grid
        self.waveform = None
        if scene.inlet is not None:
            self.waveform = scene.inlet.build(scene.source)
            self.inlet = self.waveform
        else:
            self.inlet = ConstantInlet(mmhg_to_dyn_cm2(scene.boundary.inlet.pressure_mmhg))
        if scene.outlet is not None:
            self.outlet = scene.outlet.build(self.cycle_s or 0.32, p_ventricle=self.inlet.pressure_dyn_cm2)
        else:
            self.outlet = ConstantOutlet(mmhg_to_dyn_cm2(scene.boundary.outlet.pressure_mmhg))

        self.structure_model = structure
        self.integrator = None
        self.stepper = self.fluid  # what advances the state: the fluid alone, or the coupled IB step
        if scene.ib is not None:
            if structure is None:
                raise ConfigError(f"{scene.source} [ib]: no structure model given")
            body = structure if isinstance(structure, LagrangianBody) else LagrangianBody.from_model(structure)
            self.structure = IBStructure(body, scene.precision, device)
            coupling = IBCoupling(grid, scene.ib.delta, device, scene.ib.spreading)
            self.integrator = self.stepper = IBIntegrator(self.fluid, self.structure, coupling, scene.ib.scheme)

        self.annulus_radius_cm = (scene.valve.radius_cm if scene.valve is not None else
                                  scene.boundary.outlet.radius_cm if scene.boundary.outlet.shape == "disc" else None)
        self.valve_plane = int(np.clip(round(-grid.origin_cm[2] / grid.h_cm), 0, grid.shape[2]))
        self.outlet_every_steps = scene.outlet.update_every_steps if scene.outlet is not None else 1
        self.fluid.poisson.set_log_capacity(self.outlet_every_steps)
        obstacle = self.graph_obstacle()
        if graph and obstacle:
            raise ConfigError(f"{scene.source}: a captured step (--graph on) needs {obstacle}")
        self.graph = not obstacle if graph is None else graph
        self.graphs = StepGraphs(self._enqueue_step, self.fluid.lumen_pressure, self.outlet_every_steps, device)
        self.block_graph_steps = 0  # steps run as blocks of one graph (``advance``), since this object was made
        self._fluxes = wp.zeros(3, dtype=wp.float64, device=device)
        self._block_steps = 0
        self._probe = wp.zeros_like(self._fluxes)  # fluxes_ml_s's sums, apart from the block's
        # the z-planes and masks of the fluxes, in the order of their slots: inlet, annulus ring, outlet
        self._flux_planes = wp.vec3i(0, self.valve_plane, grid.shape[2])
        masks = (self.fluid.boundary.lumen_lo, self._ring_mask(), self.fluid.boundary.lumen_hi)
        self._flux_masks = wp.array(np.stack(masks).astype(np.int32), dtype=wp.int32, device=device)
        block, blocks = (FLUX_BLOCK_CUDA, FLUX_BLOCKS_CUDA) if wp.get_device(device).is_cuda else (1, 1)
        self._flux_launch = wp.launch(fluxes.z_plane_fluxes, dim=(3, blocks * block), block_dim=block, device=device,
                                      record_cmd=True, inputs=[self.fluid.state.velocity[2], self._flux_planes,
                                                               self._flux_masks, wp.float64(grid.h_cm ** 2),
                                                               blocks * block, self._fluxes])
        self.last = StepRecord(0, self.inlet.pressure_dyn_cm2(0.0), self.outlet.outlet_pressure_dyn_cm2(),
                               0.0, 0.0, 0.0)

    @property
    def is_valve(self) -> bool:
        """A valve model (leaflets and tube: the valve builder's attributes), whose runs report the
        paper's metrics."""
        return is_valve(self.structure_model)

    # -- times ------------------------------------------------------------------------------------
    @property
    def cycle_s(self) -> float | None:
        return None if self.scene.inlet is None else self.scene.inlet.cycle_s

    def end_time_s(self, cycles: float | None = None) -> float:
        """The simulated time: ``cycles`` (the command line's), else the scene's [time]."""
        cycles = cycles if cycles is not None else self.scene.time.cycles
        if cycles is None:
            return self.scene.time.end_time_s
        if self.cycle_s is None:
            raise ConfigError(f"{self.scene.source}: a duration in cycles needs an [inlet] waveform (its cycle_s)")
        return cycles * self.cycle_s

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
        q_in, q_valve, q_out = self.last.q_inlet_ml_s, self.last.q_valve_ml_s, self.last.q_outlet_ml_s
        if self._block_steps == self.outlet_every_steps:
            q_in, q_valve, q_out = (float(q) / self._block_steps for q in self._fluxes.numpy())
            if self.graph:
                iterations = self.fluid.poisson.finish()
            self.outlet.advance(self._block_steps * dt, q_out)
            self._fluxes.zero_()
            self._block_steps = 0
        self.last = StepRecord(iterations, p_v, p_ao, q_in, q_valve, q_out)
        return self.last

    def graph_obstacle(self) -> str | None:
        """What keeps this scene's step from being captured, or None."""
        if self.fluid.poisson.singular:
            return "a pressure system with a lumen (a closed box removes the mean on the host)"
        if wp.get_device(self.device).is_cuda and not wp.is_conditional_graph_supported():
            return "CUDA 12.4 or newer for the solve's loop on the device (conditional graph nodes)"
        return None

    def _enqueue_step(self, dt_s: float) -> None:
        self.stepper.enqueue_step(dt_s)
        self._flux_launch.launch()

    def fluxes_ml_s(self) -> tuple[float, float, float]:
        """(inlet, annulus ring, outlet) volume fluxes along +z (cm^3/s = ml/s) of the present velocity;
        the block's running sums are left as they are."""
        self._probe.zero_()
        self._flux_launch.set_param_by_name("out", self._probe)
        self._flux_launch.launch()
        self._flux_launch.set_param_by_name("out", self._fluxes)
        return tuple(float(q) for q in self._probe.numpy())

    def _ring_mask(self) -> np.ndarray:
        grid = self.fluid.grid
        if self.annulus_radius_cm is None:
            return np.ones(grid.shape[:2], dtype=bool)
        return lumen_mask(grid, LumenConfig(shape="disc", radius_cm=self.annulus_radius_cm))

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
