"""``python -m zfwarp.simulate``: run a scene and report what it computed.

    python -m zfwarp.simulate [--config FILE] [--device cpu|cuda] [--out DIR] [--cycles C] [--steps N]
                              [--overwrite | --resume] [--no-progress] [--no-pictures]

The default scene is configs/zebrafish_small.toml: the zebrafish valve at the smallest size that still
opens and closes, one cardiac cycle on a laptop CPU. A scene with an [ib] block immerses a structure
(read from its model_file, or built from [valve] and [tube]); [inlet] drives the inlet lumen with a
ventricular pressure waveform and [outlet] closes the outlet with an RCR model. Writes into DIR:
summary.json, timeseries.h5, model.h5 (a built structure), structure.h5 (leaflet positions at
intervals), fields.h5 (fluid and points, seldom), checkpoint_<step>.h5 (the whole state, the newest few),
vtk/ (ParaView series) and PNG pictures. A run that goes unstable stops with exit code 3 and
DIR/last_good_state.h5; SIGINT or SIGTERM writes a checkpoint and stops with 130 or 143; --resume
continues a stopped or killed run from its newest valid checkpoint (docs/checkpoints.md).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .cli import run
from .config import as_dict
from .errors import ConfigError, InstabilityError, SolverError
from .scene import Scene, load_scene
from .output.recorder import Checkpointer, Recorder
from .units import ML_PER_UL, dyn_cm2_to_mmhg, mmhg_to_dyn_cm2

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "zebrafish_small.toml"
def _parse(argv):
    parser = argparse.ArgumentParser(prog="python -m zfwarp.simulate", description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                        help="scene file (default configs/zebrafish_small.toml)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default cpu)")
    parser.add_argument("--out", type=Path, help="output directory (default: a new runs/<scene>-<date>-<time>)")
    parser.add_argument("--cycles", type=float, help="run this many cardiac cycles instead of the scene's [time]")
    parser.add_argument("--steps", type=int, help="run this many steps instead of the scene's end time")
    parser.add_argument("--overwrite", action="store_true", help="replace the results in an existing --out")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its newest valid checkpoint (same scene file)")
    parser.add_argument("--graph", choices=("auto", "on", "off"), default="auto",
                        help="capture a step once and replay it (a CUDA graph on the GPU): auto (default) where "
                             "the scene and device allow it; the results are the same bit for bit")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-pictures", action="store_true", help="no PNG pictures at the end")
    args = parser.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        raise ConfigError(f"--steps {args.steps}: expected a positive number of steps")
    if args.cycles is not None and not args.cycles > 0:
        raise ConfigError(f"--cycles {args.cycles}: expected a positive number of cycles")
    if args.resume and args.out is None:
        raise ConfigError("--resume: expected --out DIR, the directory of the run to continue")
    if args.resume and args.overwrite:
        raise ConfigError("--resume continues the run in --out, --overwrite replaces it: pass one of them")
    return args


def load_structure(scene: Scene, built: Path | None = None):
    """The scene's structure: (model, where it came from); (None, None) without an [ib] block.

    From [ib] model_file when given (a zfwarp.valve model, checked by ib.load_body), else built
    from [valve] and [tube] (python -m zfwarp.build_valve's construction, in memory), or read from
    ``built``, the model.h5 of the run being resumed: the very structure its first part used.
    """
    if scene.ib is None:
        return None, None
    if scene.ib.model_file:
        from .ib import load_body
        from .valve.model import load_h5

        load_body(scene.ib.model_file)  # one-line messages for a missing or malformed file
        return load_h5(scene.ib.model_file), scene.ib.model_file
    if built is not None and built.is_file():
        from .valve.model import load_h5

        return load_h5(built), f"{built}, built by the run resumed"
    scene.require("valve", command="zfwarp.simulate (an [ib] block without model_file)")
    from .valve.build import build_valve

    started = time.perf_counter()
    built = build_valve(scene.valve, scene.tube, scene_hash=scene.hash)
    return built.model, f"built from [valve] and [tube] in {time.perf_counter() - started:.1f} s"


def duct_reference(scene: Scene, solver) -> float | None:
    """Exact steady flux (cm^3/s) when the scene is a rectangular duct open over both z faces."""
    b = scene.boundary
    if (b.inlet.shape != "full" or b.outlet.shape != "full" or scene.damping.outside_radius_cm > 0
            or scene.inlet is not None or scene.outlet is not None or scene.ib is not None):
        return None
    from .verification.exact import duct_flow_rate

    nx, ny, nz = solver.grid.shape
    h = solver.grid.h_cm
    G = mmhg_to_dyn_cm2(b.inlet.pressure_mmhg - b.outlet.pressure_mmhg) / (nz * h)
    a, c = sorted((nx * h / 2, ny * h / 2))
    return duct_flow_rate(a, c, G, scene.fluid.viscosity_poise)


def _graph_words(sim) -> str:
    if sim.outlet_every_steps == 1:
        return "each step one captured graph"
    return (f"each step one captured graph, a block of {sim.outlet_every_steps} steps one graph where it ends "
            "before the run's next check, sample, snapshot or checkpoint")


def _header(scene: Scene, sim, steps: int, device: str, model_source) -> str:
    from .device import device_description

    grid = sim.fluid.grid
    lines = [f"zfwarp {__version__}: scene '{scene.name}' ({scene.source}), {grid.shape} cells, "
             f"h = {grid.h_cm * 1e4:g} um, dt = {sim.dt_s:g} s, {steps} steps, {scene.precision}, "
             f"{device_description(device)}, " + (_graph_words(sim) if sim.graph else
                                                   f"launched step by step ({sim.graph_obstacle() or '--graph off'})")]
    if sim.integrator is not None:
        lines.append(f"structure: {sim.structure.n_points} points, {sim.structure.link_ends.shape[0]} links, "
                     f"{sim.structure.target_point.shape[0]} targets ({model_source}); delta {scene.ib.delta}, "
                     f"{scene.ib.scheme} rule")
    if sim.waveform is not None:
        stats = sim.waveform.stats_mmhg()
        lines.append(f"inlet: P_V from {sim.waveform.source} ({sim.waveform.n_terms} Fourier terms), cycle "
                     f"{sim.cycle_s:g} s, min / max / mean {stats['min']:.3f} / {stats['max']:.3f} / "
                     f"{stats['mean']:.3f} mmHg")
    if scene.outlet is not None:
        p = sim.outlet.params
        how = "derived from the data (fsi.md 5)" if scene.outlet.parameters == "derived" else "given"
        lines.append(f"outlet: RCR {how}: R_p = {p.r_p_dyn_s_cm5:.5g} dyn s/cm^5, C = {p.c_cm5_dyn:.5g} cm^5/dyn, "
                     f"R_d = {p.r_d_dyn_s_cm5:.5g} dyn s/cm^5 (paper prints R_p = 1.3e4; see docs/boundary.md)")
        if scene.outlet.startup:
            held = "held at" if scene.outlet.hold_windkessel_in_startup else "integrated from"
            lines.append(f"outlet start-up: P_out = P_V, then a ramp to the Windkessel until t_on = "
                         f"{sim.outlet.t_on_s:g} s, its P_wk {held} {scene.outlet.p_wk_initial_mmhg:g} mmHg")
    return "\n".join(lines)


def _resume_point(args, scene: Scene):
    """The checkpoint ``--resume`` continues from (None without it), found before the structure is
    built, so that a wrong --out fails at once."""
    if not args.resume:
        return None
    from .output.checkpoint import load_latest_checkpoint

    return load_latest_checkpoint(args.out, scene.hash, require=True)


def _start(args, scene: Scene, device: str, resumed):
    """The simulation at its first step (the checkpoint's state when resumed), the output directory
    and the number of steps; the structure's source for the header."""
    from .output import prepare_output_dir
    from .simulation import Simulation

    model, model_source = load_structure(scene, args.out / "model.h5" if resumed else None)
    sim = Simulation(scene, device, model, graph={"auto": None, "on": True, "off": False}[args.graph])
    if sim.dt_s > sim.fluid.max_stable_dt():
        raise ConfigError(f"{scene.source} [time] dt_s = {sim.dt_s:g}: above the explicit viscous limit "
                          f"h^2 / (6 nu) = {sim.fluid.max_stable_dt():.3g} s")
    steps = args.steps or sim.steps_for(sim.end_time_s(args.cycles))
    if resumed is None:
        out = prepare_output_dir(args.out, scene.name, args.overwrite)  # once the inputs are known to be good
        if model is not None and not scene.ib.model_file:
            from .valve.model import save_h5

            save_h5(model, out / "model.h5")
        if sim.waveform is not None:
            sim.waveform.write(out / "inlet_waveform_coefficients.txt")
        return sim, out, steps, model_source
    if resumed.step > steps:
        raise ConfigError(f"--resume: {resumed.path} is at step {resumed.step}, past this run's {steps} steps; "
                          "pass --steps or --cycles to run at least that far")
    try:
        sim.load_state_dict({**resumed.arrays, **resumed.scalars})
    except ValueError as err:
        raise ConfigError(f"--resume: {resumed.path}: {err}; expected a checkpoint of this scene's run") from None
    return sim, args.out, steps, model_source


def _series_attrs(scene: Scene, sim) -> dict:
    attrs = {"scene": scene.name, "scene_hash": scene.hash, "scene_config": as_dict(scene),
             "density_g_cm3": scene.fluid.density_g_cm3, "viscosity_poise": scene.fluid.viscosity_poise}
    if sim.cycle_s is not None:
        attrs["cycle_s"] = sim.cycle_s
    if sim.annulus_radius_cm is not None:
        attrs["tube_radius_cm"] = sim.annulus_radius_cm
    return attrs


def _time_loop(sim, recorder: Recorder, checkpointer: Checkpointer, steps: int, progress: bool) -> None:
    """Steps from the simulation's step count to ``steps``: checks, records, checkpoints, and the
    answer to SIGINT/SIGTERM (a checkpoint after the step, then Interrupted)."""
    from tqdm import tqdm

    from .output.signals import StopRequest
    from .stability import LastGoodState, StabilityMonitor

    scene, dt, out = sim.scene, sim.dt_s, checkpointer.out
    monitor = StabilityMonitor.from_config(scene.stability)
    first = sim.step_count + 1
    last_good = LastGoodState(sim)  # on the device; read back only if the run fails
    last_good.capture(first - 1, sim.time_s)
    bar = tqdm(total=steps, initial=first - 1, unit="step", disable=not progress, dynamic_ncols=True)
    stopped = None
    # the steps at which the loop reads the device (checks, samples, snapshots, checkpoints) end the
    # chunks that Simulation.advance may run as graphs of whole outlet blocks
    intervals = [monitor.every, *recorder.every.values()]
    try:
        with StopRequest() as stop:
            n = first - 1
            while n < steps:
                stop_at = min([steps] + [(n // every + 1) * every for every in intervals])
                try:
                    records = sim.advance(stop_at - n)
                except SolverError as err:
                    raise InstabilityError(f"unstable at step {sim.step_count}, t = {sim.time_s:.6g} s: "
                                           f"{err}") from None
                for record in records:
                    n += 1
                    speed = None
                    if n % recorder.every["sample"] == 0 or monitor.due(n) or n == steps:
                        # reduced on the device (three numbers read back), then copied device to device
                        speed = monitor.check(n, sim.time_s, dt, sim.fluid.state.velocity,
                                              sim.integrator.structure.positions if sim.integrator is not None
                                              else None)
                        last_good.capture(n, sim.time_s)
                    if recorder.after_step(n, record, speed):
                        bar.set_postfix_str(f"t={sim.time_s * 1e3:.2f} ms "
                                            f"P_V={dyn_cm2_to_mmhg(record.p_v_dyn_cm2):.3f} "
                                            f"P_Ao={dyn_cm2_to_mmhg(record.p_ao_dyn_cm2):.3f} mmHg "
                                            f"Q={record.q_valve_ml_s / ML_PER_UL:.3g} ul/s")
                bar.update(len(records))
                if n % recorder.every["checkpoint"] == 0 or n == steps or stop.requested:
                    path = checkpointer.write(n)
                if stop.requested:
                    stopped = signal.Signals(stop.signal).name
                    raise stop.error(f"at step {n}, t = {sim.time_s:.6g} s; wrote {path}: continue with --resume")
    except InstabilityError:
        stopped = "unstable"
        # what was computed up to the last good check is kept (every time-series row is at a check)
        last_good.write(out / "last_good_state.h5", scene.hash)
        print(f"wrote the last good state (step {last_good.step}) to {out}/last_good_state.h5 and the time "
              f"series up to it to {out}/timeseries.h5", file=sys.stderr)
        raise
    finally:
        bar.close()
        recorder.close(stopped)


def main(argv=None) -> int:
    args = _parse(argv)
    scene = load_scene(args.config)
    scene.require("grid", "fluid", "time", command="zfwarp.simulate")
    from .device import device_description, resolve_device
    from .output import write_json

    resumed = _resume_point(args, scene)
    device = resolve_device(args.device)
    sim, out, steps, model_source = _start(args, scene, device, resumed)
    recorder = Recorder(sim, out, steps, _series_attrs(scene, sim), resumed)
    checkpointer = Checkpointer(sim, recorder, out, resumed)
    print(_header(scene, sim, steps, device, model_source), flush=True)
    if resumed is not None:
        print(f"resumed from {resumed.path} (step {resumed.step}, t = {sim.time_s:.6g} s)", flush=True)
    _time_loop(sim, recorder, checkpointer, steps, not args.no_progress)
    wall = checkpointer.wall_time_s()

    iterations = sim.fluid.poisson.iterations
    summary = {
        "scene": scene.name, "scene_hash": scene.hash, "scene_file": str(scene.source), "zfwarp": __version__,
        "device": device_description(device), "precision": scene.precision, "cells": list(sim.fluid.grid.shape),
        "h_cm": sim.fluid.grid.h_cm, "dt_s": sim.dt_s, "steps": steps, "time_s": sim.time_s, "wall_time_s": wall,
        "ms_per_step": 1e3 * wall / steps, "graph": sim.graph, "steps_in_block_graphs": sim.block_graph_steps,
        "cg_iterations_mean": float(np.mean(iterations)),
        "cg_iterations_max": int(np.max(iterations)), "q_outlet_ul_s": sim.last.q_outlet_ml_s / ML_PER_UL,
    }
    if checkpointer.resumed_from:
        summary["resumed_from_steps"] = checkpointer.resumed_from
    if sim.integrator is not None:
        moved = np.linalg.norm(sim.positions_numpy() - sim.model.points_cm, axis=1)
        summary.update({"structure_points": int(moved.size), "delta": scene.ib.delta, "scheme": scene.ib.scheme,
                        "max_point_displacement_um": float(moved.max() * 1e4),
                        "model_file": scene.ib.model_file or str(out / "model.h5")})
    reference = duct_reference(scene, sim.fluid)
    if reference is not None:
        summary["q_exact_steady_ul_s"] = reference / ML_PER_UL
        summary["q_relative_error"] = summary["q_outlet_ul_s"] / summary["q_exact_steady_ul_s"] - 1.0
    comparison = ""
    if sim.cycle_s is not None and hasattr(sim.model, "point_kind"):  # a valve driven through cycles
        from .report import valve_report

        metrics, comparison = valve_report(out, sim.model)
        summary.update(metrics)
    write_json(out / "summary.json", summary)

    print(f"outlet flow Q = {summary['q_outlet_ul_s']:.6g} ul/s at t = {sim.time_s * 1e3:.4g} ms")
    if reference is not None:
        print(f"exact steady duct flow {summary['q_exact_steady_ul_s']:.6g} ul/s: relative difference "
              f"{summary['q_relative_error']:+.2%} (second order in h; see docs/fluid.md)")
    if comparison:
        print(comparison)
    print(f"{steps} steps in {wall:.1f} s ({summary['ms_per_step']:.3g} ms/step), "
          f"CG iterations mean {summary['cg_iterations_mean']:.1f}, max {summary['cg_iterations_max']}")
    if scene.output.pictures and not args.no_pictures and sim.integrator is not None:
        for line in _pictures(out):
            print(line)
    print(f"wrote {out}/")
    return 0


def _pictures(out: Path) -> list[str]:
    """The VTK series and the PNGs, where pyvista and matplotlib are installed."""
    import importlib.util

    missing = [m for m in ("pyvista", "matplotlib") if importlib.util.find_spec(m) is None]
    if missing:
        return [f"no VTK series or pictures here ({', '.join(missing)} not installed): run python -m zfwarp.pictures "
                f"{out} where they are"]
    from .output.export import export_vtk
    from .output.pictures import make_pictures

    frames = export_vtk(out)
    report = make_pictures(out)
    lines = [f"wrote {frames} VTK snapshots to {out}/vtk/ and {len(report['written'])} pictures to {out}/pictures/"]
    lines += [f"skipped {name}.png: {reason}" for name, reason in report["skipped"].items()]
    if report["metrics_error"]:
        lines.append(report["metrics_error"])
    return lines


if __name__ == "__main__":
    run(main, "zfwarp.simulate")
