"""What a valve run reports (the paper's Results): cycle metrics from the sampled time series,
leaflet mechanics from the structure, and the paper's values to compare with. numpy only.

Time series are piecewise linear between samples: windows are cut at interpolated instants and
integrated by the trapezoid rule, so a metric does not jump when an event falls between samples.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ZfwarpError
from .units import ML_PER_NL, ML_PER_UL
from .valve.constitutive import StressEstimate
from .valve.model import DIRECTION_CIRC, DIRECTION_CROSS_LAYER, DIRECTION_RADIAL, KIND_LEAFLET

# The paper's FSI results (second cycle, fine scene: the paper's results section and its table). Mechanics: diastole, layer 1.
PAPER_VALUES = {
    "stroke_volume_nl": 266.0, "q_max_ul_s": 5.25, "q_mean_ul_s": 2.85, "re_max": 2.30, "re_mean": 1.25,
    "p_ao_min_mmhg": 0.52, "p_ao_max_mmhg": 2.14, "p_ao_mean_mmhg": 1.10,
    "gradient_peak_mmhg": 0.62, "gradient_mean_mmhg": 0.34,
    "stretch_circ_mean": 1.12, "stress_circ_mean": 2.36e4, "modulus_circ_mean": 1.36e6,
    "stretch_radial_mean": 1.44, "stress_radial_mean": 4.09e3, "modulus_radial_mean": 9.16e4,
}
MECHANICS_MEAN_KEYS = ("stretch_circ_mean", "stretch_radial_mean", "stress_circ_mean", "stress_radial_mean",
                       "modulus_circ_mean", "modulus_radial_mean")


class AnalysisError(ZfwarpError, ValueError):
    """The data cannot give the metric asked for (a partial cycle, no forward flow, no closure)."""


# --- cycle metrics -----------------------------------------------------------------------------------

def _trapezoid(t: np.ndarray, y: np.ndarray) -> float:
    return float(0.5 * np.sum(np.diff(t) * (y[1:] + y[:-1])))


def _window(t, y, a, b):
    """(t, y) on [a, b]: the samples strictly inside and y interpolated at a and b."""
    inside = (t > a) & (t < b)
    return (np.concatenate([[a], t[inside], [b]]),
            np.concatenate([[np.interp(a, t, y)], y[inside], [np.interp(b, t, y)]]))


def _integral(t, y, a, b) -> float:
    return _trapezoid(*_window(t, y, a, b))


def _crossings(t, y, upward: bool) -> np.ndarray:
    """Instants where y turns positive (upward) or negative, interpolated between samples."""
    side = y > 0 if upward else y < 0
    i = np.flatnonzero(~side[:-1] & side[1:])
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def _cycle_number(t: np.ndarray, cycle_s: float, cycle: int) -> int:
    """Absolute cycle number (cycle c covers [c T, (c + 1) T]); negative counts back from the last complete.

    A cycle is complete when the samples reach within one sample spacing of both of its ends.
    """
    if len(t) < 3:
        raise AnalysisError(f"the time series has {len(t)} samples: too few for a cycle")
    tol = float(np.max(np.diff(t)))
    first = math.ceil((t[0] - tol) / cycle_s)
    last = math.floor((t[-1] + tol) / cycle_s) - 1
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
    """
    t = np.asarray(series["t_s"], dtype=float)
    q = np.asarray(series["q_valve_ml_s"], dtype=float)
    p_ao = np.asarray(series["p_ao_mmhg"], dtype=float)
    dp = np.asarray(series["p_v_mmhg"], dtype=float) - p_ao
    number = _cycle_number(t, cycle_s, cycle)
    c0, c1 = number * cycle_s, (number + 1) * cycle_s
    tw, qw = _window(t, q, c0, c1)
    _, paow = _window(t, p_ao, c0, c1)

    peak = int(np.argmax(qw))
    t_peak, q_max = float(tw[peak]), float(qw[peak])
    if q_max <= 0.0:
        raise AnalysisError(f"cycle {number} ({c0:.6g} to {c1:.6g} s): no forward flow through the valve")
    # systole may begin shortly before the cycle does: look back up to a cycle from the peak
    starts = _crossings(t, dp, upward=True)
    starts = starts[(starts <= t_peak) & (starts > t_peak - cycle_s)]
    if not starts.size and dp[0] > 0.0 and t[0] > t_peak - cycle_s:
        starts = t[:1]  # the series starts in systole (a run's first cycle: the outlet starts at P_V)
    if not starts.size:
        raise AnalysisError(f"cycle {number}: P_V - P_Ao does not turn positive in the cycle before the flow "
                            f"peak at t = {t_peak:.6g} s")
    ends = _crossings(tw, qw, upward=False)
    ends = ends[ends > t_peak]
    if not ends.size:
        raise AnalysisError(f"cycle {number}: the valve flow does not turn negative after its peak at "
                            f"t = {t_peak:.6g} s (the valve did not close in the cycle)")
    t_start, t_end = float(starts[-1]), float(ends[0])
    rises = _crossings(tw, qw, upward=True)
    rises = rises[rises > t_end]
    t_closed = float(rises[0]) if rises.size else None

    stroke = _integral(t, q, c0, c1)
    forward = _integral(t, q, t_start, t_end)
    closing = -_integral(t, q, t_end, t_closed) if t_closed is not None else None
    # the closed phase: the cycle outside [systole start, closure]; a valve that never seals (Q negative
    # to the cycle's end) counts all its backward volume as regurgitant
    rest_start = t_closed if t_closed is not None else t_end
    regurgitant = -_integral(t, q, rest_start, c1) - (_integral(t, q, c0, t_start) if t_start > c0 else 0.0)
    q_mean = forward / (t_end - t_start)
    area = math.pi * tube_radius_cm ** 2
    reynolds = density_g_cm3 * tube_radius_cm / (area * viscosity_poise)
    _, dps = _window(t, dp, t_start, t_end)
    return {
        "cycle": number, "cycle_start_s": c0, "cycle_end_s": c1,
        "stroke_volume_nl": stroke / ML_PER_NL,
        "forward_volume_nl": forward / ML_PER_NL,
        "closing_volume_nl": None if closing is None else closing / ML_PER_NL,
        "regurgitant_volume_nl": regurgitant / ML_PER_NL,
        "q_max_ul_s": q_max / ML_PER_UL, "q_mean_ul_s": q_mean / ML_PER_UL,
        "re_max": reynolds * q_max, "re_mean": reynolds * q_mean,
        "p_ao_min_mmhg": float(paow.min()), "p_ao_max_mmhg": float(paow.max()),
        "p_ao_mean_mmhg": _integral(t, p_ao, c0, c1) / cycle_s,
        "gradient_peak_mmhg": float(dps.max()),
        "gradient_mean_mmhg": _integral(t, dp, t_start, t_end) / (t_end - t_start),
        "systole_start_s": t_start, "systole_end_s": t_end, "peak_systole_s": t_peak,
        "closure_s": t_closed,
        # mechanics and pictures in diastole: halfway through the closed (loaded) phase
        "diastole_s": 0.5 * (rest_start + c1),
    }


