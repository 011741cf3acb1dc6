"""``python -m zfwarp.simulate``: run a scene and report what it computed.

    python -m zfwarp.simulate [--scene NAME|FILE] [--device auto|cpu|cuda] [--out DIR] [--cycles C] [--steps N]
                              [--overwrite | --resume] [--wall-time-limit S] [--no-progress] [--no-pictures]

The default scene is zebrafish_small (configs/zebrafish_small.toml): the zebrafish valve at the smallest size that still
opens and closes, one cardiac cycle on a laptop CPU. A scene with an [ib] block immerses a structure
(read from its model_file, or built from [valve] and [tube]); [inlet] drives the inlet lumen with a
ventricular pressure waveform and [outlet] closes the outlet with an RCR model. Writes into DIR:
summary.json, timeseries.h5, model.h5 (a built structure), structure.h5 (leaflet positions at
intervals), fields.h5 (fluid and points, seldom), checkpoint_<step>.h5 (the whole state, the newest few),
vtk/ (ParaView series) and PNG pictures. A run that goes unstable stops with exit code 3 and
DIR/last_good_state.h5; SIGINT or SIGTERM writes a checkpoint and stops with 130 or 143, the wall-time
limit with 75; --resume continues a stopped or killed run from its newest valid checkpoint
(docs/checkpoints.md). DIR/run.log keeps the command line, the versions, the device, the progress
lines, what the run printed and the error it stopped with (a resumed run appends to it). The command
is wiring over the public API (``zfwarp.timestepping``).
"""

from __future__ import annotations

import logging
from pathlib import Path

from zfwarp.cli import LOG, command_parser, echo, run, run_log
from zfwarp.config.device import device_description, resolve_device
from zfwarp.config.errors import ConfigError
from zfwarp.config.scene import load_scene
from zfwarp.info import version_line
from zfwarp.output import prepare_output_dir, write_json
from zfwarp.output.checkpoint import load_latest_checkpoint
from zfwarp.output.export import run_pictures
from zfwarp.output.progress import Progress
from zfwarp.output.report import valve_report
from zfwarp.output.summary import closing_lines, cost_line, header, run_summary, series_attrs
from zfwarp.output.writers import Checkpointer, scene_writers
from zfwarp.structure.leaflets import is_valve
from zfwarp.structure.model import save_h5
from zfwarp.timestepping import FSIModel, Simulation, scene_structure
from zfwarp.timestepping.model import scene_end_time_s
from zfwarp.timestepping.simulation import WallTimeStop
from zfwarp.timestepping.stability import StabilityMonitor


def _parse(argv):
    parser = command_parser("zfwarp simulate", __doc__, "zfwarp simulate --scene zebrafish_small --device cpu --out runs/small")
    parser.add_argument("--scene", "--config", dest="scene", default="zebrafish_small",
                        help="a scene file, or a shipped scene's name (default zebrafish_small)")
    parser.add_argument("--device", default="auto",
                        help="auto (CUDA where present, else the CPU), cpu, cuda or cuda:N")
    parser.add_argument("--out", type=Path, help="output directory (default: a new runs/<scene>-<date>-<time>)")
    parser.add_argument("--cycles", type=float, help="run this many cardiac cycles instead of the scene's [time]")
    parser.add_argument("--steps", type=int, help="run this many steps instead of the scene's end time")
    parser.add_argument("--overwrite", action="store_true", help="replace the results in an existing --out")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its newest valid checkpoint (same scene file)")
    parser.add_argument("--wall-time-limit", type=float, metavar="S",
                        help="stop with a checkpoint after S seconds of stepping (exit code 75; go on with --resume)")
    parser.add_argument("--graph", choices=("auto", "on", "off"), default="auto",
                        help="capture a step once and replay it (a CUDA graph on the GPU): auto (default) where "
                             "the scene and device allow it; the results are the same bit for bit on the CPU, and on CUDA "
                             "to the rounding of its atomic sums, which varies from run to run anyway")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines")
    parser.add_argument("--no-pictures", action="store_true", help="no PNG pictures at the end")
    args = parser.parse_args(argv)
    checks = [(args.steps is not None and args.steps < 1, f"--steps {args.steps}: expected a positive number"),
              (args.cycles is not None and not args.cycles > 0, f"--cycles {args.cycles}: expected a positive number"),
              (args.wall_time_limit is not None and not args.wall_time_limit > 0,
               f"--wall-time-limit {args.wall_time_limit}: expected a positive number of seconds"),
              (args.resume and args.out is None, "--resume: expected --out DIR, the directory of the run to continue"),
              (args.resume and args.overwrite,
               "--resume continues the run in --out, --overwrite replaces it: pass one of them")]
    for failed, message in checks:
        if failed:
            raise ConfigError(message)
    return args


