import time, numpy as np, warp as wp, zfwarp
from zfwarp.scene import load_scene
from zfwarp.fluid.solver import FluidSolver
from zfwarp.units import mmhg_to_dyn_cm2
scene = load_scene("configs/zebrafish_coarse_mask.toml")
solver = FluidSolver.from_scene(scene, "cpu", command="t")
for _ in range(2):
    solver.step(scene.time.dt_s, mmhg_to_dyn_cm2(1.0), 0.0)
best = []
for rep in range(7):
    wp.synchronize(); t0 = time.perf_counter()
    for _ in range(5):
        for cmd in solver._project: cmd.launch()
    wp.synchronize(); best.append((time.perf_counter() - t0) / 5 * 1e3)
print(zfwarp.__file__.split('/')[2], 'projection ms', round(min(best), 3), round(float(np.median(best)), 3))
