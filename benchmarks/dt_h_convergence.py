"""The default scene's reported metrics against dt (three runs at h = 20 um) and h (three runs at
dt = 4e-6 s), and what its closed phase's backflow is made of.

    python benchmarks/dt_h_convergence.py --run dt8e-6=RUN --run dt6e-6=RUN --run dt4e-6=RUN \
        --run h25um=RUN --run h16um=RUN [--run LABEL=RUN ...] --out FOLDER

Each RUN is a run directory of ``zfwarp simulate`` (summary.json with the closure and the closed phase's
mechanics, structure.h5 with snapshots through the closed phase); h25um and h16um are the default scene
at 25 and 16 um (N scaled with h) at dt = 4e-6 s, beside dt4e-6 at 20 um. Other labels enter only the
closed phase's volumes. Writes FOLDER/LABEL/ (the run's summary.json, mechanics_closed_phase.csv,
and closed_phase_volume.json: the backflow through the annulus against the volume the leaflets' own
motion displaces), FOLDER/convergence.{md,json}: every reported metric at each run, its changes, the
observed order of each three-run sequence and its Richardson estimate where the changes are monotone,
and FOLDER/convergence_mechanics.png: the closed phase's stresses against the load in each run.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from zfwarp.analysis.paper import PAPER_VALUES
from zfwarp.config.units import ML_PER_NL

DT_RUNS = {"dt8e-6": 8e-6, "dt6e-6": 6e-6, "dt4e-6": 4e-6}     # h = 20 um
H_RUNS = {"h25um": 25.0, "dt4e-6": 20.0, "h16um": 16.0}         # dt = 4e-6 s; h in um, ratio 1.25
CONVERGED_CHANGE = 0.02  # the coarser runs within 2 % of the finest (of the forward volume for the leaks)
FIXED_LOAD_MMHG = 0.6    # a load every sealed run's falling branch of the closed phase passes (0.50-0.87 mmHg)
MEANS = ("stretch_circ_mean", "stretch_radial_mean", "stress_circ_mean", "stress_radial_mean")
EXTRA = ("forward_volume_nl", "closing_volume_nl", "regurgitant_volume_nl", "closure_s")


def leaflet_volume_cm3(model, positions_cm: np.ndarray) -> float:
    """The volume between the plane z = 0 and layer 0 of the leaflets, int z n_z dA over its grid (exact
    for its triangles), the normal taken upward, so that its rate is the flux up through z = 0 that
    the leaflets' motion alone accounts for (cm^3)."""
    from zfwarp.structure.leaflets import leaflet_layer_grid

    grid = leaflet_layer_grid(model, 0)
    x = positions_cm[grid]                                       # (N, K, 3), j periodic
    a, b = x[:, :-1], np.roll(x, -1, axis=0)[:, :-1]
    c, d = np.roll(x, -1, axis=0)[:, 1:], x[:, 1:]
    volume = 0.0
    for p, q, r in ((a, b, c), (a, c, d)):
        signed = 0.5 * ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                        - (r[..., 0] - p[..., 0]) * (q[..., 1] - p[..., 1]))
        volume += float(np.sum(signed * (p[..., 2] + q[..., 2] + r[..., 2]) / 3.0))
    ring = x[:, 0, :2]
    ring_area = 0.5 * float(np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1]))
    return volume if ring_area > 0 else -volume


def closed_phase_volume(run_dir: Path, summary: dict) -> dict:
    """The closed phase's backflow through the annulus (the report's leak) beside the volume the
    leaflets displace over the same interval: what is left crossed the leaflets' surface."""
    import h5py

    from zfwarp.output.export import structure_model_of
    from zfwarp.output.snapshots import read_snapshots

    model = structure_model_of(run_dir)
    saved = read_snapshots(run_dir / "structure.h5", ("point_index", "positions_cm"))
    with h5py.File(run_dir / "timeseries.h5", "r") as f:
        t, q = f["t_s"][...], f["q_valve_ml_s"][...]
    start = summary["closure_s"] if summary["closure_s"] is not None else summary["systole_end_s"]
    end = summary["cycle_end_s"]
    inside = (saved["t_s"] >= start - 1e-9) & (saved["t_s"] <= end + 1e-9)
    positions = np.array(model.points_cm, dtype=float)
    times, volumes = [], []
    for i in np.flatnonzero(inside):
        positions[saved["point_index"]] = saved["positions_cm"][i]
        times.append(float(saved["t_s"][i]))
        volumes.append(leaflet_volume_cm3(model, positions))
    keep = (t >= times[0]) & (t <= times[-1])
    through_annulus = -float(np.trapezoid(q[keep], t[keep])) / ML_PER_NL      # backward positive
    displaced = (volumes[-1] - volumes[0]) / ML_PER_NL                           # leaflets' volume change
    return {"from_s": times[0], "to_s": times[-1], "snapshots": len(times),
            "backflow_through_annulus_nl": through_annulus, "leaflet_volume_change_nl": displaced,
            "crossed_the_leaflets_nl": through_annulus + displaced,
            "t_s": times, "leaflet_volume_nl": [v / ML_PER_NL for v in volumes]}


