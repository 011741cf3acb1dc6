"""The paper's flow and pressure metrics of one cardiac cycle, from the sampled time series.

Time series are piecewise linear between samples: windows are cut at interpolated instants and
integrated by the trapezoid rule, so a metric does not jump when an event falls between samples.
"""

from __future__ import annotations

import math

import numpy as np

from zfwarp.config.errors import ZfwarpError
from zfwarp.config.units import ML_PER_NL, ML_PER_UL


class AnalysisError(ZfwarpError, ValueError):
    """The data cannot give the metric asked for (a partial cycle, no forward flow, no closure)."""


def trapezoid(t: np.ndarray, y: np.ndarray) -> float:
    return float(0.5 * np.sum(np.diff(t) * (y[1:] + y[:-1])))


def window(t, y, a, b):
    """(t, y) on [a, b]: the samples strictly inside and y interpolated at a and b."""
    inside = (t > a) & (t < b)
    return (np.concatenate([[a], t[inside], [b]]),
            np.concatenate([[np.interp(a, t, y)], y[inside], [np.interp(b, t, y)]]))


def integral(t, y, a, b) -> float:
    return trapezoid(*window(t, y, a, b))


def crossings(t, y, upward: bool) -> np.ndarray:
    """Instants where y turns positive (upward) or negative, interpolated between samples."""
    side = y > 0 if upward else y < 0
    i = np.flatnonzero(~side[:-1] & side[1:])
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def _cycle_number(t: np.ndarray, cycle_s: float, cycle: int) -> int:
    """The cycle's number counted from 1, as the paper does (cycle c covers [(c - 1) T, c T]); a
    negative ``cycle`` counts back from the last complete one (-1: the last).

    A cycle is complete when the samples reach within one sample spacing of both of its ends.
    """
    if cycle == 0:
        raise AnalysisError("cycle 0: cycles count from 1 (the paper's second cycle is 2); negative ones count "
                            "back from the last complete")
    if len(t) < 3:
        raise AnalysisError(f"the time series has {len(t)} samples: too few for a cycle")
    tol = float(np.max(np.diff(t)))
    first = math.ceil((t[0] - tol) / cycle_s) + 1
    last = math.floor((t[-1] + tol) / cycle_s)
    number = last + 1 + cycle if cycle < 0 else cycle
    if not first <= number <= last:
        have = f"cycles {first} to {last}" if last >= first else "no complete cycle"
        raise AnalysisError(f"cycle {cycle}: the time series ({t[0]:.6g} to {t[-1]:.6g} s, cycle {cycle_s:g} s) "
                            f"holds {have}")
    return number


