"""A study's runs on a Dask client and what they give: the accuracy study's variants against the
reference (``run_variants``, ``accuracy_table``, ``accuracy_chart``) and the stability study's
bisections (``run_stability``, ``stability_chart``); the ``zfwarp study`` command wires them
(docs/studies.md)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from pathlib import Path

from zfwarp.config.errors import ConfigError
from zfwarp.studies.cluster import as_completed, device_resources
from zfwarp.studies.study_measure import (
    COMPARED,
    covers,
    device_class,
    dominated,
    read_run,
    relative_l2,
    window_metrics,
)
from zfwarp.studies.study_runs import RESULT, SIMULATE_DIR, bisect_point, done_record, run_simulate
from zfwarp.studies.study_spec import stored_rows


def run_variants(study, out: Path, client, chart_only: bool = False) -> dict:
    """label -> record of every variant the study runs (read back where done before)."""
    import tomli_w

    records, futures = {}, {}
    for v in study.variants:
        if v.point is None:
            continue
        point_dir = out / "runs" / v.label
        earlier = done_record(point_dir, v.point.hash, any_hash=chart_only)
        if earlier is not None and earlier.get("scene_hash") != v.point.hash:
            print(f"  {v.label}: read back from a run whose scene hash differs ({earlier.get('scene_hash')}: "
                  "made by another version of zfwarp or scene)", flush=True)
        if earlier is not None or chart_only:
            records[v.label] = earlier or {"status": "not run", "error": "not run (--chart-only)"}
            continue
        futures[client.submit(run_simulate, tomli_w.dumps(v.point.table), v.point.hash, str(point_dir),
                              study.device, key=f"study-{v.label}-{time.time_ns()}", pure=False,
                              resources=device_resources(study.device) or None)] = v.label
    if futures:
        for future in as_completed(futures):
            label = futures[future]
            try:
                records[label] = future.result()
            except Exception as err:  # noqa: BLE001 - the worker died under the run
                records[label] = {"status": "failed", "error": f"{type(err).__name__}: {err}"}
            print(f"  {label}: {records[label]['status']} {records[label].get('error', '')}".rstrip(), flush=True)
    return records


def _row(study, variant, record: dict, run_dir: Path) -> tuple[dict, dict | None]:
    row = {"label": variant.label, "source": "study" if variant.point is not None else "added",
           "run_dir": str(run_dir), "overrides": json.dumps(variant.values) if variant.values else "",
           "status": record.get("status", "ok"), "error": record.get("error", "")}
    if row["status"] == "not run" or not (run_dir / "timeseries.h5").is_file():
        row["status"] = row["status"] if row["status"] != "ok" else "failed"
        return row, None
    data = read_run(run_dir)
    summary, scene = data["summary"], data["scene"]
    if variant.point is None and not summary:  # a run made elsewhere that stopped without a summary
        row["status"] = "unstable" if (run_dir / "last_good_state.h5").is_file() else "incomplete"
    device = summary.get("device") or ("CPU" if study.device == "cpu" else study.device)
    row.update(device=device, device_class=device_class(device), precision=scene.get("precision"),
               h_um=1e4 * float(scene.get("grid", {}).get("h_cm", float("nan"))),
               dt_s=(scene.get("time") or {}).get("dt_s"), delta=(scene.get("ib") or {}).get("delta"),
               scheme=(scene.get("ib") or {}).get("scheme"), n_layers=(scene.get("valve") or {}).get("n_layers"),
               rtol=(scene.get("pressure_solver") or {}).get("rtol"),
               preconditioner=(scene.get("pressure_solver") or {}).get("preconditioner", "jacobi"),
               steps=summary.get("steps"), wall_time_s=summary.get("wall_time_s"),
               ms_per_step=summary.get("ms_per_step"), process_wall_s=record.get("process_wall_s"),
               cg_iterations_mean=summary.get("cg_iterations_mean"))
    if row["status"] == "unstable":
        row["unstable_time_s"] = record.get("unstable_time_s")
        if row["unstable_time_s"] is not None:
            row["unstable_time_s"] += data["phase_offset_s"]  # in the cycle's time, as the window
        row["wall_time_s"] = record.get("process_wall_s")  # until it stopped
        return row, None
    if row["status"] != "ok":
        return row, None
    if not covers(data["series"]["t_cycle_s"], study.window_s):
        row.update(status="short", error=f"the run's series ({data['series']['t_cycle_s'][0]:.4g} to "
                   f"{data['series']['t_cycle_s'][-1]:.4g} s of the cycle) does not cover the window")
        return row, None
    row.update(window_metrics(data["series"], study.window_s))
    return row, data


def accuracy_table(study, out: Path, records: dict) -> list[dict]:
    rows, series = [], {}
    for v in study.variants:
        run_dir = v.run_dir if v.point is None else out / "runs" / v.label / SIMULATE_DIR
        row, data = _row(study, v, records.get(v.label, {"status": "ok"}), run_dir)
        if v.point is not None:  # the study's own runs by their place in DIR, which may be moved
            row["run_dir"] = str(run_dir.relative_to(out))
        rows.append(row)
        if data is not None:
            series[v.label] = data["series"]
    ref_row = next(r for r in rows if r["label"] == study.reference)
    if study.reference not in series:
        raise ConfigError(f"reference {study.reference!r}: {ref_row['status']} ({ref_row.get('error') or 'no series'}):"
                          " no errors can be measured against it")
    ref = series[study.reference]
    for row in rows:
        row["is_reference"] = row["label"] == study.reference
        if row["label"] not in series:
            continue
        s = series[row["label"]]
        row["q_l2_error"] = relative_l2(s["t_cycle_s"], s["q_valve_ml_s"], ref["t_cycle_s"], ref["q_valve_ml_s"],
                                        study.window_s)
        for key in COMPARED:
            r0 = ref_row.get(key)
            row[f"rel_{key}"] = (row[key] - r0) / abs(r0) if r0 else None
        if row.get("closure_s") is not None and ref_row.get("closure_s") is not None:
            row["closure_shift_ms"] = 1e3 * (row["closure_s"] - ref_row["closure_s"])
        if study.baseline in series:  # what the variant's own change does, next to its distance from the reference
            b = series[study.baseline]
            row[f"q_l2_vs_{study.baseline}"] = relative_l2(s["t_cycle_s"], s["q_valve_ml_s"], b["t_cycle_s"],
                                                           b["q_valve_ml_s"], study.window_s)
    flags = dominated(rows, time_margin=study.time_margin, error_margin=study.error_margin)
    for row in rows:
        row["dominated_by"] = flags.get(row["label"], "")
    return rows


def write_csv(path: Path, rows: list[dict]) -> None:
    columns = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})


def accuracy_chart(path: Path, study, rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6.5))
    measured = [r for r in rows if r.get("q_l2_error") and r.get("wall_time_s")]
    errors = [r["q_l2_error"] for r in measured] or [1e-3]
    times = [r["wall_time_s"] for r in rows if r.get("wall_time_s")] or [1.0]
    bottom, top = min(errors) / 4, max(errors) * 4
    markers = {"CPU": "o", "GPU": "^"}
    placed = []

    def stagger(x, y):
        """A label a line below those of points up to 2.5 times faster at about the same error: a label
        runs to the right of its point for about that factor of wall time."""
        taken = {line for px, py, line in placed if 0 <= math.log(x / px) < 0.92 and abs(math.log(py / y)) < 0.14}
        line = min(set(range(len(taken) + 1)) - taken)
        placed.append((x, y, line))
        return (6, 3 - 10 * line)

    for r in sorted(rows, key=lambda r: r.get("wall_time_s") or 0.0):
        x = r.get("wall_time_s")
        if not x:
            continue
        marker = markers.get(r.get("device_class"), "s")
        if r.get("is_reference"):
            ax.scatter([x], [bottom * 1.3], marker="*", s=260, color="gold", edgecolor="k", zorder=4)
            ax.annotate(f"{r['label']} (reference, {r.get('device_class')})", (x, bottom * 1.3),
                        textcoords="offset points", xytext=(6, 6), fontsize=8)
        elif r["status"] == "unstable":
            ax.scatter([x], [top / 1.3], marker="x", s=90, color="red", zorder=4)
            at = r.get("unstable_time_s")
            ax.annotate(f"{r['label']}: unstable" + (f" at t = {at * 1e3:.1f} ms" if at else ""), (x, top / 1.3),
                        textcoords="offset points", xytext=stagger(x, top / 1.3), fontsize=8, color="red")
        elif r.get("q_l2_error"):
            hollow = bool(r.get("dominated_by"))
            colour = "tab:blue" if r.get("device_class") == "CPU" else "tab:green"
            ax.scatter([x], [r["q_l2_error"]], marker=marker, s=60, zorder=3,
                       facecolor="none" if hollow else colour, edgecolor=colour)
            ax.annotate(r["label"] + (f" (dominated by {r['dominated_by']})" if hollow else ""), (x, r["q_l2_error"]),
                        textcoords="offset points", xytext=stagger(x, r["q_l2_error"]), fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(bottom, top)
    ax.set_xlim(min(times) / 1.5, max(times) * 2.5)
    ax.set_xlabel("wall time of the time loop (s)")
    ax.set_ylabel(f"relative L2 error of Q_valve(t) against '{study.reference}'")
    a, b = study.window_s
    ax.set_title(f"{Path(study.source).name}: window {a * 1e3:g}-{b * 1e3:g} ms of the cycle", fontsize=10)
    handles = [plt.Line2D([], [], marker="o", ls="", color="tab:blue", label="CPU"),
               plt.Line2D([], [], marker="^", ls="", color="tab:green", label="GPU"),
               plt.Line2D([], [], marker="o", ls="", mfc="none", color="grey", label="dominated (slower, less accurate)"),
               plt.Line2D([], [], marker="*", ls="", color="gold", mec="k", ms=12, label="reference (error 0)"),
               plt.Line2D([], [], marker="x", ls="", color="red", label="unstable (no error)")]
    ax.legend(handles=handles, loc="lower left", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def number_text(value, fmt: str) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)


PAPER_DT = ((5.0, 5e-7), (10.0, 2e-6))  # (h in um, dt in s): the paper's fine and coarse scenes


def run_stability(study, out: Path, client, chart_only: bool = False) -> list[dict]:
    search = dataclasses.asdict(study.dt)
    results, futures = {}, {}
    for p in study.points:
        point_dir = out / "points" / p.label
        result = point_dir / RESULT
        earlier = json.loads(result.read_text()) if result.is_file() else {}
        if earlier.get("search") == search and (earlier.get("status") == "ok" or chart_only):
            results[p.label] = earlier  # a failed search is tried again when the study runs
        elif chart_only:
            results[p.label] = {"status": "not run", "label": p.label, "stable_s": None, "unstable_s": None}
        else:
            futures[client.submit(bisect_point, p.table, p.label, search, str(point_dir), study.device,
                                  key=f"stability-{p.label}-{time.time_ns()}", pure=False,
                                  resources=device_resources(study.device) or None)] = p
    if futures:
        for future in as_completed(futures):
            p = futures[future]
            try:
                answer = future.result()
            except Exception as err:  # noqa: BLE001
                answer = {"status": "failed", "error": f"{type(err).__name__}: {err}", "label": p.label,
                          "stable_s": None, "unstable_s": None}
            answer["search"] = search
            (out / "points" / p.label).mkdir(parents=True, exist_ok=True)
            (out / "points" / p.label / RESULT).write_text(json.dumps(answer, indent=1))
            results[p.label] = answer
            print(f"  {p.label}: largest stable dt {number_text(answer.get('stable_s'), '.3e')} s, unstable at "
                  f"{number_text(answer.get('unstable_s'), '.3e')} s ({answer['status']})", flush=True)
    rows = []
    for p in study.points:
        a = results[p.label]
        h_um = 1e4 * float(p.table["grid"]["h_cm"])
        rows.append({"label": p.label, "value": p.value, "h_um": h_um, "status": a.get("status"),
                     "stable_dt_s": a.get("stable_s"), "unstable_dt_s": a.get("unstable_s"),
                     "stable_confirmed": a.get("low_confirmed"), "unstable_confirmed": a.get("high_confirmed"),
                     "converged": a.get("converged"), "runs": len(a.get("runs", [])),
                     "run_wall_s": round(sum(r.get("process_wall_s") or 0.0 for r in a.get("runs", [])), 1),
                     "trials": ";".join(f"{t['dt_s']:.3e}:{'stable' if t['stable'] else 'unstable'}"
                                        for t in a.get("trials", [])),
                     "unstable_times_s": ";".join(f"{r['dt_s']:.3e}:{r['unstable_time_s'] + study.phase_offset_s:.4f}"
                                                  for r in a.get("runs", []) if r.get("unstable_time_s") is not None),
                     "error": a.get("error", "")})
    return rows


def stability_chart(path: Path, study, rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5))
    for h in sorted({r["h_um"] for r in rows}):
        group = sorted((r for r in rows if r["h_um"] == h), key=lambda r: r["value"])
        xs = [r["value"] for r in group]
        lo = [r["stable_dt_s"] or float("nan") for r in group]
        hi = [r["unstable_dt_s"] or float("nan") for r in group]
        left.plot(xs, lo, "o-", label=f"largest stable dt, h = {h:g} um")
        left.plot(xs, hi, "x--", color="red", alpha=0.7, label=f"smallest unstable dt, h = {h:g} um")
        for x, a, b in zip(xs, lo, hi):
            left.plot([x, x], [a, b], color="grey", lw=4, alpha=0.3)
    measured = [r[k] for r in rows for k in ("stable_dt_s", "unstable_dt_s") if r.get(k)]
    left.set_xscale("log")
    if measured:  # a log axis of nothing but NaN cannot be laid out
        left.set_yscale("log")
    for dt, what in ((study.dt.low_s, "low"), (study.dt.high_s, "high")):  # where the search looked
        left.axhline(dt, color="k", lw=0.8, ls=":")
        left.annotate(f"search {what}: {dt:.2g} s", (0.02, dt), xycoords=("axes fraction", "data"), fontsize=7,
                      textcoords="offset points", xytext=(0, 2))
    left.set_xlabel(study.axis)
    left.set_ylabel("dt (s)")
    left.set_title("largest stable dt (bisection bracket)", fontsize=10)
    left.legend(fontsize=8)
    left.grid(True, which="both", alpha=0.3)
    right.plot(*zip(*PAPER_DT), "s", mfc="none", mec="k", mew=1.5, ms=13, label="the paper's scenes (stable)")
    for h, dt in PAPER_DT:
        right.annotate(f"paper {dt:.0e} s at {h:g} um", (h, dt), textcoords="offset points", xytext=(9, -4), fontsize=8)
    ones = [r for r in rows if r["value"] == 1.0 and r["stable_dt_s"]]
    drawn = [(f"this study ({Path(study.source).name})", ones)] + [
        (f"{d.name}", [r for r in stored_rows(d) or [] if r.get("value") == 1.0 and r.get("stable_dt_s")])
        for d in study.also]
    for (name, group), marker in zip(drawn, "oD^v<>"):
        if not group:
            continue
        right.plot([r["h_um"] for r in group], [r["stable_dt_s"] for r in group], marker, ms=7,
                   label=f"largest stable dt, {study.axis} = 1: {name}")
        for r in group:
            if r.get("unstable_dt_s"):
                right.plot([r["h_um"]] * 2, [r["stable_dt_s"], r["unstable_dt_s"]], color="grey", lw=4, alpha=0.3)
    ones = [r for _, group in drawn for r in group]
    hs = [2.5, 40.0]
    for r in ones[:1]:  # dt ~ h^2 and dt ~ h through the measured point: the two scalings a reader checks
        for power, style in ((2, ":"), (1, "-.")):
            right.plot(hs, [r["stable_dt_s"] * (h / r["h_um"]) ** power for h in hs], style, color="grey",
                       label=f"dt ~ h^{power} through the measured point")
    nu_cm2_s = _kinematic_viscosity(study)
    if nu_cm2_s:  # the largest dt a scene file accepts: the explicit viscous limit
        right.plot(hs, [(h * 1e-4) ** 2 / (6 * nu_cm2_s) for h in hs], "-", color="orange", alpha=0.7,
                   label="explicit viscous limit h^2 / (6 nu)")
    right.set_xscale("log")
    right.set_yscale("log")
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    values = sorted({r["value"] for r in rows})
    left.set_xticks(values)  # the swept values themselves: a log axis labels every minor tick otherwise
    left.xaxis.set_major_formatter(ScalarFormatter())
    left.xaxis.set_minor_formatter(NullFormatter())
    right.xaxis.set_major_formatter(ScalarFormatter())
    right.xaxis.set_minor_formatter(ScalarFormatter())
    right.set_xlabel("grid spacing h (um)")
    right.set_ylabel("dt (s)")
    right.set_title("largest stable dt against h", fontsize=10)
    right.legend(fontsize=8)
    right.grid(True, which="both", alpha=0.3)
    a, b = study.window_s
    fig.suptitle(f"{Path(study.source).name}: stable = completes {a * 1e3:g}-{b * 1e3:g} ms of the cycle "
                 "without exit code 3", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _kinematic_viscosity(study) -> float | None:
    fluid = study.base_table.get("fluid", {})
    mu, rho = fluid.get("viscosity_poise", 0.04), fluid.get("density_g_cm3", 1.0)
    return mu / rho if mu and rho else None
