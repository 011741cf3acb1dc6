"""The ``valve`` builder: the zebrafish valve and its test chamber by design-based elasticity, from
the scene's [valve] and [tube] blocks (``zfwarp.valve.build``, in memory). The default of a scene
with an [ib] block and neither [structure] nor [ib] model_file."""

from __future__ import annotations

import time

from zfwarp.structure.builders import Builder


def build(scene, settings=None):
    from zfwarp.valve.build import build_valve

    scene.require("valve", command='[structure] builder = "valve"' if scene.structure is not None else
                  "a run with an [ib] block without model_file")
    started = time.perf_counter()
    model = build_valve(scene.valve, scene.tube, scene_hash=scene.hash).model
    return model, f"built from [valve] and [tube] in {time.perf_counter() - started:.1f} s"


BUILDER = Builder("valve", "the valve and its test chamber, from [valve] and [tube] (design-based elasticity)",
                  None, build)
