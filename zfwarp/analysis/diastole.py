"""The closed valve: whether it sealed (``judge_closure``), the snapshot its diastolic leaflet means are
read at (``reading_instant``), and each mean against the closing load over the closed phase
(``closed_phase_mechanics``). From ``cycle.cycle_metrics`` and arrays; numpy only.

The reading rule. The authors' analysis scripts read their means at single hard-coded output frames,
and the paper's diastolic frame of its resolution figure is an end-diastolic one: the closed valve 4.7
ms into the next cycle, before the next ejection (docs/validation.md, section 3). zfwarp reads them at
the end of diastole of the reported cycle: the last structure snapshot at or before the end of the
closed phase, which ends at the cycle's end or where P_V - P_Ao turns positive again, whichever comes
first (``cycle_metrics``' ``diastole_s``). The cycle's end bounds it so that a run of that many
cycles holds the instant, and the mean does not depend on the run going on. A valve that never closes
has no diastole: it is read at the snapshot nearest its peak closing load and said to be.
"""

from __future__ import annotations

import numpy as np

from zfwarp.analysis.cycle import AnalysisError
from zfwarp.analysis.mechanics import MECHANICS_MEAN_KEYS, leaflet_mechanics, mechanics_means

RULE_END_OF_DIASTOLE = ("end of diastole: the last structure snapshot of the closed phase (closure to the cycle's "
                        "end or to P_V > P_Ao, whichever first)")
RULE_NO_CLOSURE = "no closure: fallback instant at peak load"
RULE_NO_SNAPSHOT = "no structure snapshot in the closed phase: the snapshot nearest the end of diastole"
# zfwarp's threshold for "robust closure" (the paper states none: "no regurgitation or leak"): the closed
# phase's backflow at most 2 % of the forward volume. Sealed runs of the default and coarse scenes
# leak -2.5 to -1.7 nl (net forward, under 1 %), leaking ones 23 to 80 nl (8 % and more of 266 nl).
SEALED_LEAK_FRACTION = 0.02
# a snapshot written at an instant is a step's time, which float sums leave a few ulps off it
_TIME_TOL_S = 1e-9


def closed_phase_s(metrics: dict) -> float:
    """How long the cycle is closed: closure (or, without one, the flow's reversal) to the cycle's end,
    and the cycle's start to its systole where that starts inside the cycle."""
    start = metrics["closure_s"] if metrics["closure_s"] is not None else metrics["systole_end_s"]
    before = max(metrics["systole_start_s"] - metrics["cycle_start_s"], 0.0)
    return metrics["cycle_end_s"] - start + before


def judge_closure(metrics: dict) -> dict:
    """Closure time, closing volume, the closed phase's leak (volume, mean flow, share of the forward
    volume) and the verdict: ``sealed`` (closed, leak at most SEALED_LEAK_FRACTION of the forward
    volume), ``leaks`` (closed, more) or ``no closure`` (the backflow never ends in the cycle)."""
    leak_nl = metrics["regurgitant_volume_nl"]
    duration = closed_phase_s(metrics)
    fraction = leak_nl / metrics["forward_volume_nl"]
    if metrics["closure_s"] is None:
        verdict = "no closure"
    else:
        verdict = "sealed" if fraction <= SEALED_LEAK_FRACTION else "leaks"
    return {"verdict": verdict, "closure_s": metrics["closure_s"], "closing_volume_nl": metrics["closing_volume_nl"],
            "leak_volume_nl": leak_nl, "closed_phase_s": duration,
            "leak_mean_flow_nl_s": leak_nl / duration if duration > 0 else None,
            "leak_fraction_of_forward": fraction, "sealed_threshold_fraction": SEALED_LEAK_FRACTION,
            "threshold": f"zfwarp's, not the paper's (it states none): a closed-phase leak of at most "
                         f"{SEALED_LEAK_FRACTION:.0%} of the forward volume"}


def reading_instant(metrics: dict, snapshot_t_s) -> dict:
    """The snapshot the diastolic means are read at, by the module's rule: {"index", "t_s", "rule"}."""
    t = np.asarray(snapshot_t_s, dtype=float)
    if not t.size:
        raise AnalysisError("no structure snapshot to read the leaflet mechanics at")
    if metrics["closure_s"] is None:
        index, rule = int(np.argmin(np.abs(t - metrics["peak_load_s"]))), RULE_NO_CLOSURE
    else:
        closed = np.flatnonzero((t >= metrics["closure_s"] - _TIME_TOL_S) & (t <= metrics["diastole_s"] + _TIME_TOL_S))
        if closed.size:
            index, rule = int(closed[-1]), RULE_END_OF_DIASTOLE
        else:
            index, rule = int(np.argmin(np.abs(t - metrics["diastole_s"]))), RULE_NO_SNAPSHOT
    return {"index": index, "t_s": float(t[index]), "rule": rule}


