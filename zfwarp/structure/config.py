"""Scene block ``[structure]``: which builder makes the immersed structure, and its settings."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from zfwarp.config.parse import option
from zfwarp.structure.builders import BUILDERS
from zfwarp.structure.builders.file import FileSettings
from zfwarp.structure.builders.ibamr import IbamrSettings
from zfwarp.structure.builders.membrane import EllipsoidSettings, SphereSettings
from zfwarp.structure.builders.tube import TubeSettings


@dataclass(frozen=True)
class StructureConfig:
    """Scene block ``[structure]``: the immersed structure, made by one builder (docs/structures.md); needs [ib]."""

    builder: str = option(doc="the builder: " + "; ".join(f"{b.name}: {b.what}" for b in BUILDERS.values())
                          + ". Its settings are the block [structure.BUILDER]", choices=tuple(BUILDERS))
    file: FileSettings | None = option(None, doc="[structure.file] the file builder's settings")
    ibamr: IbamrSettings | None = option(None, doc="[structure.ibamr] the ibamr builder's settings")
    sphere: SphereSettings | None = option(None, doc="[structure.sphere] the sphere builder's settings")
    ellipsoid: EllipsoidSettings | None = option(None, doc="[structure.ellipsoid] the ellipsoid builder's settings")
    tube: TubeSettings | None = option(None, doc="[structure.tube] the tube builder's settings")

    def __post_init__(self):
        for name in BUILDERS:
            if name != self.builder and getattr(self, name, None) is not None:
                raise ValueError(f"[structure.{name}] is the {name} builder's, and builder = {self.builder!r}: "
                                 f"expected builder = {name!r} or no [structure.{name}]")
        settings = BUILDERS[self.builder].settings
        if settings is not None and getattr(self, self.builder) is None:
            required = [f.name for f in dataclasses.fields(settings)
                        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
            if required:
                raise ValueError(f"builder = {self.builder!r}: expected a [structure.{self.builder}] block (with "
                                 f"{', '.join(required)})")