def observed_order(values, steps) -> dict:
    """The order p of m(dt) = m0 + C dt^p through three values at steps d1 > d2 > d3 (solved from
    (m1 - m2) / (m2 - m3) = (d1^p - d2^p) / (d2^p - d3^p)) and the Richardson m0; None where the
    changes differ in sign (not monotone)."""
    (m1, m2, m3), (d1, d2, d3) = values, steps
    if m2 == m3 or (m1 - m2) * (m2 - m3) <= 0:
        return {"order": None, "richardson": None, "monotone": False}
    ratio = (m1 - m2) / (m2 - m3)
    def f(p):
        if abs(p) < 1e-12:
            return math.log(d1 / d2) / math.log(d2 / d3) - ratio
        return (d1 ** p - d2 ** p) / (d2 ** p - d3 ** p) - ratio
    try:
        p = brentq(f, -20.0, 20.0)
    except ValueError:
        return {"order": None, "richardson": None, "monotone": True}
    return {"order": p, "richardson": m3 - (m2 - m3) * d3 ** p / (d2 ** p - d3 ** p), "monotone": True}


def change_scale(key: str, summary: dict, value: float) -> float:
    """What a change is relative to: the value itself, but for the leak (near zero in a sealed run)
    the forward volume, and for its mean flow the forward volume over the closed phase."""
    if key == "regurgitant_volume_nl":
        return summary["forward_volume_nl"]
    if key == "leak_mean_flow_nl_s":
        return summary["forward_volume_nl"] / summary["closure"]["closed_phase_s"]
    return abs(value)


def at_fixed_load(summary: dict, key: str) -> float | None:
    """The mean ``key`` where the closed phase's load last falls through FIXED_LOAD_MMHG (linear between
    snapshots): the means read at a declared load instead of an instant, whether or not the valve
    closed (without a closure the phase runs from the flow's reversal). None if it never does."""
    table = summary.get("mechanics_closed_phase", {}).get("closed_phase")
    if not table:
        return None
    load, value = np.asarray(table["load_mmhg"]), np.asarray(table[key])
    falls = np.flatnonzero((load[:-1] >= FIXED_LOAD_MMHG) & (load[1:] < FIXED_LOAD_MMHG))
    if not falls.size:
        return None
    i = falls[-1]
    w = (load[i] - FIXED_LOAD_MMHG) / (load[i] - load[i + 1])
    return float(value[i] + w * (value[i + 1] - value[i]))


def sequence(key: str, values: list, steps: tuple, finest_summary: dict) -> dict:
    """A metric along one refinement sequence: its two changes (relative to ``change_scale``), the
    observed order and Richardson estimate where the changes are monotone, and whether it is converged
    (both coarser runs within CONVERGED_CHANGE of the finest)."""
    if None in values:
        return {"values": values}
    scale = change_scale(key, finest_summary, values[2])
    out = {"values": values, "changes": [(values[1] - values[0]) / scale, (values[2] - values[1]) / scale],
           "from_finest": [(values[0] - values[2]) / scale, (values[1] - values[2]) / scale],
           **observed_order(values, steps)}
    out["converged"] = bool(max(abs(x) for x in out["from_finest"]) <= CONVERGED_CHANGE)
    return out


def metric_rows(summaries: dict) -> list:
    fixed = [f"{m}_at_{FIXED_LOAD_MMHG:g}_mmhg" for m in MEANS]
    keys = [*PAPER_VALUES, *EXTRA, "leak_mean_flow_nl_s", "load_at_reading_mmhg", "reading_t_s", *fixed]

    def value(label, key):
        s = summaries[label]
        if key in fixed:
            return at_fixed_load(s, MEANS[fixed.index(key)])
        if key == "leak_mean_flow_nl_s":
            return s["closure"]["leak_mean_flow_nl_s"]
        if key == "load_at_reading_mmhg":
            return s["mechanics_diastole"]["load_mmhg"]
        if key == "reading_t_s":
            return s["mechanics_diastole"]["t_s"]
        return s.get(key)

    rows = []
    for key in keys:
        row = {"metric": key, "basis": summaries["dt4e-6"]["paper_comparison"].get(key, {}).get("basis", ""),
               "paper": PAPER_VALUES.get(key)}
        for name, runs in (("dt", DT_RUNS), ("h", H_RUNS)):
            if all(label in summaries for label in runs):
                row[name] = sequence(key, [value(label, key) for label in runs], tuple(runs.values()),
                                     summaries["dt4e-6"])
        rows.append(row)
    return rows


