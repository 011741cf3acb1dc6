"""Leaflet mechanics from the structure: stretch, stress and tangent modulus along the fibres
(circumferential) and across them (radial), per point and as the layer's means."""

from __future__ import annotations

import numpy as np

from zfwarp.analysis.cycle import AnalysisError
from zfwarp.structure.leaflets import (
    DIRECTION_CIRC,
    DIRECTION_CROSS_LAYER,
    DIRECTION_RADIAL,
    leaflet_layer_grid,
    require_valve,
)
from zfwarp.valve.constitutive import StressEstimate

MECHANICS_MEAN_KEYS = ("stretch_circ_mean", "stretch_radial_mean", "stress_circ_mean", "stress_radial_mean",
                       "modulus_circ_mean", "modulus_radial_mean")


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


def _surface_share_cm2(gx: np.ndarray) -> np.ndarray:
    """(N, K) m |(X[j+1] - X[j-1]) x (X[k+1] - X[k-1])| of an (N, K, 3) grid, j periodic; past the annulus
    or the free edge the point stands in for its missing neighbour and m doubles (valve.mesh.pressure_stencil)."""
    along_j = np.roll(gx, -1, axis=0) - np.roll(gx, 1, axis=0)
    along_k = np.concatenate([gx[:, 1:], gx[:, -1:]], axis=1) - np.concatenate([gx[:, :1], gx[:, :-1]], axis=1)
    m = np.full(gx.shape[:2], 0.25)
    m[:, 0] *= 2.0
    m[:, -1] *= 2.0
    return m * np.linalg.norm(np.cross(along_j, along_k), axis=2)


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
    The means (``*_mean``, what the paper reports) are surface integrals over the layer divided by its
    area, as the authors' estimator computes them since September 2024 (the version of the paper's
    figures): sum over the free (non-fixed) grid points of value x a / sum of a, where
    a = m |(X[j+1] - X[j-1]) x (X[k+1] - X[k-1])| is the point's share of the surface in the current
    positions (the construction's pressure stencil: m = 1/4, doubled for each missing neighbour, the
    point standing in for it). Points where a value is zero (slack fibres) count with their area.
    ``*_point_mean`` are the plain means over the points where a value is nonzero, the June 2024
    estimator's and the builder's (``StressEstimate.mean``). They weight every grid point alike, and the
    points crowd near the commissures and the free edge (at N = 192, a quarter of the points on a twentieth
    of the area) and are sparse near the annulus (a tenth of the points on about a third of the area): the
    plain mean overweights the commissures' high circumferential stress and underweights the annulus's
    high radial stress (benchmarks/mechanics_gap.py).

    Per link (all model links): ``link_stretch`` L / R, and for the fibre pieces of this layer
    ``link_stress_dyn_cm2`` and ``link_modulus_dyn_cm2`` from the piece's own tension and its fibre's
    width (the mean of the widths at the fibre's ends); NaN on other links. Per point: (N, K) arrays,
    NaN where no fibre of the direction meets the point (the builder's estimator has 0 there).
    """
    require_valve(model, "the leaflet mechanics")
    x = np.asarray(positions_cm, dtype=float)
    try:
        grid = leaflet_layer_grid(model, layer)
    except ValueError as err:
        raise AnalysisError(str(err)) from None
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

    area = _surface_share_cm2(gx) * ~model.point_fixed[grid].astype(bool)
    if not area.sum() > 0.0:
        raise AnalysisError(f"layer {layer}: no free grid point with a nonzero area to average over")
    result = {"layer": layer, "n_layers": n_layers, "layer_thickness_cm": t_layer, "grid_points": grid,
              "area_cm2": area}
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
            values = np.nan_to_num(result[key])
            result[f"{quantity}_{name}_mean"] = float((values * area).sum() / area.sum())
            result[f"{quantity}_{name}_point_mean"] = StressEstimate.mean(values)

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
