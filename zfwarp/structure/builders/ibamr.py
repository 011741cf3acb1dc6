"""The ``ibamr`` builder: an IBAMR structure's files as they are (STEM.vertex, and STEM.spring,
STEM.target, STEM.beam where present), read as IBAMR's IBStandardInitializer reads them
(``zfwarp.structure.ibamr``; docs/structures.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from zfwarp.config.parse import input_path, option
from zfwarp.structure.builders import Builder
from zfwarp.structure.ibamr import EXPONENTIAL_SPRING, Units, read_ibamr


@dataclass(frozen=True)
class IbamrSettings:
    """Scene block ``[structure.ibamr]``: an IBAMR structure's .vertex, .spring, .target and .beam files."""

    stem: str = option(doc="the files' path without their extension (STEM.vertex, ...), relative to the scene "
                       "file's folder")
    length_unit_cm: float = option(1.0, doc="the files' unit of length in cm (IBAMR's length_scale_factor): "
                                   "multiplies positions, rest lengths and rest curvatures", gt=0.0)
    force_unit_dyn: float = option(1.0, doc="the files' unit of force in dyn: stiffnesses (force per length) are "
                                   "multiplied by force_unit_dyn / length_unit_cm, an exponential spring's by "
                                   "force_unit_dyn", gt=0.0)
    offset_cm: tuple[float, ...] = option((0.0, 0.0, 0.0), doc="added to every position once scaled (cm): where "
                                          "the structure sits in the grid", length=3)
    exponential_force_function: int = option(EXPONENTIAL_SPRING, doc="the spring file's force function index of "
                                             "zfwarp's exponential law (stiffness kappa, rest length, function, "
                                             "eta); 0 is IBAMR's linear spring", ge=1)

    def units(self) -> Units:
        return Units(self.length_unit_cm, self.force_unit_dyn, tuple(self.offset_cm))


def stem_path(stem: str | Path, scene_file: str | None) -> Path:
    """The stem of an IBAMR structure a scene names: beside the scene file, or as given."""
    return input_path(f"{stem}.vertex", scene_file).with_suffix("")


def build(scene, settings: IbamrSettings):
    stem = stem_path(settings.stem, scene.source)
    model = read_ibamr(stem.parent, stem.name, settings.units(), settings.exponential_force_function)
    return model, f"read from {stem} ({model.metadata['ibamr_files']})"


BUILDER = Builder("ibamr", "an IBAMR structure's .vertex, .spring, .target and .beam files", IbamrSettings, build)
