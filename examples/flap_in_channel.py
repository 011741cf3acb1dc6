"""A flexible flap in a channel: a structure made in Python, with IBAMR-style beams.

    python examples/flap_in_channel.py [STEPS]

A plate of points across a rectangular channel (0.8 x 1.6 x 3.2 mm, water-like fluid), standing on
its floor and reaching half its height, pushed by the flow a pressure drop of 0.005 mmHg drives:
springs of IBAMR's default law between neighbours, beams along each column (its bending), its two
lowest rows tethered (a clamped base). Every STEPS / 10 steps (default 1000 steps, 0.1 s) the run
prints how far its top edge has moved downstream and down: it bends toward a steady shape.
"""

import sys

import numpy as np

import zfwarp
from zfwarp.kernels.laws import LAW_SPRING
from zfwarp.structure.model import StructureModel

H_CM = 0.01  # cell width
SCENE = {"name": "flap_in_channel", "precision": "float64", "grid": {"cells": [8, 16, 32], "h_cm": H_CM},
         "fluid": {"density_g_cm3": 1.0, "viscosity_poise": 0.01}, "time": {"dt_s": 1e-4, "end_time_s": 0.1},
         "pressure_solver": {"rtol": 1e-8, "max_iterations": 2000},
         "boundary": {"inlet": {"shape": "full", "pressure_mmhg": 0.005},
                      "outlet": {"shape": "full", "pressure_mmhg": 0.0}},
         "ib": {"delta": "IB_4"}}


def flap(z_cm=0.1, width_cm=(0.01, 0.07), base_cm=0.01, rows=17, spring_dyn_cm=50.0, beam_dyn_cm=50.0,
         target_dyn_cm=500.0) -> StructureModel:
    """The plate z = ``z_cm``, points h / 2 apart across x over ``width_cm`` and up y from
    ``base_cm`` in ``rows`` rows; groups ``base`` (the tethered rows) and ``top`` (the free edge)."""
    s = H_CM / 2
    x, y = np.meshgrid(np.arange(width_cm[0], width_cm[1] + 1e-9, s), base_cm + s * np.arange(rows), indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), np.full(x.size, z_cm)], axis=1)
    index = np.arange(len(points)).reshape(x.shape)  # (across, up)
    links = np.concatenate([np.stack([index[:-1].ravel(), index[1:].ravel()], 1),
                            np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], 1)])
    beams = np.stack([index[:, :-2].ravel(), index[:, 1:-1].ravel(), index[:, 2:].ravel()], 1)
    base = index[:, :2].ravel()
    m, b = len(links), len(beams)
    return StructureModel(points, links, np.full(m, LAW_SPRING), np.full(m, s), np.full(m, spring_dyn_cm), np.zeros(m),
                          base, np.full(len(base), target_dyn_cm), points[base], beams, np.full(b, beam_dyn_cm),
                          np.zeros((b, 3)), groups={"base": base, "top": index[:, -1]},
                          metadata={"builder": "examples/flap_in_channel.py"})


def run(steps: int, report=print) -> np.ndarray:
    """Run ``steps`` steps; the top edge's mean displacement (cm) at every report."""
    structure = flap()
    model = zfwarp.FSIModel.from_scene(zfwarp.scene_from_dict(SCENE), device="cpu", structure=structure)
    top, moved = structure.groups["top"], []

    def edge(sim):
        shift = (sim.model.positions_numpy()[top] - structure.points_cm[top]).mean(axis=0)
        moved.append(shift)
        report(f"t = {sim.model.time_s * 1e3:5.1f} ms: the top edge {shift[2] * 1e4:6.1f} um downstream, "
               f"{-shift[1] * 1e4:5.1f} um down")

    zfwarp.Simulation(model, stop_step=steps,
                      callbacks=[zfwarp.Callback(edge, zfwarp.IterationInterval(max(1, steps // 10)))]).run()
    return np.array(moved)


if __name__ == "__main__":
    run(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
