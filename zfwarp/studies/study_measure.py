"""What a study measures (docs/studies.md): window metrics of a run, the flow waveform's relative
L2 error against the reference, which runs are dominated, and the bisection for the largest stable dt.
numpy only, so that the tests can feed it synthetic series and fake runners.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from zfwarp.analysis.cycle import crossings, integral, trapezoid, window
from zfwarp.config.errors import ConfigError
from zfwarp.config.units import ML_PER_NL, ML_PER_UL

# window metrics compared with the reference's (relative differences in the table)
COMPARED = ("net_volume_nl", "forward_volume_nl", "backflow_volume_nl", "q_max_ul_s", "q_min_ul_s",
            "p_ao_max_mmhg", "p_ao_min_mmhg", "p_ao_mean_mmhg", "gradient_peak_mmhg", "max_speed_cm_s")


def read_run(run_dir: Path) -> dict:
    """A run's time series (cycle time ``t_cycle_s`` = run time + [inlet] phase offset) and summary."""
    import h5py

    path = Path(run_dir) / "timeseries.h5"
    if not path.is_file():
        raise ConfigError(f"{run_dir}: no timeseries.h5 (expected a run directory of python -m zfwarp.simulate)")
    with h5py.File(path, "r", locking=False) as f:  # a run still being written holds the file's lock
        series = {name: np.asarray(f[name][...], dtype=float) for name in f}
        attrs = dict(f.attrs)
    scene = json.loads(attrs["scene_config"]) if "scene_config" in attrs else {}
    offset = float((scene.get("inlet") or {}).get("phase_offset_s") or 0.0)
    summary_path = Path(run_dir) / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    series["t_cycle_s"] = series["t_s"] + offset
    return {"series": series, "summary": summary, "scene": scene, "phase_offset_s": offset}