def cycle_metrics(series: dict, cycle_s: float, tube_radius_cm: float, density_g_cm3: float,
                  viscosity_poise: float, cycle: int = -1) -> dict:
    """The paper's flow and pressure metrics over one cycle (default: the last complete one).

    series: ``t_s``, ``p_v_mmhg``, ``p_ao_mmhg``, ``q_valve_ml_s`` (+z forward). Systole runs from the
    instant P_V - P_Ao turns positive (the last such instant before the flow peak) to the instant the
    valve flow turns negative after its peak; Q_mean and the gradients are means over it. The closing
    transient runs on until Q turns positive again (closure); the net backward volume over the rest of
    the cycle is the regurgitant volume (stroke = forward - closing - regurgitant when systole starts
    inside the cycle; it may start up to a cycle before the flow peak, before the cycle does).

    The closed phase runs from closure to the cycle's end or to the instant P_V - P_Ao turns positive
    again, whichever comes first (``closed_phase_end_s``); ``diastole_s`` is its end, the end of diastole,
    where the paper's diastolic frames were taken (docs/validation.md), and None where the valve does not
    close. ``peak_load_s`` is the instant of the largest closing load P_Ao - P_V from the flow's reversal
    to the closed phase's end: a valve that does not close is read there instead, and said to be.
    """
    t = np.asarray(series["t_s"], dtype=float)
    q = np.asarray(series["q_valve_ml_s"], dtype=float)
    p_ao = np.asarray(series["p_ao_mmhg"], dtype=float)
    dp = np.asarray(series["p_v_mmhg"], dtype=float) - p_ao
    number = _cycle_number(t, cycle_s, cycle)
    c0, c1 = (number - 1) * cycle_s, number * cycle_s
    tw, qw = window(t, q, c0, c1)
    _, paow = window(t, p_ao, c0, c1)

    peak = int(np.argmax(qw))
    t_peak, q_max = float(tw[peak]), float(qw[peak])
    if q_max <= 0.0:
        raise AnalysisError(f"cycle {number} ({c0:.6g} to {c1:.6g} s): no forward flow through the valve")
    # systole may begin shortly before the cycle does: look back up to a cycle from the peak
    starts = crossings(t, dp, upward=True)
    starts = starts[(starts <= t_peak) & (starts > t_peak - cycle_s)]
    if not starts.size and dp[0] > 0.0 and t[0] > t_peak - cycle_s:
        starts = t[:1]  # the series starts in systole (a run's first cycle: the outlet starts at P_V)
    if not starts.size:
        raise AnalysisError(f"cycle {number}: P_V - P_Ao does not turn positive in the cycle before the flow "
                            f"peak at t = {t_peak:.6g} s")
    ends = crossings(tw, qw, upward=False)
    ends = ends[ends > t_peak]
    if not ends.size:
        raise AnalysisError(f"cycle {number}: the valve flow does not turn negative after its peak at "
                            f"t = {t_peak:.6g} s (the valve did not close in the cycle)")
    t_start, t_end = float(starts[-1]), float(ends[0])
    rises = crossings(tw, qw, upward=True)
    rises = rises[rises > t_end]
    t_closed = float(rises[0]) if rises.size else None

    stroke = integral(t, q, c0, c1)
    forward = integral(t, q, t_start, t_end)
    closing = -integral(t, q, t_end, t_closed) if t_closed is not None else None
    # the closed phase: the cycle outside [systole start, closure]; a valve that never seals (Q negative
    # to the cycle's end) counts all its backward volume as regurgitant
    rest_start = t_closed if t_closed is not None else t_end
    regurgitant = -integral(t, q, rest_start, c1) - (integral(t, q, c0, t_start) if t_start > c0 else 0.0)
    # the next systole may start before the cycle ends: the closed phase stops there
    reopens = crossings(tw, window(t, dp, c0, c1)[1], upward=True)
    reopens = reopens[reopens > rest_start]
    closed_end = float(reopens[0]) if reopens.size else c1
    tl, load = window(t, -dp, t_end, closed_end)
    peak_load = float(tl[int(np.argmax(load))])
    q_mean = forward / (t_end - t_start)
    area = math.pi * tube_radius_cm ** 2
    reynolds = density_g_cm3 * tube_radius_cm / (area * viscosity_poise)
    _, dps = window(t, dp, t_start, t_end)
    return {
        "cycle": number, "cycle_start_s": c0, "cycle_end_s": c1,
        "stroke_volume_nl": stroke / ML_PER_NL,
        "forward_volume_nl": forward / ML_PER_NL,
        "closing_volume_nl": None if closing is None else closing / ML_PER_NL,
        "regurgitant_volume_nl": regurgitant / ML_PER_NL,
        "q_max_ul_s": q_max / ML_PER_UL, "q_mean_ul_s": q_mean / ML_PER_UL,
        "re_max": reynolds * q_max, "re_mean": reynolds * q_mean,
        "p_ao_min_mmhg": float(paow.min()), "p_ao_max_mmhg": float(paow.max()),
        "p_ao_mean_mmhg": integral(t, p_ao, c0, c1) / cycle_s,
        "gradient_peak_mmhg": float(dps.max()),
        "gradient_mean_mmhg": integral(t, dp, t_start, t_end) / (t_end - t_start),
        "systole_start_s": t_start, "systole_end_s": t_end, "peak_systole_s": t_peak,
        "closure_s": t_closed,
        "closed_phase_end_s": closed_end,
        "diastole_s": closed_end if t_closed is not None else None,
        "peak_load_s": peak_load,
    }


def cycle_phase(time_s: float, metrics: dict) -> str:
    """The phase at ``time_s`` of any cycle, by the analysed one's events (``cycle_metrics``) repeated
    every cycle: systole (P_V > P_Ao to Q < 0), closing (to closure) or diastole (closed)."""
    cycle_s = metrics["cycle_end_s"] - metrics["cycle_start_s"]
    since_start = (time_s - metrics["systole_start_s"]) % cycle_s
    if since_start < metrics["systole_end_s"] - metrics["systole_start_s"]:
        return "systole"
    closure = metrics["closure_s"] if metrics["closure_s"] is not None else metrics["systole_start_s"] + cycle_s
    return "closing" if since_start < closure - metrics["systole_start_s"] else "diastole"
