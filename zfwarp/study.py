"""``python -m zfwarp.study STUDY.toml``: accuracy against cost of scene variants, or the stability map.

    python -m zfwarp.study STUDY.toml [--out DIR] [--add-run [LABEL=]DIR ...] [--reference LABEL]
                           [--workers N | --scheduler ADDRESS | --gpus N] [--overwrite] [--chart-only | --write-scenes]

An accuracy study (docs/studies.md) runs every variant of a base scene over a measurement window
and writes DIR/study.csv and DIR/study.json (per run: device, wall time, ms/step, the window's
flows, volumes and pressures, their differences from the reference, the relative L2 error of the
valve flow Q(t) against the reference, and the run that dominates it, if any) and DIR/study.png
(error against wall time). A stability study finds each point's largest stable dt by bisection and
writes DIR/stability.csv, stability.json and stability.png. Runs made elsewhere (a GPU machine)
join with --add-run or [[runs]]; runs done before in DIR are read back, not run again.
Exit code 0 when every run completed or stopped unstable (a result), 1 when a run failed, 2 bad input.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.studies.cluster import add_arguments, check_resources, client_for, device_resources
from zfwarp.studies.study import (
    PAPER_DT,
    accuracy_chart,
    accuracy_table,
    number_text,
    run_stability,
    run_variants,
    stability_chart,
    write_csv,
)
from zfwarp.studies.study_spec import RESULTS_FILE, load_study


def _parse(argv):
    parser = command_parser("zfwarp study", __doc__, "zfwarp study STUDY.toml --out study --serial")
    parser.add_argument("study", type=Path, help="study file (TOML; see docs/studies.md)")
    parser.add_argument("--out", type=Path, help="output directory (default runs/study-<study file name>)")
    parser.add_argument("--add-run", action="append", default=[], metavar="[LABEL=]DIR",
                        help="a run directory made elsewhere (e.g. on a GPU), joined to the table and chart")
    parser.add_argument("--reference", help="measure against this run instead of the study file's reference")
    parser.add_argument("--overwrite", action="store_true", help="delete DIR's earlier results first")
    parser.add_argument("--chart-only", action="store_true",
                        help="run nothing: table and chart from the runs already in DIR (and --add-run)")
    parser.add_argument("--write-scenes", action="store_true",
                        help="run nothing: write each variant's scene to DIR/runs/<label>/scene.toml (to run one by "
                        "hand, e.g. with simulate --resume across jobs; the study then reads it back)")
    add_arguments(parser)
    return parser.parse_args(argv)


def _open_dir(out: Path, kind: str, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        marker = out / RESULTS_FILE
        earlier = json.loads(marker.read_text()).get("kind") if marker.is_file() else None
        if earlier != kind:
            raise ConfigError(f"--out {out}: already holds {'a ' + earlier + ' study' if earlier else 'other files'}; "
                              "expected a new directory or the same study's (pass --overwrite to replace them)")
    if out.is_dir() and overwrite:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / RESULTS_FILE).is_file():
        (out / RESULTS_FILE).write_text(json.dumps({"kind": kind}))


# --- accuracy -----------------------------------------------------------------------------------------


def _accuracy(study, out: Path, args) -> int:
    print(f"accuracy study {study.source}: {len(study.variants)} runs, reference {study.reference!r}, window "
          f"{study.window_s[0]:g}-{study.window_s[1]:g} s of the cycle", flush=True)
    started = time.perf_counter()
    if args.chart_only or not any(v.point is not None for v in study.variants):
        records = run_variants(study, out, None, chart_only=True)
    else:
        with client_for(args) as (client, where):
            print(f"on {where}", flush=True)
            check_resources(client, device_resources(study.device))
            records = run_variants(study, out, client)
    rows = accuracy_table(study, out, records)
    write_csv(out / "study.csv", rows)
    summary = {"kind": "accuracy", "study_file": study.source, "description": study.description,
               "reference": study.reference, "window_s": list(study.window_s),
               "wall_time_s": round(time.perf_counter() - started, 2), "rows": rows}
    (out / RESULTS_FILE).write_text(json.dumps(summary, indent=1, default=str))
    accuracy_chart(out / "study.png", study, rows)
    for r in rows:
        err = r.get("q_l2_error")
        print(f"  {r['label']:<20} {r['status']:<9} wall {number_text(r.get('wall_time_s'), '.1f')} s  "
              f"{number_text(r.get('ms_per_step'), '.2f')} ms/step  L2(Q) {number_text(err, '.3e')}"
              + (f"  vs {study.baseline} {number_text(r.get('q_l2_vs_' + study.baseline), '.3e')}" if study.baseline else "")
              + (f"  dominated by {r['dominated_by']}" if r.get("dominated_by") else ""))
    print(f"wrote {out}/study.csv, {out}/study.json and {out}/study.png")
    return 1 if any(r["status"] == "failed" for r in rows) else 0


# --- stability ----------------------------------------------------------------------------------------


def _stability(study, out: Path, args) -> int:
    print(f"stability study {study.source}: {len(study.points)} points, dt in [{study.dt.low_s:g}, "
          f"{study.dt.high_s:g}] s, ratio {study.dt.ratio:g}, at most {study.dt.max_runs} runs a point", flush=True)
    started = time.perf_counter()
    if args.chart_only:
        rows = run_stability(study, out, None, chart_only=True)
    else:
        with client_for(args) as (client, where):
            print(f"on {where}", flush=True)
            check_resources(client, device_resources(study.device))
            rows = run_stability(study, out, client)
    write_csv(out / "stability.csv", rows)
    (out / RESULTS_FILE).write_text(json.dumps({"kind": "stability", "study_file": study.source,
                                          "description": study.description, "window_s": list(study.window_s),
                                          "axis": study.axis, "wall_time_s": round(time.perf_counter() - started, 2),
                                          "paper_points": PAPER_DT, "rows": rows}, indent=1))
    stability_chart(out / "stability.png", study, rows)
    print(f"wrote {out}/stability.csv, {out}/study.json and {out}/stability.png")
    return 1 if any(r["status"] == "failed" for r in rows) else 0


def _write_scenes(study, out: Path) -> int:
    """Each variant's scene where the study would run it: a run made there by hand into simulate/
    (same scene hash) is read back as the variant's."""
    import tomli_w

    if study.kind != "accuracy":
        raise ConfigError("--write-scenes: expected an accuracy study (a stability study's dt is found as it runs)")
    for v in study.variants:
        if v.point is not None:
            (out / "runs" / v.label).mkdir(parents=True, exist_ok=True)
            (out / "runs" / v.label / "scene.toml").write_text(tomli_w.dumps(v.point.table))
            print(f"{out}/runs/{v.label}/scene.toml  (run into {out}/runs/{v.label}/simulate)")
    return 0


def main(argv=None) -> int:
    args = _parse(argv)
    study = load_study(args.study, tuple(args.add_run))
    if args.reference:
        labels = [v.label for v in study.variants]
        if args.reference not in labels:
            raise ConfigError(f"--reference {args.reference}: expected one of the runs ({', '.join(labels)})")
        study = dataclasses.replace(study, reference=args.reference)
    out = args.out or Path("runs") / f"study-{args.study.stem}"
    _open_dir(out, study.kind, args.overwrite)
    if args.write_scenes:
        return _write_scenes(study, out)
    return (_stability if study.kind == "stability" else _accuracy)(study, out, args)


if __name__ == "__main__":
    run(main, "zfwarp study")
