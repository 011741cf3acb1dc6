"""The calibrated inlet waveform's sensitivity: each fitted shape parameter of the curve moved by
+-10 %, the scene rerun with each curve, every paper metric's response tabulated.

    python benchmarks/calibration_sensitivity.py                 # write the curves and scenes, run, tabulate
    python benchmarks/calibration_sensitivity.py --prepare-only  # only the curves and scenes
    python benchmarks/calibration_sensitivity.py --table-only    # only the table, from finished runs
    python benchmarks/calibration_sensitivity.py --check-curve OTHER_CURVE.csv \\
        --cycles 2 --report-cycle 2                              # one scene run with another curve

The base scene (default configs/zebrafish_small.toml) names its curve in ``[inlet] waveform_file``;
the parameters moved are those the curve's header says its calibration moved (``#   moved: p_sys_mmhg
= ..., t_relax_s = ...``), or ``--parameters``. Each variant's curve is ``reconstruction.csv_text`` of
the base curve's parameters (``reconstruction.read_parameters``) with one of them times 1.1 or 0.9,
and the base curve's ``# calibration_targets`` line, so that each run's report marks its metrics as
the base run's are. The baseline runs the base curve itself, copied.

Runs go one after another (``python -m zfwarp.simulate --scene S --device D --out DIR --no-pictures
--no-progress``) into ``--runs`` (default runs/calibration_sensitivity/, not kept); into ``--out`` go
the curves, the scenes, each run's summary.json (and timeseries.h5 where under 1 MB), runs.json (the
commands, exit codes, wall times) and the table as sensitivity.csv, sensitivity.md, sensitivity.json.
A run that already has a summary.json in ``--out`` is not run again (so the script can be restarted).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import tomli_w

from zfwarp.analysis.paper import PAPER_VALUES, basis
from zfwarp.boundary import reconstruction
from zfwarp.boundary.waveform import read_calibration_targets
from zfwarp.config.scene import scene_table

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "benchmarks/results/calibration_sensitivity_two_cycles-cpu-2026-12-20"
SMALL_FILE_BYTES = 1_000_000
SHORT = {"p_sys_mmhg": "p_sys", "t_relax_s": "t_relax", "t_peak_s": "t_peak"}


def moved_parameters(curve: Path) -> list[str]:
    """The parameter names of the header's ``moved:`` line (what the curve's calibration moved)."""
    for line in curve.read_text().splitlines():
        if not line.startswith("#"):
            break
        match = re.match(r"#\s*moved:\s*(.*?)\s*(\(|;|$)", line)
        if match:
            return [part.split("=")[0].strip() for part in match.group(1).split(",") if "=" in part]
    raise SystemExit(f"{curve}: no '# moved: ...' line in its header; name the parameters with --parameters")


def variant_curve_text(base_curve: Path, name: str, factor: float) -> str:
    """The base curve with parameter ``name`` times ``factor``, keeping its calibration targets."""
    prm = reconstruction.read_parameters(base_curve)
    changed = dataclasses.replace(prm, **{name: getattr(prm, name) * factor})
    targets = read_calibration_targets(base_curve)
    text = reconstruction.csv_text(changed, reconstruction.evaluate(changed),
                                   calibration_targets=targets if targets is not None else ())
    note = (f"# SENSITIVITY VARIANT of {base_curve.name}: {name} = {getattr(prm, name):.9g} x {factor:g}"
            f" = {getattr(changed, name):.9g}, the other parameters as there\n"
            "# (benchmarks/calibration_sensitivity.py); its calibration targets are the base curve's.\n")
    return note + text


def variant_label(name: str, factor: float) -> str:
    return f"{SHORT.get(name, name)}_{'plus' if factor > 1 else 'minus'}{round(abs(factor - 1) * 100):d}"


def write_scene(base_scene: Path, curve_name: str, path: Path, cycles: int | None = None) -> None:
    table = scene_table(base_scene)
    table["inlet"]["waveform_file"] = curve_name  # beside the scene file
    if cycles is not None:
        table["time"]["cycles"] = cycles
    path.write_text(f"# {base_scene.name} with [inlet] waveform_file = {curve_name!r}"
                    + (f", cycles = {cycles}" if cycles is not None else "")
                    + " (benchmarks/calibration_sensitivity.py)\n" + tomli_w.dumps(table))


def run_one(label: str, scene: Path, out: Path, runs: Path, device: str, cycles: int | None,
            report_cycle: int | None) -> dict:
    kept = out / label
    if (kept / "summary.json").is_file():
        print(f"{label}: done before, kept")
        return json.loads((kept / "run.json").read_text()) if (kept / "run.json").is_file() else {}
    run_dir = runs / label
    command = [sys.executable, "-m", "zfwarp.simulate", "--scene", str(scene), "--device", device,
               "--out", str(run_dir), "--no-pictures", "--no-progress", "--overwrite"]
    if cycles is not None:
        command += ["--cycles", str(cycles)]
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    print(f"{label}: {' '.join(command)}", flush=True)
    start = time.perf_counter()
    with open(runs / f"{label}.log", "w") as log:
        rc = subprocess.call(command, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    wall = time.perf_counter() - start
    record = {"label": label, "command": " ".join(command[1:]), "exit_code": rc, "wall_s": wall}
    if rc == 0 and report_cycle is not None:
        record["report_command"] = f"-m zfwarp.report {run_dir} --cycle {report_cycle}"
        subprocess.call([sys.executable, "-m", "zfwarp.report", str(run_dir), "--cycle", str(report_cycle)],
                        stdout=subprocess.DEVNULL, cwd=REPO)
    kept.mkdir(parents=True, exist_ok=True)
    for name in ("summary.json", "timeseries.h5"):
        source = run_dir / name
        if source.is_file() and (name == "summary.json" or source.stat().st_size < SMALL_FILE_BYTES):
            shutil.copy2(source, kept / name)
    log = runs / f"{label}.log"
    if log.stat().st_size < 20_000:
        shutil.copy2(log, kept / "simulate.log")
    (kept / "run.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"{label}: exit {rc}, {wall:.1f} s", flush=True)
    return record


def relative(value, base):
    return None if value is None or base in (None, 0) else value / base - 1.0


def mechanics_at(run_dir: Path, kept: Path, t_s: float) -> dict | None:
    """The diastolic means of ``zfwarp.report`` (layer 1) at the structure snapshot nearest t_s, with
    the load P_Ao - P_V there; from the run directory's structure.h5 and model (not kept)."""
    import h5py
    import numpy as np

    from zfwarp.analysis.mechanics import leaflet_mechanics, mechanics_means
    from zfwarp.output.export import structure_model_of
    from zfwarp.output.snapshots import read_snapshots

    if not (run_dir / "structure.h5").is_file() or not (kept / "timeseries.h5").is_file():
        return None
    model = structure_model_of(run_dir)
    saved = read_snapshots(run_dir / "structure.h5", ("point_index", "positions_cm"))
    positions = np.array(model.points_cm, dtype=float)
    nearest = int(np.argmin(np.abs(saved["t_s"] - t_s)))
    positions[saved["point_index"]] = saved["positions_cm"][nearest]
    with h5py.File(kept / "timeseries.h5", "r") as f:
        t, p_ao, p_v = f["t_s"][...], f["p_ao_mmhg"][...], f["p_v_mmhg"][...]
    at = float(saved["t_s"][nearest])
    return {"t_s": at, "load_mmhg": float(np.interp(at, t, p_ao - p_v)),
            **mechanics_means(leaflet_mechanics(model, positions, layer=0))}


