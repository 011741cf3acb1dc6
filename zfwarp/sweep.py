"""``python -m zfwarp.sweep``: run every point of a sweep file as a Dask task (docs/sweeps.md).

    python -m zfwarp.sweep SWEEP.toml [--out DIR] [--scheduler ADDRESS | --workers N | --gpus N]
                           [--overwrite] [--no-progress]

Writes DIR/results.csv (one row per point: parameters, every number of its summary, status, error),
DIR/sweep.png (each metric against each parameter), DIR/waveforms.h5 for simulate sweeps, and
DIR/points/<scene hash>/ (scene.toml, result.json). A failed point is recorded with its error and
the others go on; running the same sweep into the same DIR again skips the points already done.
Exit code 0 when every point succeeded, 1 when some failed, 2 for bad input.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.output import write_json
from zfwarp.studies.cluster import add_arguments, check_resources, client_for
from zfwarp.studies.sweep_results import rows, write_chart, write_table, write_waveforms
from zfwarp.studies.sweep_spec import load_sweep
from zfwarp.studies.sweep_tasks import run_points

MARKER = "sweep.json"


def _parse(argv):
    parser = command_parser("zfwarp sweep", __doc__, "zfwarp sweep configs/sweeps/alpha_beta.toml --out sweep --workers 2")
    parser.add_argument("sweep", type=Path, help="sweep file (TOML; see docs/sweeps.md)")
    parser.add_argument("--out", type=Path, help="output directory (default runs/sweep-<sweep file name>; "
                        "running again into it skips the points already done)")
    parser.add_argument("--overwrite", action="store_true", help="delete DIR's earlier results and start afresh")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_arguments(parser)
    return parser.parse_args(argv)


def check_results_dir(path: Path, identity: dict, overwrite: bool) -> None:
    """``path`` may take the sweep: new, or one this same kind of sweep wrote before (to resume), or --overwrite."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and not overwrite and any(path.iterdir()):
        marker = path / MARKER
        earlier = json.loads(marker.read_text())["identity"] if marker.is_file() else None
        if earlier != identity:
            what = f"results of another sweep ({earlier})" if earlier else "results that are not a sweep's"
            raise ConfigError(f"--out {path}: already holds {what}; expected a new directory or the same sweep's "
                              "(pass --overwrite to replace them)")


def open_results_dir(path: Path, identity: dict, overwrite: bool) -> None:
    check_results_dir(path, identity, overwrite)
    if path.is_dir() and overwrite:
        shutil.rmtree(path)
    try:
        (path / "points").mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {path}: cannot create the directory ({err.strerror})") from None
    if not (path / MARKER).is_file():  # from the start, so that an interrupted sweep can be resumed
        write_json(path / MARKER, {"identity": identity})


def _identity(sweep) -> dict:
    """What must agree for a directory's earlier points to count as this sweep's."""
    return {"command": sweep.options.command, "device": sweep.options.device}


def run_sweep(sweep, out: Path, client, *, overwrite: bool = False, progress: bool = True) -> dict:
    """Run ``sweep`` on ``client`` into ``out``; returns the summary written to out/sweep.json."""
    from tqdm import tqdm

    options = sweep.options
    identity = _identity(sweep)
    check_resources(client, sweep.resources)
    open_results_dir(out, identity, overwrite)
    started = time.perf_counter()
    with tqdm(total=len(sweep.points), unit="point", disable=not progress, dynamic_ncols=True) as bar:
        records, reused = run_points(client, options.command, sweep.points, out / "points", device=options.device,
                                     resources=sweep.resources, bar=bar)
    wall = time.perf_counter() - started

    table = rows(sweep, records)
    write_table(out / "results.csv", sweep, table)
    title = f"{Path(sweep.source).name} ({options.command})"
    write_chart(out / "sweep.png", sweep, table, title)
    waveforms = write_waveforms(out / "waveforms.h5", sweep, out / "points") if options.command == "simulate" else 0
    failed = [row for row in table if row["status"] != "ok"]
    summary = {"identity": identity, "sweep_file": sweep.source, "description": options.description,
               "parameters": list(sweep.parameters), "points": len(table), "failed": len(failed),
               "done_before": reused, "ran": len(table) - reused, "wall_time_s": round(wall, 2),
               "workers": len(client.scheduler_info()["workers"]), "resources_per_task": sweep.resources,
               "waveforms": waveforms,
               "failures": [{"index": row["index"], "error": row["error"]} for row in failed]}
    write_json(out / MARKER, summary)
    return summary


def main(argv=None) -> int:
    args = _parse(argv)
    sweep = load_sweep(args.sweep)
    out = args.out or Path("runs") / f"sweep-{args.sweep.stem}"
    check_results_dir(out, _identity(sweep), args.overwrite)  # before a cluster is started for nothing
    with client_for(args) as (client, where):
        print(f"{len(sweep.points)} {sweep.options.command} points of {', '.join(sweep.parameters)} on {where}")
        summary = run_sweep(sweep, out, client, overwrite=args.overwrite, progress=not args.no_progress)
    print(f"{summary['points']} points: {summary['ran']} ran, {summary['done_before']} done before, "
          f"{summary['failed']} failed; {summary['wall_time_s']:.1f} s on {summary['workers']} workers")
    for failure in summary["failures"]:
        print(f"  point {failure['index']} failed: {failure['error']}")
    print(f"wrote {out}/results.csv and {out}/sweep.png" + (" and waveforms.h5" if summary["waveforms"] else ""))
    return 1 if summary["failed"] else 0


if __name__ == "__main__":
    run(main, "zfwarp sweep")
