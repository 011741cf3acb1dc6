"""Scene block ``[structure]``: which builder makes the immersed structure, and its settings: a
block ``[structure.NAME]`` for each builder with settings, made from ``BUILDERS`` (so that a new
builder module is all a new structure needs)."""

from __future__ import annotations

import dataclasses

from zfwarp.config.parse import option
from zfwarp.structure.builders import BUILDERS


def _post_init(self):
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


StructureConfig = dataclasses.make_dataclass(
    "StructureConfig",
    [("builder", str, option(doc="the builder: " + "; ".join(f"{b.name}: {b.what}" for b in BUILDERS.values())
                             + ". Its settings are the block [structure.BUILDER]", choices=tuple(BUILDERS)))]
    + [(b.name, b.settings | None, option(None, doc=f"[structure.{b.name}] the {b.name} builder's settings"))
       for b in BUILDERS.values() if b.settings is not None],
    namespace={"__post_init__": _post_init, "__module__": __name__,
               "__doc__": "Scene block ``[structure]``: the immersed structure, made by one builder "
                          "(docs/structures.md); needs [ib]."},
    frozen=True)
