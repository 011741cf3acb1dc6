"""``python -m zfwarp.simulate``: run a scene and report what it computed.

    python -m zfwarp.simulate [--config FILE] [--device cpu|cuda] [--out DIR] [--steps N] [--overwrite]

The default scene is configs/duct.toml: pressure-driven flow in a square duct, run from rest to
steady state and compared with the exact series solution. A scene with an [ib] block immerses a
structure model (python -m zfwarp.build_valve writes one) and advances it with the coupled step.
Writes DIR/summary.json and DIR/timeseries.h5 (t, inlet and outlet flux, CG iterations, max |w|);
a run that goes unstable stops with exit code 3 and DIR/last_good_state.h5.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .cli import run
from .config import as_dict
from .errors import ConfigError, InstabilityError, SolverError
from .scene import Scene, load_scene
from .units import ML_PER_UL, mmhg_to_dyn_cm2

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "duct.toml"


def _parse(argv):
    parser = argparse.ArgumentParser(prog="python -m zfwarp.simulate", description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="scene file (default configs/duct.toml)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default cpu)")
    parser.add_argument("--out", type=Path, help="output directory (default: a new runs/<scene>-<date>-<time>)")
    parser.add_argument("--steps", type=int, help="run this many steps instead of the scene's end time")
    parser.add_argument("--overwrite", action="store_true", help="replace the results in an existing --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        raise ConfigError(f"--steps {args.steps}: expected a positive number of steps")
    return args


def _state_arrays(solver, integrator=None) -> dict:
    """Host copies of the state, kept as the last good state between checks."""
    u, v, w = solver.velocity_numpy()
    state = {"u_cm_s": u, "v_cm_s": v, "w_cm_s": w, "p_dyn_cm2": solver.pressure_numpy()}
    if integrator is not None:
        state["points_cm"] = integrator.positions_numpy()
    return state


def duct_reference(scene: Scene, solver) -> float | None:
    """Exact steady flux (cm^3/s) when the scene is a rectangular duct open over both z faces."""
    b = scene.boundary
    if b.inlet.shape != "full" or b.outlet.shape != "full" or scene.damping.outside_radius_cm > 0:
        return None
    from .verification.exact import duct_flow_rate

    nx, ny, nz = solver.grid.shape
    h = solver.grid.h_cm
    G = mmhg_to_dyn_cm2(b.inlet.pressure_mmhg - b.outlet.pressure_mmhg) / (nz * h)
    a, c = sorted((nx * h / 2, ny * h / 2))
    return duct_flow_rate(a, c, G, scene.fluid.viscosity_poise)


def main(argv=None) -> int:
    args = _parse(argv)
    scene = load_scene(args.config)
    scene.require("grid", "fluid", "time", command="zfwarp.simulate")
    from tqdm import tqdm

    from .device import device_description, resolve_device
    from .fluid.solver import FluidSolver
    from .output import prepare_output_dir, write_json, write_state, write_timeseries
    from .stability import StabilityMonitor

    device = resolve_device(args.device)
    solver = FluidSolver.from_scene(scene, device)
    integrator = None
    if scene.ib is not None:  # a structure in the fluid: the coupled step advances both
        from .ib import IBCoupling, IBIntegrator, IBStructure, load_body

        structure = IBStructure(load_body(scene.ib.model_file), scene.precision, device)
        integrator = IBIntegrator(solver, structure, IBCoupling(solver.grid, scene.ib.delta, device),
                                  scene.ib.scheme)
    stepper = integrator or solver
    dt = scene.time.dt_s
    if dt > solver.max_stable_dt():
        raise ConfigError(f"{scene.source} [time] dt_s = {dt:g}: above the explicit viscous limit "
                          f"h^2 / (6 nu) = {solver.max_stable_dt():.3g} s")
    out = prepare_output_dir(args.out, scene.name, args.overwrite)  # once the inputs are known to be good
    steps = args.steps or int(math.ceil(scene.time.end_time_s / dt - 1e-9))
    p_in = mmhg_to_dyn_cm2(scene.boundary.inlet.pressure_mmhg)
    p_out = mmhg_to_dyn_cm2(scene.boundary.outlet.pressure_mmhg)
    nz = solver.grid.shape[2]
    every = max(1, steps // 200)
    series = {"t_s": [], "q_inlet_ml_s": [], "q_outlet_ml_s": [], "cg_iterations": [], "max_w_cm_s": []}

    monitor = StabilityMonitor.from_config(scene.stability)
    last_good = {"step": 0, "time_s": 0.0, "fields": _state_arrays(solver, integrator)}
    start_points = last_good["fields"].get("points_cm")

    print(f"zfwarp {__version__}: scene '{scene.name}' ({scene.source}), {solver.grid.shape} cells, "
          f"h = {solver.grid.h_cm * 1e4:g} um, dt = {dt:g} s, {steps} steps, {scene.precision}, "
          f"{device_description(device)}")
    started = time.perf_counter()
    bar = tqdm(total=steps, unit="step", disable=args.no_progress, dynamic_ncols=True)
    try:
        for n in range(1, steps + 1):
            try:
                iterations = stepper.step(dt, p_in, p_out)
            except SolverError as err:
                raise InstabilityError(f"unstable at step {n}, t = {solver.state.time_s:.6g} s: {err}") from None
            sample = n % every == 0 or n == steps
            if sample or monitor.due(n):
                monitor.check(n, solver.state.time_s, dt, solver.state.velocity,
                              None if integrator is None else integrator.positions)
                last_good = {"step": n, "time_s": solver.state.time_s, "fields": _state_arrays(solver, integrator)}
            if sample:
                w = solver.state.velocity[2].numpy()
                q_out = float(w[:, :, nz].sum()) * solver.grid.h_cm ** 2
                series["t_s"].append(solver.state.time_s)
                series["q_inlet_ml_s"].append(float(w[:, :, 0].sum()) * solver.grid.h_cm ** 2)
                series["q_outlet_ml_s"].append(q_out)
                series["cg_iterations"].append(iterations)
                series["max_w_cm_s"].append(float(np.abs(w).max()))
                bar.set_postfix_str(f"t={solver.state.time_s * 1e3:.3f} ms Q={q_out / ML_PER_UL:.4g} ul/s")
            bar.update(1)
    except InstabilityError:
        bar.close()
        # what was computed up to the last good check is kept, and nothing after it
        write_timeseries(out / "timeseries.h5", series, {"scene": scene.name, "stopped": "unstable"})
        write_state(out / "last_good_state.h5", last_good["fields"],
                    {"step": last_good["step"], "time_s": last_good["time_s"], "scene_hash": scene.hash})
        print(f"wrote the last good state (step {last_good['step']}) to {out}/last_good_state.h5 and the time "
              f"series up to it to {out}/timeseries.h5", file=sys.stderr)
        raise
    bar.close()
    wall = time.perf_counter() - started

    iterations = solver.poisson.iterations
    summary = {
        "scene": scene.name, "scene_hash": scene.hash, "zfwarp": __version__, "device": device_description(device),
        "precision": scene.precision, "cells": list(solver.grid.shape), "h_cm": solver.grid.h_cm, "dt_s": dt,
        "steps": steps, "time_s": solver.state.time_s, "wall_time_s": wall, "ms_per_step": 1e3 * wall / steps,
        "cg_iterations_mean": float(np.mean(iterations)), "cg_iterations_max": int(np.max(iterations)),
        "q_outlet_ul_s": series["q_outlet_ml_s"][-1] / ML_PER_UL,
    }
    if integrator is not None:
        moved = np.linalg.norm(integrator.positions_numpy() - start_points, axis=1)
        summary.update({"structure_points": int(moved.size), "delta": scene.ib.delta, "scheme": scene.ib.scheme,
                        "max_point_displacement_um": float(moved.max() * 1e4)})
    reference = None if integrator is not None else duct_reference(scene, solver)
    if reference is not None:
        summary["q_exact_steady_ul_s"] = reference / ML_PER_UL
        summary["q_relative_error"] = summary["q_outlet_ul_s"] / summary["q_exact_steady_ul_s"] - 1.0
    write_timeseries(out / "timeseries.h5", series, {"scene": scene.name, "scene_config": as_dict(scene)})
    write_json(out / "summary.json", summary)

    print(f"outlet flow Q = {summary['q_outlet_ul_s']:.6g} ul/s at t = {solver.state.time_s * 1e3:.4g} ms")
    if reference is not None:
        print(f"exact steady duct flow {summary['q_exact_steady_ul_s']:.6g} ul/s: relative difference "
              f"{summary['q_relative_error']:+.2%} (second order in h; see docs/fluid.md)")
    print(f"{steps} steps in {wall:.1f} s ({summary['ms_per_step']:.3g} ms/step), "
          f"CG iterations mean {summary['cg_iterations_mean']:.1f}, max {summary['cg_iterations_max']}")
    print(f"wrote {out}/summary.json and {out}/timeseries.h5")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp.simulate")
