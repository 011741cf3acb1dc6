"""The structure builders: each makes a ``StructureModel`` from a scene, registered by name and
chosen by the scene's ``[structure] builder = "NAME"``, its settings in ``[structure.NAME]``.

A builder is a module of this package with a ``Builder`` (or several): its name, the dataclass of
its settings block (None where it reads other blocks, as the valve's reads [valve] and [tube]) and
its ``build(scene, settings) -> (StructureModel, where it came from)``, and where its structure sits
in a vessel, the ``Chamber`` the fluid sees. ``BUILDERS`` finds every module's, and
``zfwarp.structure.config.StructureConfig`` has a block for each: adding a structure is the module
alone (docs/architecture.md, "How to add a structure").
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

from zfwarp.config.errors import ConfigError


@dataclass(frozen=True)
class Chamber:
    """The vessel a structure sits in, as the fluid sees it: ``radius_cm`` (z in cm -> its inner
    radius, cm), which damping that follows the vessel reads, or None; and ``flux_disc_radius_cm``,
    the disc of the plane z = 0 the flux through the structure is measured on (None: the whole
    plane)."""

    radius_cm: Callable | None = None
    flux_disc_radius_cm: float | None = None


@dataclass(frozen=True)
class Builder:
    name: str
    what: str                  # one line: what it builds
    settings: type | None      # the dataclass of [structure.NAME], or None
    build: Callable            # (scene, settings or None) -> (StructureModel, source)
    chamber: Callable | None = None  # scene -> the Chamber its structure sits in, where it has one


def link_spacing_cm(settings, scene) -> float:
    """A builder's ``spacing_cm``, or half the grid's h where it is not given (the IB rule for points
    close enough that the fluid does not leak between them)."""
    if settings.spacing_cm is not None:
        return settings.spacing_cm
    if scene.grid is None:
        raise ConfigError(f"{scene.source} [structure.{scene.structure.builder}] spacing_cm: expected a value, or a "
                          "[grid] block whose h_cm / 2 it defaults to")
    return 0.5 * scene.grid.h_cm


def _registry() -> dict[str, Builder]:
    """Every ``Builder`` of the package's modules, by name, the modules in alphabetical order (so
    the scene's documentation lists them in an order that does not depend on the file system)."""
    found, where = {}, {}
    for module in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        name = f"{__name__}.{module.name}"
        for value in vars(importlib.import_module(name)).values():
            if not isinstance(value, Builder):
                continue
            if found.setdefault(value.name, value) is not value:
                raise ValueError(f"two structure builders are named {value.name!r}, in {where[value.name]} and "
                                 f"{name}: expected one")
            where.setdefault(value.name, name)
    return found


BUILDERS = _registry()


def scene_builder(scene) -> str:
    """The name of the builder of a scene with an [ib] block: [structure] builder; without the
    block, ``file`` for an [ib] model_file, else ``valve``."""
    if scene.structure is not None:
        if scene.ib.model_file:
            raise ConfigError(f"{scene.source}: [ib] model_file and [structure] both name the structure: expected "
                              "one of them ([structure] builder = \"file\" reads a model file)")
        return scene.structure.builder
    return "file" if scene.ib.model_file else "valve"


def build_structure(scene, built=None):
    """The scene's structure: (model, where it came from); (None, None) without an [ib] block.

    Made by the scene's builder (``scene_builder``), or, for any builder but ``file``, read from
    ``built`` (the model.h5 of a run being resumed: the very structure its first part used)."""
    if scene.ib is None:
        if scene.structure is not None:
            raise ConfigError(f"{scene.source} [structure]: expected an [ib] block too (the delta function and the "
                              "coupled scheme that immerse the structure)")
        return None, None
    name = scene_builder(scene)
    if name != "file" and built is not None and built.is_file():
        from zfwarp.structure.model import load_h5

        return load_h5(built), f"{built}, built by the run resumed"
    builder = BUILDERS[name]
    settings = None  # without [structure] (the valve, or [ib] model_file), or for a builder without settings
    if scene.structure is not None and builder.settings is not None:
        # a builder with required keys has refused a [structure] without its block
        settings = getattr(scene.structure, name) or builder.settings()
    return builder.build(scene, settings)


def scene_chamber(scene) -> Chamber | None:
    """The chamber of the scene's structure, as its builder gives it; None without an [ib] block or
    for a builder without one."""
    if scene.ib is None:
        return None
    chamber = BUILDERS[scene_builder(scene)].chamber
    return chamber(scene) if chamber is not None else None
