"""A scene: one TOML file, parsed into one frozen dataclass of blocks.

Every block is optional in the file's grammar; each command asks for the blocks it needs with
:meth:`Scene.require`, so a valve-only file works for ``build_valve`` and a fluid-only file for
``simulate``. Blocks are defined beside the code that reads them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from .boundary.config import InletConfig, OutletConfig
from .config import ConfigError, config_hash, option, parse_section, read_toml
from .fluid.config import BoundaryConfig, DampingConfig, FluidConfig, PressureSolverConfig, TimeConfig
from .grid import GridConfig
from .ib import IBConfig
from .output.config import OutputConfig
from .stability import StabilityConfig
from .valve.config import TubeConfig, ValveConfig


@dataclass(frozen=True)
class Scene:
    name: str = option(doc="short name of the scene")
    description: str = option("", doc="what the scene is for")
    precision: str = option("float64", doc="floating-point type of the fluid and structure arrays",
                            choices=("float32", "float64"))
    grid: GridConfig | None = option(None, doc="[grid] the staggered fluid grid")
    fluid: FluidConfig | None = option(None, doc="[fluid] density and viscosity")
    time: TimeConfig | None = option(None, doc="[time] time step and duration")
    pressure_solver: PressureSolverConfig = option(default_factory=PressureSolverConfig,
                                                   doc="[pressure_solver] preconditioned CG")
    boundary: BoundaryConfig = option(default_factory=BoundaryConfig, doc="[boundary] inlet and outlet lumens")
    damping: DampingConfig = option(default_factory=DampingConfig, doc="[damping] feedback damping regions")
    inlet: InletConfig | None = option(None, doc="[inlet] ventricular pressure waveform at the inlet lumen "
                                       "(replaces [boundary.inlet] pressure_mmhg)")
    outlet: OutletConfig | None = option(None, doc="[outlet] RCR (Windkessel) outlet pressure "
                                         "(replaces [boundary.outlet] pressure_mmhg)")
    output: OutputConfig = option(default_factory=OutputConfig, doc="[output] time series, snapshots, pictures")
    stability: StabilityConfig = option(default_factory=StabilityConfig, doc="[stability] when a run is stopped")
    ib: IBConfig | None = option(None, doc="[ib] an immersed structure model")
    valve: ValveConfig | None = option(None, doc="[valve] design-based elasticity of the valve (zfwarp.valve)")
    tube: TubeConfig | None = option(None, doc="[tube] the Lagrangian test chamber around the valve")

    # Set by load_scene, not read from the file.
    source: str = ""

    def require(self, *blocks: str, command: str) -> None:
        for block in blocks:
            if getattr(self, block) is None:
                raise ConfigError(f"{self.source}: missing block [{block}], needed by {command}")

    @property
    def hash(self) -> str:
        """Hash of the physics and numerics (the file's path is left out)."""
        return config_hash(dataclasses.replace(self, source=""))


def load_scene(path: str | Path) -> Scene:
    """Parse a scene file; any problem is a one-line ConfigError naming the file and the key."""
    path = Path(path)
    table = read_toml(path)
    if "source" in table:
        raise ConfigError(f"{path}: unknown key 'source'")
    scene = parse_section(Scene, table, str(path))
    object.__setattr__(scene, "source", str(path))
    return scene
