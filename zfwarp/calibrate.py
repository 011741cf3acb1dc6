"""``python -m zfwarp.calibrate``: find construction parameters that give a target valve geometry.

    python -m zfwarp.calibrate [--config FILE] [--parameters valve.alpha_dyn,valve.beta_dyn]
        [--start 3.5e5,1.8e4] [--target free_edge_length_um=571] [--target leaflet_height_um=169]
        [--n 96,192] [--check-n 384] [--out DIR] [--overwrite] [--scheduler ADDRESS | --workers N]

What the paper's authors did by trial and error: scipy's least_squares (trust region) moves the
parameters (in log, so that all are of size 1) until the built valve's metrics meet the targets
(in um). Every evaluation is a build_valve task on Dask; the finite-difference Jacobian's builds run
at once, one per parameter. At each N of --n in turn, starting from the previous N's answer: a
coarse N finds the neighbourhood cheaply, a finer one corrects for the discretization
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
from zfwarp.config.errors import ConfigError, ZfwarpError
from zfwarp.config.scene import load_scene, scene_table
from zfwarp.output import prepare_output_dir, write_json
from zfwarp.studies.cluster import add_arguments, client_for
from zfwarp.studies.sweep_spec import key_type, make_point
from zfwarp.sweep import run_points

PAPER_TARGETS = {"free_edge_length_um": 571.0, "leaflet_height_um": 169.0}
FD_STEP = 1e-4          # forward-difference step in log(parameter): 0.01 %
PENALTY_UM = 1e3        # residual of a trial valve that cannot be built: far off, so the trust region shrinks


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


class _Reached(Exception):
    """A build met every target within the tolerance: the stage ends there."""

    def __init__(self, u):
        super().__init__()
        self.u = u


class Evaluations:
    """Builds of the base scene at given parameter values, as Dask tasks; remembers every one in order."""

    def __init__(self, client, base: dict, names: list[str], targets: dict, points_dir: Path, where: str):
        self.client, self.base, self.names, self.targets = client, base, names, targets
        self.points_dir, self.where = points_dir, where
        self.log: list[dict] = []
        self.seen: set[str] = set()
        self.n = None
        self.tolerance_um = 0.0

    def build(self, xs: list[np.ndarray], role: str) -> list[dict]:
        values = [{"valve.n_circumferential": self.n, **{k: float(v) for k, v in zip(self.names, x)}} for x in xs]
        points = [make_point(self.base, v, len(self.log) + i, self.where) for i, v in enumerate(values)]
        records, _ = run_points(self.client, "build_valve", points, self.points_dir)
        found = [records[p.hash] for p in points]
        for point, record in zip(points, found):
            if point.hash in self.seen:  # the Jacobian's base point is the step just taken: built once
                continue
            self.seen.add(point.hash)
            self.log.append({"evaluation": len(self.log), "role": role, "n_circumferential": self.n,
                             **{k: point.values[k] for k in self.names}, "status": record["status"],
                             **{m: record["metrics"].get(m) for m in self.targets}, "error": record["error"],
                             "scene_hash": point.hash})
        return found

    def residual(self, record: dict) -> np.ndarray:
        for metric in self.targets:
            if metric not in record["metrics"]:
                raise ConfigError(f"--target {metric}: not a number of the build's summary (expected one of: "
                                  f"{', '.join(sorted(record['metrics']))})")
        return np.array([record["metrics"][m] - goal for m, goal in self.targets.items()])

    def fun(self, u: np.ndarray) -> np.ndarray:
        (record,) = self.build([np.exp(u)], "step")
        if record["status"] != "ok":
            return np.full(len(self.targets), PENALTY_UM)
        residual = self.residual(record)
        if np.abs(residual).max() <= self.tolerance_um:
            raise _Reached(u)
        return residual

    def jac(self, u: np.ndarray) -> np.ndarray:
        shifted = [u] + [u + FD_STEP * e for e in np.eye(len(u))]
        found = self.build([np.exp(s) for s in shifted], "jacobian")
        for record, s in zip(found, shifted):
            if record["status"] != "ok":
                values = ", ".join(f"{k} = {v:.6g}" for k, v in zip(self.names, np.exp(s)))
                raise ZfwarpError(f"the build at {values} (N = {self.n}) failed: {record['error']}")
        r0 = self.residual(found[0])
        return np.column_stack([(self.residual(r) - r0) / FD_STEP for r in found[1:]])


def calibrate(evaluations: Evaluations, start: np.ndarray, stages: list[int], max_evaluations: int) -> list[dict]:
    from scipy.optimize import least_squares
    u, results = np.log(start), []
    for n in stages:
        evaluations.n = n
        first = len(evaluations.log)
        try:
            fit = least_squares(evaluations.fun, u, jac=evaluations.jac, method="trf", x_scale=1.0,
                                xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=max_evaluations)
            u, message = fit.x, fit.message
        except _Reached as reached:
            u, message = reached.u, f"every target met within {evaluations.tolerance_um:g} um"
        (final,) = evaluations.build([np.exp(u)], "answer")
        results.append({"n_circumferential": n, "parameters": dict(zip(evaluations.names, np.exp(u).tolist())),
                        "metrics": {m: final["metrics"].get(m) for m in evaluations.targets},
                        "residual_um": float(np.abs(evaluations.residual(final)).max()),
                        "builds": len(evaluations.log) - first, "message": message})
    return results


def write_chart(path: Path, log: list[dict], names: list[str], targets: dict, scene_values: list[float]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [row for row in log if row["status"] == "ok" and row["role"] != "jacobian"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for n in sorted({row["n_circumferential"] for row in ok}):
        path_n = [row for row in ok if row["n_circumferential"] == n]
        left.plot([r[names[0]] for r in path_n], [r[names[-1]] for r in path_n], "o-", ms=4, label=f"N = {n}")
        error = [max(abs(r[m] - g) for m, g in targets.items()) for r in path_n]
        right.semilogy([r["evaluation"] for r in path_n], error, "o-", ms=4, label=f"N = {n}")
    left.plot(scene_values[0], scene_values[-1], "k*", ms=12, label="scene (paper) values")
    left.set_xlabel(names[0])
    left.set_ylabel(names[-1])
    left.legend(fontsize=8)
    left.set_title("path of the trial points", fontsize=9)
    right.set_xlabel("build (evaluation) number")
    right.set_ylabel("max |metric - target| (um)")
    right.set_title("distance to " + ", ".join(f"{m} = {g:g}" for m, g in targets.items()), fontsize=8)
    right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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