def tabulate(out: Path, variants: list[tuple[str, str, float]], step: float, runs: Path,
             fixed_t_s: float = 0.25) -> dict:
    """Rows per paper metric: baseline, each variant, the relative responses and the basis."""
    summaries = {}
    for label in ["baseline", *(v[0] for v in variants)]:
        path = out / label / "summary.json"
        summaries[label] = json.loads(path.read_text()) if path.is_file() else None
    base = summaries["baseline"]
    if base is None:
        raise SystemExit(f"{out}/baseline/summary.json: no baseline run yet")
    targets = base.get("calibration_targets")
    names = list(dict.fromkeys(v[1] for v in variants))
    rows = []
    for key, paper in PAPER_VALUES.items():
        b = base.get(key)
        row = {"metric": key, "basis": basis(key, targets), "paper": paper, "baseline": b,
               "baseline_vs_paper": relative(b, paper)}
        for label, name, factor in variants:
            value = None if summaries[label] is None else summaries[label].get(key)
            row[label] = value
            row[f"response_{label}"] = relative(value, b)
        for name in names:
            plus = row.get(variant_label(name, 1 + step))
            minus = row.get(variant_label(name, 1 - step))
            # the central elasticity (dm/m)/(dp/p): the +-10 % responses' mean slope
            row[f"elasticity_{SHORT.get(name, name)}"] = (None if None in (plus, minus, b) or b == 0
                                                         else (plus - minus) / (2 * step * b))
        rows.append(row)
    table = {"step": step, "parameters": names, "variants": [v[0] for v in variants],
             "calibration_targets": targets, "rows": rows,
             "summaries": {k: None if s is None else {m: s.get(m) for m in
                                                       (*PAPER_VALUES, "closing_volume_nl", "regurgitant_volume_nl",
                                                        "forward_volume_nl", "peak_systole_s", "closure_s",
                                                        "diastole_s", "wall_time_s", "ms_per_step", "cycle")}
                           for k, s in summaries.items()}}
    table["diastolic_load"] = {k: diastolic_load(out / k, s) for k, s in summaries.items() if s is not None}
    # the same means at one instant for every run (the summary's instant moves with the closure)
    table["mechanics_at_fixed_t"] = {"t_s": fixed_t_s, **{k: mechanics_at(runs / k, out / k, fixed_t_s)
                                                           for k, s in summaries.items() if s is not None}}
    (out / "sensitivity.json").write_text(json.dumps(table, indent=1) + "\n")
    columns = list(rows[0].keys())
    with open(out / "sensitivity.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    text = markdown(rows, variants, names, step)
    loads = table["diastolic_load"]
    if loads.get("baseline"):
        text += ("\nThe diastolic instant the mechanics are read at (the structure snapshot nearest the summary's "
                 "diastole_s, halfway from the closure to the cycle's end) and the load on the closed valve there, "
                 "P_Ao - P_V (timeseries.h5):\n\n"
                 "| run | systole end (s) | closure (s) | mechanics at t (s) | P_Ao - P_V (mmHg) | change "
                 "| circ. stress / load | radial stress / load |\n|---|---|---|---|---|---|---|---|\n")
        base = loads["baseline"]["load_mmhg"]
        for label, d in loads.items():
            if d is not None:
                text += (f"| {label} | {fmt(d['systole_end_s'])} | {fmt(d['closure_s'])} | {d['t_s']:.4f} | {d['load_mmhg']:.4g} | "
                         f"{fmt(relative(d['load_mmhg'], base), True)} | {d['stress_circ_per_load']:.4g} | "
                         f"{d['stress_radial_per_load']:.4g} |\n")
    fixed = table["mechanics_at_fixed_t"]
    if fixed.get("baseline"):
        keys = ("load_mmhg", "stretch_circ_mean", "stress_circ_mean", "stretch_radial_mean", "stress_radial_mean")
        text += (f"\nThe same means for every run at one instant, the structure snapshot nearest t = {fixed_t_s:g} s "
                 "(change against the baseline in brackets):\n\n| run | t (s) | " + " | ".join(keys)
                 + " |\n|" + "---|" * (len(keys) + 2) + "\n")
        for label, d in fixed.items():
            if isinstance(d, dict):
                text += (f"| {label} | {d['t_s']:.4f} | " + " | ".join(
                    f"{d[k]:.4g} ({fmt(relative(d[k], fixed['baseline'][k]), True)})" for k in keys) + " |\n")
    (out / "sensitivity.md").write_text(text)
    return table


def diastolic_load(kept: Path, summary: dict) -> dict | None:
    """The load on the closed valve, P_Ao - P_V, at the diastolic snapshot the mechanics are read at
    (from the run's timeseries.h5), beside the mechanics' means there."""
    import h5py
    import numpy as np

    mech = summary.get("mechanics_diastole")
    if mech is None or not (kept / "timeseries.h5").is_file():
        return None
    with h5py.File(kept / "timeseries.h5", "r") as f:
        t, p_ao, p_v = f["t_s"][...], f["p_ao_mmhg"][...], f["p_v_mmhg"][...]
    load = float(np.interp(mech["t_s"], t, p_ao - p_v))
    return {"t_s": mech["t_s"], "load_mmhg": load, "systole_end_s": summary.get("systole_end_s"),
            "closure_s": summary.get("closure_s"),
            "stress_circ_per_load": mech["stress_circ_mean"] / load,
            "stress_radial_per_load": mech["stress_radial_mean"] / load}


def fmt(value, percent=False):
    if value is None:
        return "-"
    return f"{value:+.1%}" if percent else f"{value:.4g}"


def markdown(rows, variants, names, step) -> str:
    pct = round(step * 100)
    head = ["metric", "basis", "paper", "baseline"]
    for _label, name, factor in variants:
        head.append(f"{SHORT.get(name, name)} {'+' if factor > 1 else '-'}{pct} %")
    for name in names:
        head.append(f"elasticity {SHORT.get(name, name)}")
    lines = [("Each variant column: the metric and, in brackets, its change against the baseline. "
             f"Elasticity: (m(+{pct} %) - m(-{pct} %)) / (2 x 0.{pct:02d} x m(baseline)), the relative "
             "change of the metric per relative change of the parameter."), "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [row["metric"], row["basis"], fmt(row["paper"]), fmt(row["baseline"])]
        for label, _name, _factor in variants:
            cells.append(f"{fmt(row[label])} ({fmt(row[f'response_{label}'], True)})")
        for name in names:
            e = row[f"elasticity_{SHORT.get(name, name)}"]
            cells.append("-" if e is None else f"{e:+.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def check_curve(args, base_scene: Path) -> None:
    """One run of the base scene driven by another curve; its metrics against the paper."""
    curve = Path(args.check_curve).resolve()
    label = f"check_{curve.stem}"
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy2(curve, out / curve.name)
    scene = out / f"{label}.toml"
    write_scene(base_scene, curve.name, scene, cycles=args.cycles)
    record = run_one(label, scene, out, args.runs, args.device, args.cycles, args.report_cycle)
    summary_path = out / label / "summary.json"
    if not summary_path.is_file():
        raise SystemExit(f"{label}: no summary ({record})")
    summary = json.loads(summary_path.read_text())
    comparison = summary.get("paper_comparison", {})
    lines = [(f"{curve.name} driving {base_scene.name}, cycle {summary.get('cycle')} "
             f"(t = {summary.get('cycle_start_s'):.3f}-{summary.get('cycle_end_s'):.3f} s):"), "",
             "| metric | basis of the curve | zfwarp | paper | zfwarp vs paper |", "|---|---|---|---|---|"]
    for key, row in comparison.items():
        lines.append(f"| {key} | {row['basis']} | {fmt(row['zfwarp'])} | {fmt(row['paper'])} | "
                     f"{fmt(row['relative_difference'], True)} |")
    (out / f"{label}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default=str(REPO / "configs/zebrafish_small.toml"))
    parser.add_argument("--parameters", nargs="+", default=None,
                        help="shape parameters to move (default: those the curve's header says were moved)")
    parser.add_argument("--step", type=float, default=0.10, help="relative change (default 0.10)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--runs", type=Path, default=REPO / "runs/calibration_sensitivity")
    parser.add_argument("--prepare-only", action="store_true")
    parser.add_argument("--table-only", action="store_true")
    parser.add_argument("--check-curve", default=None, help="instead: one run with this curve")
    parser.add_argument("--cycles", type=int, default=None, help="cycles of each run (default the scene's)")
    parser.add_argument("--report-cycle", type=int, default=None, help="report this cycle (default the last)")
    args = parser.parse_args(argv)
    args.out, args.runs = args.out.resolve(), args.runs.resolve()
    base_scene = Path(args.scene).resolve()
    if args.check_curve:
        check_curve(args, base_scene)
        return 0
    base_curve = (base_scene.parent / scene_table(base_scene)["inlet"]["waveform_file"]).resolve()
    names = args.parameters or moved_parameters(base_curve)
    variants = [(variant_label(n, f), n, f) for n in names for f in (1 + args.step, 1 - args.step)]
    if not args.table_only:
        args.out.mkdir(parents=True, exist_ok=True)
        shutil.copy2(base_curve, args.out / base_curve.name)
        write_scene(base_scene, base_curve.name, args.out / "baseline.toml", args.cycles)
        for label, name, factor in variants:
            (args.out / f"curve_{label}.csv").write_text(variant_curve_text(base_curve, name, factor))
            write_scene(base_scene, f"curve_{label}.csv", args.out / f"{label}.toml", args.cycles)
        print(f"wrote the curves and scenes into {args.out}: baseline, {', '.join(v[0] for v in variants)}")
        if args.prepare_only:
            return 0
        records = []
        for label in ["baseline", *(v[0] for v in variants)]:
            records.append(run_one(label, args.out / f"{label}.toml", args.out, args.runs, args.device,
                                   args.cycles, args.report_cycle))
        (args.out / "runs.json").write_text(json.dumps(records, indent=1) + "\n")
    if args.table_only:
        # the table's load rows need each run's time series; a results folder kept without them
        # (they live in the repository's history) must not be tabulated into a thinner table
        missing = [str(args.out / label / "timeseries.h5") for label in ["baseline", *(v[0] for v in variants)]
                   if (args.out / label / "summary.json").is_file() and not (args.out / label / "timeseries.h5").is_file()]
        if missing:
            raise SystemExit(f"--table-only: {missing[0]} (and {len(missing) - 1} more) missing: restore the runs' "
                             "time series from the repository's history, or run the study again")
    # the fixed instant of the mechanics table: 0.25 s into the reported cycle
    cycle_s = scene_table(base_scene)["inlet"].get("cycle_s", reconstruction.SHIPPED.cycle_s)
    tabulate(args.out, variants, args.step, args.runs, fixed_t_s=0.25 + cycle_s * ((args.report_cycle or 1) - 1))
    print((args.out / "sensitivity.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