def _on(t: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    return np.interp(grid, t, y)


def covers(t: np.ndarray, window_s: tuple[float, float]) -> bool:
    """Whether the samples reach both ends of the window, to one sample spacing (a run records no row
    at its start, so a window that starts with the run begins one spacing before its first row)."""
    if len(t) < 2:
        return False
    tol = float(np.max(np.diff(t))) * (1.0 + 1e-9)
    return t[0] <= window_s[0] + tol and t[-1] >= window_s[1] - tol


def relative_l2(t: np.ndarray, q: np.ndarray, t_ref: np.ndarray, q_ref: np.ndarray,
                window_s: tuple[float, float]) -> float:
    """||q - q_ref||_2 / ||q_ref||_2 over the window, both piecewise linear, on the union of their samples.

    The union keeps every sample of both series, so the error of neither is smoothed away; the
    integrals are the trapezoid rule on it (exact for the difference of two piecewise linear series
    only up to its square's curvature between samples, which the union's density bounds).
    """
    a, b = window_s
    grid = np.union1d(t[(t > a) & (t < b)], t_ref[(t_ref > a) & (t_ref < b)])
    grid = np.concatenate([[a], grid, [b]])
    diff = _on(t, q, grid) - _on(t_ref, q_ref, grid)
    ref = _on(t_ref, q_ref, grid)
    norm_ref = integral(grid, ref ** 2, a, b)
    if not norm_ref > 0.0:
        raise ConfigError(f"the reference flow is zero over the window {list(window_s)}: no relative error")
    return math.sqrt(integral(grid, diff ** 2, a, b) / norm_ref)


def _signed_parts(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Integrals of the positive and of the negative part of the piecewise linear y(t), exactly:
    the zero crossings are added as samples before the parts are taken."""
    cross = np.concatenate([crossings(t, y, upward=True), crossings(t, y, upward=False)])
    tt = np.concatenate([t, cross])
    order = np.argsort(tt, kind="stable")
    yy = np.concatenate([y, np.zeros_like(cross)])[order]
    tt = tt[order]
    return trapezoid(tt, np.maximum(yy, 0.0)), trapezoid(tt, np.minimum(yy, 0.0))


def window_metrics(series: dict, window_s: tuple[float, float]) -> dict:
    """Flows, volumes and pressures over the window (cycle time): what every run of a study reports."""
    a, b = window_s
    t = series["t_cycle_s"]
    q = series["q_valve_ml_s"]
    tw, qw = window(t, q, a, b)
    _, paow = window(t, series["p_ao_mmhg"], a, b)
    _, dpw = window(t, series["p_v_mmhg"] - series["p_ao_mmhg"], a, b)
    inside = (t >= a) & (t <= b)
    reversal = crossings(tw, qw, upward=False)
    forward, backward = _signed_parts(tw, qw)
    # closed: the backflow after its peak has fallen to a tenth of it (the leaflets have met; what
    # is left is the slow leak and the closed valve's bulging)
    low = int(np.argmin(qw))
    closed = crossings(tw[low:], qw[low:] - 0.1 * qw[low], upward=True) if qw[low] < 0 else np.array([])
    return {
        "net_volume_nl": integral(tw, qw, a, b) / ML_PER_NL,
        "forward_volume_nl": forward / ML_PER_NL,
        "backflow_volume_nl": -backward / ML_PER_NL,
        "q_max_ul_s": float(qw.max()) / ML_PER_UL, "q_min_ul_s": float(qw.min()) / ML_PER_UL,
        "p_ao_max_mmhg": float(paow.max()), "p_ao_min_mmhg": float(paow.min()),
        "p_ao_mean_mmhg": integral(tw, paow, a, b) / (b - a),
        "gradient_peak_mmhg": float(dpw.max()),
        "max_speed_cm_s": float(series["max_speed_cm_s"][inside].max()) if inside.any() else float("nan"),
        "flow_reversal_s": float(reversal[0]) if reversal.size else None,
        "closure_s": float(closed[0]) if closed.size else None,
    }


def dominated(rows: list[dict], key_cost: str = "wall_time_s", key_error: str = "q_l2_error",
              time_margin: float = 0.10, error_margin: float = 0.05) -> dict:
    """label -> the label of a run that dominates it: no slower and no less accurate, and clearly
    better in one of the two, where "no worse" and "clearly better" allow the margins (relative):
    wall times on a shared machine vary by several per cent, so a run 3 % faster at an equal error
    does not dominate.

    Only rows with both numbers take part (an unstable run has no error) and only within one device
    class: a CPU variant beaten by a GPU run is a statement about hardware, not about the variant.
    Of several dominating runs, the fastest is named.
    """
    usable = [r for r in rows if r.get(key_cost) is not None and r.get(key_error) is not None]
    ct, ce = 1.0 + time_margin, 1.0 + error_margin

    def beats(o, r):
        no_worse = o[key_cost] <= r[key_cost] * ct and o[key_error] <= r[key_error] * ce
        clearly = o[key_cost] * ct < r[key_cost] or o[key_error] * ce < r[key_error]
        return no_worse and clearly

    out = {}
    for r in usable:
        better = [o for o in usable if o is not r and o.get("device_class") == r.get("device_class") and beats(o, r)]
        if better:
            out[r["label"]] = min(better, key=lambda o: o[key_cost])["label"]
    return out


def device_class(device: str) -> str:
    """CPU or GPU, from a summary's device description (e.g. 'CPU', 'NVIDIA H100 80GB HBM3')."""
    return "CPU" if not device or "cpu" in device.lower() else "GPU"


def largest_stable_dt(is_stable, low_s: float, high_s: float, ratio: float, max_runs: int,
                      check_low: bool = False, check_high: bool = False) -> dict:
    """Bisection in log(dt) for the largest dt with ``is_stable(dt)`` true.

    ``low_s`` is taken as stable and ``high_s`` as unstable unless check_low / check_high asks for a
    run; each trial is the geometric mean of the bracket, until high / low <= ratio or max_runs runs.
    Returns the bracket (``stable_s`` the largest dt seen stable, ``unstable_s`` the smallest seen
    unstable), the trials in order, and whether each end was confirmed by a run.
    """
    trials = []

    def trial(dt):
        stable = bool(is_stable(dt))
        trials.append({"dt_s": dt, "stable": stable})
        return stable

    low, high = float(low_s), float(high_s)
    low_confirmed = high_confirmed = False
    if check_high and len(trials) < max_runs:
        if trial(high):  # the whole bracket is stable: its top is the answer's lower bound
            return {"stable_s": high, "unstable_s": None, "trials": trials, "low_confirmed": True,
                    "high_confirmed": False, "converged": False}
        high_confirmed = True
    if check_low and len(trials) < max_runs:
        if not trial(low):
            return {"stable_s": None, "unstable_s": low, "trials": trials, "low_confirmed": False,
                    "high_confirmed": True, "converged": False}
        low_confirmed = True
    while high / low > ratio and len(trials) < max_runs:
        mid = math.sqrt(low * high)
        if trial(mid):
            low, low_confirmed = mid, True
        else:
            high, high_confirmed = mid, True
    return {"stable_s": low, "unstable_s": high, "trials": trials, "low_confirmed": low_confirmed,
            "high_confirmed": high_confirmed, "converged": high / low <= ratio}
