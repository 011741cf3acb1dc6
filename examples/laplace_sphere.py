"""A pressurised spherical membrane at rest against the Laplace law: the pressure jump across it is
2 sigma / R, sigma the membrane's tension.

    python examples/laplace_sphere.py [STEPS]

Runs examples/sphere_membrane.toml (the sphere builder: R = 30 um, sigma = 10 dyn/cm, in a closed
box of 16^3 cells) for STEPS steps (default the scene's 100) and prints the mean pressure inside
the membrane minus the mean outside, each more than 3 cells from it, against 2 sigma / R.
"""

import sys
from pathlib import Path

import numpy as np

import zfwarp

SCENE = Path(__file__).resolve().parent / "sphere_membrane.toml"


def pressure_jump(steps: int | None = None, device: str = "cpu") -> dict:
    """Run the scene; the measured jump, Laplace's and their relative difference."""
    scene = zfwarp.load_scene(SCENE)
    model = zfwarp.FSIModel.from_scene(scene, device=device)  # the sphere of its [structure] builder
    zfwarp.Simulation(model, stop_step=steps or model.steps_for(scene.time.end_time_s)).run()
    sphere, grid = scene.structure.sphere, model.fluid.grid
    r = np.sqrt(sum(np.meshgrid(*((grid.cell_centres(a) - sphere.center_cm[a]) ** 2 for a in range(3)),
                                indexing="ij")))
    p, margin = model.fluid.pressure_numpy(), 3 * grid.h_cm
    jump = float(p[r < sphere.radius_cm - margin].mean() - p[r > sphere.radius_cm + margin].mean())
    laplace = 2 * sphere.tension_dyn_cm / sphere.radius_cm
    return {"steps": model.step_count, "jump_dyn_cm2": jump, "laplace_dyn_cm2": laplace,
            "relative_error": jump / laplace - 1.0}


if __name__ == "__main__":
    result = pressure_jump(int(sys.argv[1]) if len(sys.argv) > 1 else None)
    print(f"after {result['steps']} steps: pressure jump {result['jump_dyn_cm2']:.6g} dyn/cm^2, Laplace 2 sigma / R "
          f"{result['laplace_dyn_cm2']:.6g} dyn/cm^2, relative difference {result['relative_error']:+.3%}")
