"""Pressure-driven flow in a square duct, step by step, against the exact steady flux.

    python examples/duct_flow.py [STEPS]

Reads configs/duct.toml, builds the fluid solver from it, advances it with the scene's lumen
pressures, and prints the outlet flux approaching the exact series solution.
"""

import sys
from pathlib import Path

from zfwarp.config.device import resolve_device
from zfwarp.config.scene import load_scene
from zfwarp.config.units import ML_PER_UL, mmhg_to_dyn_cm2
from zfwarp.fluid.solver import FluidSolver
from zfwarp.analysis.exact import duct_flow_rate

scene = load_scene(Path(__file__).resolve().parent.parent / "configs" / "duct.toml")
steps = int(sys.argv[1]) if len(sys.argv) > 1 else int(scene.time.end_time_s / scene.time.dt_s)
solver = FluidSolver.from_scene(scene, resolve_device("cpu"))
p_in = mmhg_to_dyn_cm2(scene.boundary.inlet.pressure_mmhg)
p_out = mmhg_to_dyn_cm2(scene.boundary.outlet.pressure_mmhg)
nx, ny, nz = solver.grid.shape
half_width = nx * solver.grid.h_cm / 2
q_exact = duct_flow_rate(half_width, half_width, (p_in - p_out) / (nz * solver.grid.h_cm),
                         scene.fluid.viscosity_poise)
for n in range(1, steps + 1):
    solver.step(scene.time.dt_s, p_in, p_out)
    if n % max(1, steps // 5) == 0 or n == steps:
        q = solver.flux_z(nz)
        print(f"step {n:5d}  t = {solver.state.time_s * 1e3:.3f} ms  Q = {q / ML_PER_UL:.5f} ul/s  "
              f"({q / q_exact:.4f} of the exact steady flux)")
