"""The ``valve`` builder: the zebrafish valve and its test chamber by design-based elasticity, from
the scene's [valve] and [tube] blocks (``zfwarp.valve.build``, in memory). The default of a scene
with an [ib] block and neither [structure] nor [ib] model_file."""

from __future__ import annotations

import time

import numpy as np

from zfwarp.structure.builders import Builder, Chamber


def build(scene, settings=None):
    from zfwarp.valve.build import build_valve

    scene.require("valve", command='[structure] builder = "valve"' if scene.structure is not None else
                  "a run with an [ib] block without model_file")
    started = time.perf_counter()
    model = build_valve(scene.valve, scene.tube, scene_hash=scene.hash).model
    return model, f"built from [valve] and [tube] in {time.perf_counter() - started:.1f} s"


def chamber(scene) -> Chamber | None:
    """The test chamber: the tube's inner radius along z where the scene has a [tube]; the flux
    through the valve is measured on its annulus, the disc of the valve's radius at z = 0. None
    without [valve] (a structure given by hand to a scene that would build a valve)."""
    from zfwarp.valve.tube import tube_radius

    if scene.valve is None:
        return None
    radius = None
    if scene.tube is not None:
        def radius(z):
            return tube_radius(scene.tube, scene.valve, np.asarray(z, dtype=float))
    return Chamber(radius, scene.valve.radius_cm)


BUILDER = Builder("valve", "the valve and its test chamber, from [valve] and [tube] (design-based elasticity)",
                  None, build, chamber)
