"""An elastic capsule released from an ellipsoid in a closed box of fluid: zfwarp as an IB solver.

    python examples/capsule_in_box.py [STEPS]

A closed membrane of springs under tension (the ellipsoid builder's: a sphere stretched 1.3 times
along x at the same volume) relaxes toward a sphere in fluid at rest; every 50 steps the run prints its aspect ratio,
which falls toward 1, and its enclosed volume, which the incompressible fluid keeps.
"""

import sys

import zfwarp
from zfwarp.structure.builders.membrane import enclosed_volume_cm3

n, width = 24, 1.0e-2  # cells across the box, box width (cm)
h = width / n
radius = 0.3 * width
scene = zfwarp.scene_from_dict({
    "name": "capsule", "precision": "float64",
    "grid": {"cells": [n, n, n], "h_cm": h},
    "fluid": {"density_g_cm3": 1.0, "viscosity_poise": 0.04},
    "time": {"dt_s": 0.25 * h * h / (6 * 0.04), "end_time_s": 1.0},
    "pressure_solver": {"rtol": 1e-10, "max_iterations": 5000},
    "boundary": {"inlet": {"shape": "none"}, "outlet": {"shape": "none"}},  # a closed box
    "ib": {"delta": "IB_4"},
    "structure": {"builder": "ellipsoid", "ellipsoid": {  # the sphere stretched 1.3 times along x, same volume
        "center_cm": [width / 2] * 3, "semi_axes_cm": [radius * 1.3, radius * 1.3 ** -0.5, radius * 1.3 ** -0.5],
        "tension_dyn_cm": 10.0}},
})
model = zfwarp.FSIModel.from_scene(scene, device="cpu")
triangles = model.structure_model.arrays["triangles"]
volume0 = enclosed_volume_cm3(model.structure_model.points_cm, triangles)


def shape(sim):
    x = sim.model.positions_numpy()
    extent = x.max(axis=0) - x.min(axis=0)
    print(f"step {sim.step:4d}  aspect ratio {extent[0] / extent[1]:.4f}  "
          f"volume {enclosed_volume_cm3(x, triangles) / volume0 - 1:+.2e} relative")


steps = int(sys.argv[1]) if len(sys.argv) > 1 else 400
zfwarp.Simulation(model, stop_step=steps, callbacks=[zfwarp.Callback(shape, zfwarp.IterationInterval(50))]).run()
