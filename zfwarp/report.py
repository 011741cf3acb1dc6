"""``python -m zfwarp.report RUN_DIR``: the paper's metrics of a valve run, from its files.

Reads RUN_DIR/timeseries.h5, structure.h5 and the structure model (model.h5, or the model_file
summary.json names), computes the cycle metrics of the last complete cycle (``--cycle`` picks
another) and the leaflet mechanics at peak systole and in diastole, adds them to summary.json and
prints them beside the paper's values. ``simulate`` calls the same function at the end of a run; a
run made elsewhere (a GPU machine) is reported here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError


def valve_report(run_dir: Path, model=None, cycle: int = -1) -> tuple[dict, str]:
    """(summary keys, comparison text). Without a complete cycle or a valve: ({"metrics_error": why}, "")."""
    import h5py

    from zfwarp.analysis.cycle import AnalysisError, cycle_metrics
    from zfwarp.analysis.mechanics import leaflet_mechanics, mechanics_means
    from zfwarp.analysis.paper import comparison, comparison_table
    from zfwarp.output.export import structure_model_of
    from zfwarp.output.snapshots import read_snapshots

    path = run_dir / "timeseries.h5"
    if not path.is_file():
        raise ConfigError(f"{run_dir}: no timeseries.h5 (is it a run directory of python -m zfwarp.simulate?)")
    with h5py.File(path, "r") as f:
        series = {name: f[name][...] for name in f}
        attrs = dict(f.attrs)
    if "cycle_s" not in attrs or "tube_radius_cm" not in attrs:
        return {"metrics_error": "no [inlet] waveform cycle or no annulus radius: not a valve run"}, ""
    try:
        metrics = cycle_metrics(series, float(attrs["cycle_s"]), float(attrs["tube_radius_cm"]),
                                float(attrs["density_g_cm3"]), float(attrs["viscosity_poise"]), cycle=cycle)
    except AnalysisError as err:
        return {"metrics_error": str(err)}, ""
    declared = attrs.get("calibration_targets")
    targets = None if declared is None else tuple(k for k in str(declared).split(",") if k)
    report = {**metrics, "calibration_targets": None if targets is None else list(targets)}
    if (run_dir / "structure.h5").is_file():
        model = model if model is not None else structure_model_of(run_dir)
        saved = read_snapshots(run_dir / "structure.h5", ("point_index", "positions_cm"))
        positions = np.array(model.points_cm, dtype=float)
        for phase, instant in (("systole", "peak_systole_s"), ("diastole", "diastole_s")):
            nearest = int(np.argmin(np.abs(saved["t_s"] - metrics[instant])))
            positions[saved["point_index"]] = saved["positions_cm"][nearest]
            means = mechanics_means(leaflet_mechanics(model, positions, layer=0))
            report[f"mechanics_{phase}"] = {"t_s": float(saved["t_s"][nearest]), **means}
            if phase == "diastole":  # the paper's table: diastole, layer 1
                report.update(means)
    report["paper_comparison"] = comparison(report, targets)
    return report, comparison_table(report["paper_comparison"])


def main(argv=None) -> int:
    parser = command_parser("zfwarp report", __doc__, "zfwarp report runs/small")
    parser.add_argument("run_dir", type=Path, help="a run directory of python -m zfwarp.simulate")
    parser.add_argument("--cycle", type=int, default=-1, help="cycle to report, counted from 1 as the paper; negative counts back (default -1: the last complete)")
    args = parser.parse_args(argv)
    if args.cycle == 0:
        raise ConfigError("--cycle 0: cycles count from 1, as the paper's (2 is its second); negative ones count "
                          "back from the last complete")
    from zfwarp.output import write_json

    report, comparison = valve_report(args.run_dir, cycle=args.cycle)
    summary_path = args.run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    summary.pop("metrics_error", None)
    summary.update(report)
    write_json(summary_path, summary)
    print(comparison or report["metrics_error"])
    print(f"wrote {summary_path}")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp report")