def closing_load_mmhg(series: dict, t_s) -> np.ndarray:
    """P_Ao - P_V (mmHg) at the instants t_s, linear between samples: the load on the closed valve."""
    t = np.asarray(series["t_s"], dtype=float)
    return np.interp(t_s, t, series["p_ao_mmhg"]) - np.interp(t_s, t, series["p_v_mmhg"])


def closed_phase_mechanics(model, snapshots: dict, series: dict, metrics: dict, layer: int = 0) -> dict:
    """Each leaflet mean (layer ``layer``) and the closing load at every snapshot of the closed phase
    (closure, or without one the flow's reversal, to ``closed_phase_end_s``), with the band (min, max)
    of each mean over them and the reading of ``reading_instant`` (mechanics, load, rule).

    snapshots: ``t_s`` (s,), ``point_index`` (m,), ``positions_cm`` (s, m, 3), as
    ``output.snapshots.read_snapshots`` gives them; the points not saved keep the model's positions.
    """
    t = np.asarray(snapshots["t_s"], dtype=float)
    start = metrics["closure_s"] if metrics["closure_s"] is not None else metrics["systole_end_s"]
    inside = np.flatnonzero((t >= start - _TIME_TOL_S) & (t <= metrics["closed_phase_end_s"] + _TIME_TOL_S))
    reading = reading_instant(metrics, t)
    positions = np.array(model.points_cm, dtype=float)

    def means_at(i):
        positions[snapshots["point_index"]] = snapshots["positions_cm"][i]
        return mechanics_means(leaflet_mechanics(model, positions, layer=layer))

    rows = [means_at(i) for i in inside]
    table = {"t_s": t[inside].tolist(), "load_mmhg": closing_load_mmhg(series, t[inside]).tolist(),
             **{key: [row[key] for row in rows] for key in MECHANICS_MEAN_KEYS}}
    band = {key: [min(values), max(values)] if values else None
            for key, values in table.items() if key != "t_s"}
    at = rows[list(inside).index(reading["index"])] if reading["index"] in inside else means_at(reading["index"])
    reading.update(load_mmhg=float(closing_load_mmhg(series, reading["t_s"])), **at)
    return {"reading": reading, "closed_phase": table, "band": band, "layer": layer}


def closure_lines(closure: dict) -> list:
    """The closure's verdict as the report prints it."""
    at = "no closure" if closure["closure_s"] is None else f"closure at t = {closure['closure_s']:.4f} s"
    closing = "" if closure["closing_volume_nl"] is None else f", closing volume {closure['closing_volume_nl']:.1f} nl"
    flow = closure["leak_mean_flow_nl_s"]
    return [f"{at}{closing}; closed-phase leak {closure['leak_volume_nl']:.1f} nl over "
            f"{closure['closed_phase_s'] * 1e3:.1f} ms (mean {'-' if flow is None else f'{flow:.0f}'} nl/s, {closure['leak_fraction_of_forward']:+.1%} of "
            f"the forward volume): {closure['verdict']}",
            f"  against the paper's robust closure; threshold {closure['threshold']}"]


def reading_lines(mechanics: dict) -> list:
    """The reading instant, its load and each mean's band over the closed phase, as the report prints them."""
    r, band, table = mechanics["reading"], mechanics["band"], mechanics["closed_phase"]
    lines = [f"leaflet means (layer {mechanics['layer']}) read at t = {r['t_s']:.4f} s, P_Ao - P_V = "
             f"{r['load_mmhg']:.3f} mmHg ({r['rule']})"]
    if table["t_s"]:
        lines.append(f"  band over the closed phase ({len(table['t_s'])} snapshots, {table['t_s'][0]:.4f} to "
                     f"{table['t_s'][-1]:.4f} s, load {band['load_mmhg'][0]:.3f} to {band['load_mmhg'][1]:.3f} mmHg):")
        lines += [f"  {key:<22} {r[key]:>12.4g}  [{band[key][0]:.4g}, {band[key][1]:.4g}]"
                  for key in MECHANICS_MEAN_KEYS]
    return lines


def closed_phase_csv(mechanics: dict) -> str:
    """The closed phase's table, one snapshot a row: t_s, load_mmhg and the six means."""
    table = mechanics["closed_phase"]
    keys = ("t_s", "load_mmhg", *MECHANICS_MEAN_KEYS)
    rows = [",".join(keys)] + [",".join(f"{table[k][i]:.8g}" for k in keys) for i in range(len(table["t_s"]))]
    return "\n".join(rows) + "\n"
