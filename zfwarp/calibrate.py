"""``python -m zfwarp.calibrate``: find construction parameters that give a target valve geometry.

    python -m zfwarp.calibrate [--config FILE] [--parameters valve.alpha_dyn,valve.beta_dyn]
        [--start 3.5e5,1.8e4] [--target free_edge_length_um=571] [--target leaflet_height_um=169]
        [--n 96,192] [--check-n 384] [--out DIR] [--overwrite] [--scheduler ADDRESS | --workers N]

What the paper's authors did by trial and error, by least squares over builds of the valve on Dask
(``zfwarp.studies.calibration``, whose docstring gives the method), at each N of --n in turn
(docs/sweeps.md measures how the geometry depends on N). --check-n builds the answer once more.
Writes DIR/calibration.json (answer, path, evaluations), DIR/calibration.csv (every evaluation),
DIR/calibration.png (the path) and DIR/points/ (every evaluation's scene and result).
"""

from __future__ import annotations

import csv
import functools
import time
from pathlib import Path

import numpy as np

from zfwarp.build_valve import DEFAULT_SCENE
from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.config.scene import load_scene, scene_table
from zfwarp.output import prepare_output_dir, write_json
from zfwarp.studies.calibration import PAPER_TARGETS, Evaluations, calibrate, write_chart
from zfwarp.studies.cluster import add_arguments, client_for
from zfwarp.studies.sweep_spec import key_type, make_point



def _floats(text: str, flag: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"{flag} {text}: expected numbers separated by commas") from None


def _parse(argv):
    parser = command_parser("zfwarp calibrate", __doc__, "zfwarp calibrate --start 4.1e5,1.4e4")
    parser.add_argument("--scene", "--config", dest="scene", default=DEFAULT_SCENE,
                        help="base scene: a file or a shipped scene's name (default zebrafish)")
    parser.add_argument("--parameters", default="valve.alpha_dyn,valve.beta_dyn",
                        help="scene keys to calibrate, comma-separated (default valve.alpha_dyn,valve.beta_dyn)")
    parser.add_argument("--start", help="their starting values, comma-separated (default: the scene's)")
    parser.add_argument("--target", action="append", metavar="METRIC=VALUE",
                        help="a build_valve summary number and its goal; repeat for several "
                             "(default free_edge_length_um=571 and leaflet_height_um=169, the paper's)")
    parser.add_argument("--n", default="96,192", help="N (n_circumferential) of each stage, comma-separated")
    parser.add_argument("--check-n", type=int, help="build the answer once more at this N and report it")
    parser.add_argument("--tolerance-um", type=float, default=0.01,
                        help="a stage ends at a build within this of every target (default 0.01 um)")
    parser.add_argument("--max-evaluations", type=int, default=40, help="optimizer steps per stage (default 40)")
    parser.add_argument("--out", type=Path, help="output directory (default: a new runs/calibration-<date>-<time>)")
    parser.add_argument("--overwrite", action="store_true", help="replace the results in an existing --out")
    add_arguments(parser)
    args = parser.parse_args(argv)
    args.parameters = args.parameters.split(",")
    for key in args.parameters:
        if key_type(key, "--parameters") is not float:
            raise ConfigError(f"--parameters {key}: expected a key whose value is a number (a float)")
    args.n = [int(v) for v in _floats(args.n, "--n")]
    args.targets = dict(PAPER_TARGETS)
    if args.target:
        args.targets = {}
        for item in args.target:
            metric, _, value = item.partition("=")
            args.targets[metric] = _floats(value, f"--target {item}")[0] if value else None
            if args.targets[metric] is None:
                raise ConfigError(f"--target {item}: expected METRIC=VALUE, e.g. free_edge_length_um=571")
    return args


def main(argv=None) -> int:
    args = _parse(argv)
    scene = load_scene(args.scene)
    scene.require("valve", command="zfwarp.calibrate")
    base = scene_table(scene.source)
    scene_values = [float(functools.reduce(getattr, key.split("."), scene)) for key in args.parameters]
    start = np.array(_floats(args.start, "--start") if args.start else scene_values)
    if len(start) != len(args.parameters) or not np.all(start > 0):
        raise ConfigError(f"--start {args.start}: expected {len(args.parameters)} positive numbers, one per "
                          f"parameter ({', '.join(args.parameters)})")
    for n in args.n + ([args.check_n] if args.check_n else []):  # every stage's scene is checked before any runs
        make_point(base, {"valve.n_circumferential": n, **dict(zip(args.parameters, start.tolist()))}, 0,
                   scene.source)
    out = prepare_output_dir(args.out, "calibration", args.overwrite)

    started = time.perf_counter()
    with client_for(args) as (client, where):
        print(f"calibrating {', '.join(args.parameters)} from {start.tolist()} toward {args.targets} at N = "
              f"{args.n} on {where}")
        evaluations = Evaluations(client, base, args.parameters, args.targets, out / "points", scene.source)
        evaluations.tolerance_um = args.tolerance_um
        stages = calibrate(evaluations, start, args.n, args.max_evaluations)
        check = None
        if args.check_n:
            evaluations.n = args.check_n
            (record,) = evaluations.build([np.array(list(stages[-1]["parameters"].values()))], "check")
            check = {"n_circumferential": args.check_n, "status": record["status"], "error": record["error"],
                     "metrics": {m: record["metrics"].get(m) for m in args.targets}}
    wall = time.perf_counter() - started

    result = {"base_scene": scene.source, "parameters": args.parameters, "start": start.tolist(),
              "scene_values": scene_values, "targets": args.targets, "stages": stages, "check": check,
              "builds": len(evaluations.log), "wall_time_s": round(wall, 1), "cluster": where,
              "path": evaluations.log}
    write_json(out / "calibration.json", result)
    with (out / "calibration.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(evaluations.log[0]))
        writer.writeheader()
        writer.writerows(evaluations.log)
    write_chart(out / "calibration.png", evaluations.log, args.parameters, args.targets, scene_values)

    for stage in stages:
        found = ", ".join(f"{k} = {v:.6g}" for k, v in stage["parameters"].items())
        reached = ", ".join(f"{m} = {v:.2f}" for m, v in stage["metrics"].items())
        print(f"N = {stage['n_circumferential']}: {found} -> {reached} ({stage['builds']} builds)")
    if check:
        print(f"check at N = {check['n_circumferential']}: " + (", ".join(
            f"{m} = {v:.2f}" for m, v in check["metrics"].items()) if check["status"] == "ok" else check["error"]))
    print(f"{len(evaluations.log)} builds in {wall:.1f} s; wrote {out}/calibration.json, calibration.csv, "
          "calibration.png")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp calibrate")
