"""A valve run's report from its files: the paper's cycle metrics of one cycle, the closure's verdict,
the leaflet mechanics at peak systole and at the end of diastole (with their band over the closed phase,
also as RUN_DIR/mechanics_closed_phase.csv), and their comparison with the paper's values."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError

CLOSED_PHASE_CSV = "mechanics_closed_phase.csv"  # each leaflet mean and the load at each closed-phase snapshot


def valve_report(run_dir: Path, model=None, cycle: int = -1) -> tuple[dict, str]:
    """(summary keys, comparison text). Without a complete cycle or a valve: ({"metrics_error": why}, "")."""
    import h5py

    from zfwarp.analysis.cycle import AnalysisError, cycle_metrics
    from zfwarp.analysis.diastole import (
        closed_phase_csv,
        closed_phase_mechanics,
        closure_lines,
        judge_closure,
        reading_lines,
    )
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
    report["closure"] = judge_closure(metrics)
    lines = closure_lines(report["closure"])
    if (run_dir / "structure.h5").is_file():
        model = model if model is not None else structure_model_of(run_dir)
        saved = read_snapshots(run_dir / "structure.h5", ("point_index", "positions_cm"))
        positions = np.array(model.points_cm, dtype=float)
        nearest = int(np.argmin(np.abs(saved["t_s"] - metrics["peak_systole_s"])))
        positions[saved["point_index"]] = saved["positions_cm"][nearest]
        report["mechanics_systole"] = {"t_s": float(saved["t_s"][nearest]),
                                       **mechanics_means(leaflet_mechanics(model, positions, layer=0))}
        closed = closed_phase_mechanics(model, saved, series, metrics)     # the paper's table: layer 1
        report["mechanics_diastole"] = closed["reading"]
        report["mechanics_closed_phase"] = {key: closed[key] for key in ("closed_phase", "band", "layer")}
        report.update(mechanics_means(closed["reading"]))
        (run_dir / CLOSED_PHASE_CSV).write_text(closed_phase_csv(closed))
        lines = reading_lines(closed) + lines
    report["paper_comparison"] = comparison(report, targets)
    return report, "\n".join([comparison_table(report["paper_comparison"]), *lines])