# --- leaflet mechanics -------------------------------------------------------------------------------

def _layer_grid(model, layer: int) -> np.ndarray:
    """(N, K) model point ids of the (j, k) grid points of one leaflet layer."""
    jk = model.point_jk
    on = (model.point_layer == layer) & (model.point_kind == KIND_LEAFLET) & (jk[:, 0] >= 0)
    if not on.any():
        raise AnalysisError(f"the structure has no leaflet grid points in layer {layer}")
    ids = np.flatnonzero(on)
    n, kk = jk[ids, 0].max() + 1, jk[ids, 1].max() + 1
    if len(ids) != n * kk:
        raise AnalysisError(f"layer {layer}: {len(ids)} grid points do not fill an {n} x {kk} grid")
    grid = np.empty((n, kk), dtype=np.int64)
    grid[jk[ids, 0], jk[ids, 1]] = ids
    return grid


def _fibres(model, layer: int, grid: np.ndarray):
    """The grid links of one layer, each the chain of pieces split_long_links made of it.

    Returns (piece link ids, fibre index of each piece, (f, 2) grid-point ends of each fibre).
    """
    fibre_dir = (model.link_direction == DIRECTION_CIRC) | (model.link_direction == DIRECTION_RADIAL)
    ends = model.link_ends
    pieces = np.flatnonzero(fibre_dir & (model.point_layer[ends[:, 0]] == layer)
                            & (model.point_layer[ends[:, 1]] == layer))
    on_grid = np.zeros(model.n_points, bool)
    on_grid[grid.ravel()] = True
    a, b = ends[pieces, 0], ends[pieces, 1]
    # label every split point with the smallest id on its chain (a chain is at most a few pieces long)
    label = np.arange(model.n_points)
    inner = ~on_grid[a] & ~on_grid[b]
    while True:
        low = np.minimum(label[a[inner]], label[b[inner]])
        new = label.copy()
        np.minimum.at(new, a[inner], low)
        np.minimum.at(new, b[inner], low)
        if np.array_equal(new, label):
            break
        label = new
    # a piece with a split end belongs to that chain; a direct link between grid points is its own
    key = np.where(~on_grid[a], label[a], np.where(~on_grid[b], label[b], model.n_points + pieces))
    _, fibre = np.unique(key, return_inverse=True)
    grid_end = np.concatenate([np.where(on_grid[a], a, -1), np.where(on_grid[b], b, -1)])
    owner = np.concatenate([fibre, fibre])
    keep = grid_end >= 0
    order = np.argsort(owner[keep], kind="stable")
    fibre_ends = grid_end[keep][order]
    if len(fibre_ends) != 2 * (fibre.max() + 1):
        raise AnalysisError(f"layer {layer}: a fibre does not join two grid points")
    return pieces, fibre, fibre_ends.reshape(-1, 2)