def fmt(x, digits=4):
    return "-" if x is None else f"{x:.{digits}g}"


def markdown(rows: list, volumes: dict, summaries: dict) -> str:
    def pct(x):
        return "-" if x is None else f"{100 * x:+.2f}%"

    def cells(seq):
        if seq is None:
            return ["-"] * 7
        v = seq["values"]
        changes = seq.get("changes", [None, None])
        return [fmt(v[0]), fmt(v[1]), fmt(v[2]), pct(changes[0]), pct(changes[1]),
                fmt(seq.get("order"), 3), "yes" if seq.get("converged") else "no"]

    lines = ["| metric | basis | paper | dt 8e-6 | dt 6e-6 | dt 4e-6 | 8->6 | 6->4 | order | converged in dt "
             "| h 25 um | h 20 um | h 16 um | 25->20 | 20->16 | order | converged in h |", "|" + "---|" * 17]
    for r in rows:
        lines.append(f"| {r['metric']} | {r['basis'] or '-'} | {fmt(r['paper'])} | "
                     + " | ".join(cells(r.get("dt")) + cells(r.get("h"))) + " |")
    lines += ["", "| run | verdict | closure (s) | closed phase | backflow through the annulus (nl) | leaflet volume "
              "change (nl) | crossed the leaflets (nl) |", "|" + "---|" * 7]
    for label, v in volumes.items():
        c = summaries[label]["closure"]
        lines.append(f"| {label} | {c['verdict']} | {fmt(c['closure_s'])} | {v['from_s']:.4f} to {v['to_s']:.4f} s "
                     f"({v['snapshots']} snapshots) | {v['backflow_through_annulus_nl']:.2f} | "
                     f"{v['leaflet_volume_change_nl']:.2f} | {v['crossed_the_leaflets_nl']:.2f} |")
    return "\n".join(lines) + "\n"


def mechanics_png(path: Path, summaries: dict) -> None:
    """The closed phase's circumferential and radial stress means against the closing load, one line a
    run, the dt sequence above and the h sequence below, each run's reported snapshot ringed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(9, 7), sharex=True, layout="constrained")
    for row, (runs, what) in enumerate(((DT_RUNS, "h = 20 um, dt = {} s"), (H_RUNS, "dt = 4e-6 s, h = {} um"))):
        for col, key in enumerate(("stress_circ_mean", "stress_radial_mean")):
            ax = axes[row, col]
            for label, step in runs.items():
                if label not in summaries:
                    continue
                s = summaries[label]
                table, reading = s["mechanics_closed_phase"]["closed_phase"], s["mechanics_diastole"]
                line, = ax.plot(table["load_mmhg"], table[key], ".-", ms=3, lw=0.8,
                                label=f"{what.format(f'{step:g}')}: {s['closure']['verdict']}")
                ax.plot([reading["load_mmhg"]], [reading[key]], "o", mfc="none", mec=line.get_color(), ms=9)
            ax.set_ylabel(f"{'circ.' if 'circ' in key else 'radial'} stress mean (dyn/cm^2)", fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            if row == 1:
                ax.set_xlabel("P_Ao - P_V (mmHg)")
    fig.suptitle("Default scene, second cycle: leaflet stress means (layer 0) over the closed phase against the "
                 "closing load\nringed: the reported snapshot (the end of diastole; a valve that does not close: "
                 "its peak load)", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", action="append", required=True, metavar="LABEL=DIR")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    runs = dict(item.split("=", 1) for item in args.run)
    summaries, volumes = {}, {}
    for label, run_dir in runs.items():
        run_dir = Path(run_dir)
        summary = json.loads((run_dir / "summary.json").read_text())
        summaries[label] = summary
        dest = args.out / label
        dest.mkdir(parents=True, exist_ok=True)
        for name in ("summary.json", "mechanics_closed_phase.csv"):
            shutil.copy(run_dir / name, dest / name)
        volumes[label] = closed_phase_volume(run_dir, summary)
        (dest / "closed_phase_volume.json").write_text(json.dumps(volumes[label], indent=1) + "\n")
    rows = metric_rows(summaries) if "dt4e-6" in summaries else []
    (args.out / "convergence.json").write_text(json.dumps({"rows": rows, "closed_phase_volume": volumes}, indent=1)
                                               + "\n")
    text = markdown(rows, volumes, summaries)
    mechanics_png(args.out / "convergence_mechanics.png", summaries)
    (args.out / "convergence.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
