"""A scene: one TOML file, parsed into one frozen dataclass of blocks.

Every block is optional in the file's grammar; each command asks for the blocks it needs with
:meth:`Scene.require`, so a valve-only file works for ``build_valve`` and a fluid-only file for
``simulate``. Blocks are defined beside the code that reads them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from zfwarp.boundary.config import InletConfig, OutletConfig
from zfwarp.config.parse import ConfigError, as_dict, config_hash, option, parse_section, read_toml, shipped_dir
from zfwarp.coupling.config import IBConfig
from zfwarp.fluid.config import BoundaryConfig, DampingConfig, FluidConfig, GridConfig, PressureSolverConfig, TimeConfig
from zfwarp.output.config import OutputConfig
from zfwarp.structure.config import StructureConfig
from zfwarp.timestepping.config import StabilityConfig
from zfwarp.valve.config import TubeConfig, ValveConfig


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
    structure: StructureConfig | None = option(None, doc="[structure] the builder of the immersed structure "
                                               "(without it: [ib] model_file, else the valve of [valve] and [tube])")
    valve: ValveConfig | None = option(None, doc="[valve] design-based elasticity of the valve (zfwarp.valve)")
    tube: TubeConfig | None = option(None, doc="[tube] the Lagrangian test chamber around the valve")

    # Set by load_scene, not read from the file.
    source: str = ""

    def require(self, *blocks: str, command: str) -> None:
        for block in blocks:
            if getattr(self, block) is None:
                raise ConfigError(f"{self.source}: missing block [{block}], needed by {command}")

    @property
    def origin(self) -> str:
        """Where the scene came from, fit to record: a shipped scene's name (what ``load_scene`` takes
        back anywhere), else its file as given."""
        source = Path(self.source)
        shipped = shipped_dir() / f"{source.stem}.toml"
        return source.stem if shipped.is_file() and source.resolve() == shipped.resolve() else self.source

    @property
    def hash(self) -> str:
        """Hash of the physics and numerics (the file's path is left out; so is [structure] where a
        scene has none, so that scenes written before the block keep their hashes)."""
        table = as_dict(dataclasses.replace(self, source=""))
        if table["structure"] is None:
            del table["structure"]
        return config_hash(table)


def shipped_scenes() -> list[str]:
    """The names of the scenes zfwarp ships (``load_scene`` takes them as they are)."""
    return sorted(p.stem for p in shipped_dir().glob("*.toml"))


def scene_path(scene: str | Path) -> Path:
    """The file of a scene given by path, or by the name of a shipped scene ("zebrafish_small")."""
    path = Path(scene)
    if path.suffix or path.exists() or len(path.parts) > 1:
        return path
    shipped = shipped_dir() / f"{scene}.toml"
    if not shipped.is_file():
        raise ConfigError(f"scene {str(scene)!r}: no such file, and no shipped scene of that name (shipped: "
                          f"{', '.join(shipped_scenes())})")
    return shipped


# the keys that name input files (by their blocks' path), resolved against the scene file's folder
# (``config.input_path``); an IBAMR stem names the files STEM.vertex, ...
INPUT_FILE_KEYS = (("inlet", "waveform_file"), ("ib", "model_file"), ("structure", "file", "model_file"),
                   ("structure", "ibamr", "stem"))


def scene_table(path: str | Path) -> dict:
    """A scene file's TOML table with its input files beside it made absolute, for a scene derived
    from it and written elsewhere (a sweep's or study's point)."""
    table = read_toml(Path(path))
    for *blocks, key in INPUT_FILE_KEYS:
        block = table
        for name in blocks:
            block = block.get(name) if isinstance(block, dict) else None
        value = block.get(key) if isinstance(block, dict) else None
        if isinstance(value, str) and not Path(value).is_absolute():
            beside = Path(path).resolve().parent / value
            if beside.exists() or beside.with_name(beside.name + ".vertex").is_file():
                block[key] = str(beside)
    return table


def scene_from_dict(table: dict, where: str = "<scene>") -> Scene:
    """A scene from a table of the file's shape (a script's own scene); checked as a file is."""
    return parse_section(Scene, table, where)


def load_scene(scene: str | Path) -> Scene:
    """Parse a scene file, or a shipped scene by its name; any problem is a one-line ConfigError
    naming the file and the key."""
    path = scene_path(scene)
    table = read_toml(path)
    if "source" in table:
        raise ConfigError(f"{path}: unknown key 'source'")
    scene = parse_section(Scene, table, str(path))
    object.__setattr__(scene, "source", str(path))
    return scene
