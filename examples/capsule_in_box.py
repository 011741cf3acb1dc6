"""An elastic capsule released from an ellipsoid in a closed box of fluid: zfwarp as an IB solver.

    python examples/capsule_in_box.py [STEPS]

A closed membrane of springs under tension (an icosphere stretched 1.3 times along x at the same
volume) relaxes toward a sphere in fluid at rest; every 50 steps the run prints its aspect ratio,
which falls toward 1, and its enclosed volume, which the incompressible fluid keeps.
"""

import sys

import numpy as np

import zfwarp
from zfwarp.verification.ib_problems import enclosed_volume, sphere_membrane

n, width = 24, 1.0e-2  # cells across the box, box width (cm)
h = width / n
scene = zfwarp.scene_from_dict({
    "name": "capsule", "precision": "float64",
    "grid": {"cells": [n, n, n], "h_cm": h},
    "fluid": {"density_g_cm3": 1.0, "viscosity_poise": 0.04},
    "time": {"dt_s": 0.25 * h * h / (6 * 0.04), "end_time_s": 1.0},
    "pressure_solver": {"rtol": 1e-10, "max_iterations": 5000},
    "boundary": {"inlet": {"shape": "none"}, "outlet": {"shape": "none"}},  # a closed box
    "ib": {"delta": "IB_4"},
})
centre = np.full(3, width / 2)
body, triangles = sphere_membrane(centre, 0.3 * width, 0.5 * h, sigma_dyn_cm=10.0)
body.points_cm = centre + (body.points_cm - centre) * np.array([1.3, 1.3 ** -0.5, 1.3 ** -0.5])
model = zfwarp.FSIModel(scene, "cpu", structure=body)
volume0 = enclosed_volume(body.points_cm, triangles)


def shape(sim):
    x = sim.model.positions_numpy()
    extent = x.max(axis=0) - x.min(axis=0)
    print(f"step {sim.step:4d}  aspect ratio {extent[0] / extent[1]:.4f}  "
          f"volume {enclosed_volume(x, triangles) / volume0 - 1:+.2e} relative")


steps = int(sys.argv[1]) if len(sys.argv) > 1 else 400
zfwarp.Simulation(model, stop_step=steps, callbacks=[zfwarp.Callback(shape, zfwarp.IterationInterval(50))]).run()
