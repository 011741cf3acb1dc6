"""The ``file`` builder: a structure model zfwarp wrote (model.h5 of ``zfwarp build-valve``,
``zfwarp import-ibamr``, a run directory, or ``zfwarp.structure.model.save_h5``), read as it is.
What the legacy ``[ib] model_file`` names is read the same way."""

from __future__ import annotations

from dataclasses import dataclass

from zfwarp.config.parse import input_path, option
from zfwarp.structure.builders import Builder, valve
from zfwarp.structure.model import read_model


@dataclass(frozen=True)
class FileSettings:
    """Scene block ``[structure.file]``: a zfwarp structure model file."""

    model_file: str = option(doc="the model file (HDF5, model.h5), relative to the scene file's folder")


def build(scene, settings: FileSettings | None):
    key, value = (("[structure.file] model_file", settings.model_file) if scene.structure is not None else
                  ("[ib] model_file", scene.ib.model_file))
    path = input_path(value, scene.source)
    return read_model(path, f"{key} = {str(path)!r}"), str(path)


def chamber(scene):
    """A valve's file (``zfwarp build-valve``) sits in the chamber of the scene's [valve] and [tube],
    where the scene has them."""
    return valve.chamber(scene)


BUILDER = Builder("file", "a zfwarp structure model file (model.h5)", FileSettings, build, chamber)