def _leaflet_thickness_cm(model, n_layers: int) -> float:
    if "thickness_um" in model.metadata:
        return float(model.metadata["thickness_um"]) * 1e-4
    cross = model.link_direction == DIRECTION_CROSS_LAYER
    if n_layers > 1 and cross.any():
        return float(np.median(model.link_rest_length_cm[cross])) * (n_layers - 1)
    raise AnalysisError("the leaflet thickness is not in the model (one layer, no thickness_um in its metadata): "
                        "pass thickness_cm")


def leaflet_mechanics(model, positions_cm: np.ndarray, layer: int = 0, thickness_cm: float | None = None) -> dict:
    """Stretch, stress and tangent modulus of one leaflet layer at the given positions (n, 3) cm.

    Layer 0 is the original, untranslated layer: the paper's layer 1 ("the original membranous layer on
    the aortic side", MATLAB counts from 1), where it reads stretch and stress.

    The estimator is the builder's (valve.constitutive.estimate_stress, the authors'): at each (j, k)
    point and direction, the mean over the fibres at the point of tau / (w t) and (d tau / d eps) / (w t),
    w half the sum of the distances to the point's cross-direction neighbours. Each layer carries 1 /
    n_layers of the tension, so t is the layer's share of the thickness, t_total / n_layers: the numbers
    equal the builder's, which uses the single-layer law and t_total, at the same positions. A fibre
    split into pieces counts as one link between its grid points (as in the authors' FSI post-processing,
    which reads the grid points only): its length is the distance between them, its rest length the sum
    of its pieces'. (The pieces' own lengths would make the fibre depend on where the split points drift.)
    Means are over the points where a value is nonzero (the authors').

    Per link (all model links): ``link_stretch`` L / R, and for the fibre pieces of this layer
    ``link_stress_dyn_cm2`` and ``link_modulus_dyn_cm2`` from the piece's own tension and its fibre's
    width (the mean of the widths at the fibre's ends); NaN on other links. Per point: (N, K) arrays,
    NaN where no fibre of the direction meets the point (the builder's estimator has 0 there).
    """
    x = np.asarray(positions_cm, dtype=float)
    grid = _layer_grid(model, layer)
    n_layers = int(model.metadata.get("n_layers", model.point_layer.max() + 1))
    t_layer = (thickness_cm if thickness_cm is not None else _leaflet_thickness_cm(model, n_layers)) / n_layers
    pieces, fibre, fibre_ends = _fibres(model, layer, grid)

    ends = model.link_ends
    link_length = np.linalg.norm(x[ends[:, 1]] - x[ends[:, 0]], axis=1)
    rest = model.link_rest_length_cm
    n_fibres = len(fibre_ends)
    length = np.linalg.norm(x[fibre_ends[:, 1]] - x[fibre_ends[:, 0]], axis=1)
    fibre_rest = np.bincount(fibre, rest[pieces], n_fibres)
    first = np.zeros(n_fibres, dtype=np.int64)
    first[fibre] = pieces
    kappa, eta, direction = model.link_kappa_dyn[first], model.link_eta[first], model.link_direction[first]

    def tau_and_slope(strain, k, e):
        grow = np.exp(e * np.maximum(strain, 0.0))
        return np.where(strain > 0, k * (grow - 1.0), 0.0), np.where(strain > 0, k * e * grow, 0.0)

    fibre_stretch = length / fibre_rest
    tau, slope = tau_and_slope(fibre_stretch - 1.0, kappa, eta)

    # widths at each grid point: circumferential fibres span the radial neighbours and vice versa
    gx = x[grid]                                                             # (N, K, 3)
    dk = np.linalg.norm(np.diff(gx, axis=1), axis=2)
    width_circ = 0.5 * (np.pad(dk, ((0, 0), (1, 0))) + np.pad(dk, ((0, 0), (0, 1))))
    dj = np.linalg.norm(np.roll(gx, -1, axis=0) - gx, axis=2)
    width_radial = 0.5 * (dj + np.roll(dj, 1, axis=0))
    slot = np.empty(model.n_points, dtype=np.int64)
    slot[grid.ravel()] = np.arange(grid.size)

    result = {"layer": layer, "n_layers": n_layers, "layer_thickness_cm": t_layer, "grid_points": grid}
    fibre_width = np.empty(n_fibres)
    for name, d, width in (("circ", DIRECTION_CIRC, width_circ), ("radial", DIRECTION_RADIAL, width_radial)):
        sel = direction == d
        at = slot[fibre_ends[sel]]                                           # (f_d, 2) grid slots
        w = width.ravel()
        fibre_width[sel] = w[at].mean(axis=1)
        count = np.bincount(at.ravel(), minlength=grid.size).astype(float)

        def per_point(values, divide=True):
            """NaN where no fibre of the direction meets the point (0 is a slack fibre's stress)."""
            total = np.bincount(at.ravel(), np.repeat(values[sel], 2), grid.size)
            mean = np.where(count > 0, total / np.maximum(count, 1.0), np.nan)
            return (mean / (w * t_layer) if divide else mean).reshape(grid.shape)

        result[f"stretch_{name}"] = per_point(fibre_stretch, divide=False)
        result[f"stress_{name}_dyn_cm2"] = per_point(tau)
        result[f"modulus_{name}_dyn_cm2"] = per_point(slope)
        for quantity, key in (("stretch", f"stretch_{name}"), ("stress", f"stress_{name}_dyn_cm2"),
                              ("modulus", f"modulus_{name}_dyn_cm2")):
            result[f"{quantity}_{name}_mean"] = StressEstimate.mean(np.nan_to_num(result[key]))

    piece_tau, piece_slope = tau_and_slope(link_length[pieces] / rest[pieces] - 1.0,
                                           model.link_kappa_dyn[pieces], model.link_eta[pieces])
    result["link_stretch"] = link_length / rest
    for key, values in (("link_stress_dyn_cm2", piece_tau), ("link_modulus_dyn_cm2", piece_slope)):
        result[key] = np.full(model.n_links, np.nan)
        result[key][pieces] = values / (fibre_width[fibre] * t_layer)
    return result


def mechanics_means(mechanics: dict) -> dict:
    """The six means of leaflet_mechanics, as summary.json carries them."""
    return {key: mechanics[key] for key in MECHANICS_MEAN_KEYS}


# --- comparison with the paper -----------------------------------------------------------------------

def comparison_table(summary: dict) -> str:
    """zfwarp's value, the paper's and the relative difference, one line per key of PAPER_VALUES."""
    lines = [f"{'quantity':<22} {'zfwarp':>12} {'paper':>12} {'difference':>11}"]
    for key, paper in PAPER_VALUES.items():
        value = summary.get(key)
        if value is None:
            lines.append(f"{key:<22} {'-':>12} {paper:>12.4g} {'':>11}")
        else:
            lines.append(f"{key:<22} {value:>12.4g} {paper:>12.4g} {value / paper - 1.0:>+10.1%}")
    return "\n".join(lines)