def _model(args, scene, device, resumed):
    """The model at its first step (the checkpoint's state when resumed), its output directory, the
    run's steps and where its structure came from."""
    structure, source = scene_structure(scene, args.out / "model.h5" if resumed else None)
    model = FSIModel.from_scene(scene, device=device, structure=structure,
                                graph={"auto": None, "on": True, "off": False}[args.graph])
    if model.dt_s > model.fluid.max_stable_dt():
        raise ConfigError(f"{scene.source} [time] dt_s = {model.dt_s:g}: above the explicit viscous limit "
                          f"h^2 / (6 nu) = {model.fluid.max_stable_dt():.3g} s")
    steps = args.steps or model.steps_for(scene_end_time_s(scene, args.cycles))
    if resumed is None:
        out = prepare_output_dir(args.out, scene.name, args.overwrite)  # once the inputs are known to be good
        if structure is not None and not scene.ib.model_file:
            save_h5(structure, out / "model.h5")
        if scene.inlet is not None:
            model.inlet.write(out / "inlet_waveform_coefficients.txt")
        return model, out, steps, source
    if resumed.step > steps:
        raise ConfigError(f"--resume: {resumed.path} is at step {resumed.step}, past this run's {steps} steps; "
                          "pass --steps or --cycles to run at least that far")
    try:
        model.load_state_dict({**resumed.arrays, **resumed.scalars})
    except ValueError as err:
        raise ConfigError(f"--resume: {resumed.path}: {err}; expected a checkpoint of this scene's run") from None
    return model, args.out, steps, source


def main(argv=None) -> int:
    args = _parse(argv)
    scene = load_scene(args.scene)
    scene.require("grid", "fluid", "time", command="zfwarp.simulate")
    resumed = load_latest_checkpoint(args.out, scene.hash, require=True) if args.resume else None
    model, out, steps, source = _model(args, scene, resolve_device(args.device), resumed)
    with run_log(out / "run.log", "zfwarp simulate", argv, append=resumed is not None):
        return _run(args, scene, model, out, steps, source, resumed)


def _run(args, scene, model, out, steps, source, resumed) -> int:
    LOG.debug("%s; device %s (%s); output %s", version_line(), model.device, device_description(model.device), out)
    writers = scene_writers(scene, model, out, steps, series_attrs(scene, model), resumed)
    checkpointer = next(w for w in writers if isinstance(w, Checkpointer))
    if not args.no_progress:
        # -q: the lines instead of the bar, which the console then leaves out and the run log keeps
        writers.insert(0, Progress(steps, model.step_count, terminal=False if args.log_level > logging.INFO else None))
    callbacks = [StabilityMonitor.from_scene(scene)]
    if args.wall_time_limit is not None:
        callbacks.append(WallTimeStop(args.wall_time_limit))
    sim = Simulation(model, stop_step=steps, writers=writers, callbacks=callbacks)
    echo(header(scene, model, steps, source))
    if resumed is not None:
        echo(f"resumed from {resumed.path} (step {resumed.step}, t = {model.time_s:.6g} s)")
    sim.run()
    summary = run_summary(scene, sim, checkpointer.wall_time_s(), checkpointer.resumed_from)
    comparison = ""
    if model.cycle_s is not None and is_valve(model.structure_model):
        metrics, comparison = valve_report(out, model.structure_model)
        summary.update(metrics)
    write_json(out / "summary.json", summary)
    lines = closing_lines(summary) + ([comparison] if comparison else []) + [cost_line(summary)]
    if scene.output.pictures and not args.no_pictures and model.integrator is not None:
        lines += run_pictures(out)
    echo("\n".join(lines + [f"wrote {out}/"]))
    return 0


if __name__ == "__main__":
    run(main, "zfwarp simulate")
