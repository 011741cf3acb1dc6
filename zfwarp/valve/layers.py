"""From the single-layer open valve to the FSI leaflets: layers, cross-layer springs,
anchoring targets and the splitting of long links."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zfwarp.structure.leaflets import DIRECTION_CROSS_LAYER
from zfwarp.structure.model import LAW_EXPONENTIAL, LAW_LINEAR
from zfwarp.valve.config import ValveConfig
from zfwarp.valve.constitutive import LeafletLaw
from zfwarp.valve.mesh import LeafletMesh


@dataclass
class Parts:
    """Points, links and targets of one part of the structure, before they are joined."""

    points: np.ndarray
    layer: np.ndarray
    jk: np.ndarray
    fixed: np.ndarray
    link_ends: np.ndarray
    link_law: np.ndarray
    link_rest: np.ndarray
    link_kappa: np.ndarray
    link_eta: np.ndarray
    link_direction: np.ndarray
    target_point: np.ndarray
    target_stiffness: np.ndarray


def cusp_offsets(cfg: ValveConfig, mesh: LeafletMesh, x_open: np.ndarray) -> np.ndarray:
    """(N, 3) unit horizontal vector per column, perpendicular to its cusp's commissure chord, inward.

    Cusp c owns columns c N_each + 1 .. (c + 1) N_each, so each commissure column moves with the cusp
    before it (the authors' convention).
    """
    grid = x_open.reshape(mesh.n, mesh.k_max, 3)
    ne = mesh.n_each
    cusp = ((np.arange(mesh.n) - 1) % mesh.n) // ne
    below = grid[(cusp * ne) % mesh.n, 0]
    above = grid[((cusp + 1) * ne) % mesh.n, 0]
    chord = above - below
    chord[:, 2] = 0.0
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    return np.stack([-chord[:, 1], chord[:, 0], np.zeros(mesh.n)], axis=1)


def leaflet_layers(cfg: ValveConfig, mesh: LeafletMesh, law: LeafletLaw, x_open: np.ndarray) -> Parts:
    nl, npts = cfg.n_layers, mesh.n_points
    spacing = cfg.thickness_um * 1e-4 / (nl - 1) if nl > 1 else 0.0
    normal = np.repeat(cusp_offsets(cfg, mesh, x_open), mesh.k_max, axis=0)
    layer = np.repeat(np.arange(nl), npts)
    points = np.concatenate([x_open + c * spacing * normal for c in range(nl)])
    jk = np.tile(mesh.jk, (nl, 1))
    fixed = np.tile(mesh.fixed, nl)

    keep = law.has_law
    base = law.links[keep]
    m = len(base)
    ends = np.concatenate([base + c * npts for c in range(nl)])
    # A cusp moves rigidly, so its links keep their length; a link across a commissure joins two
    # cusps moved in opposite directions and is stretched by up to twice the shift (at N = 192 to
    # strain 1.3, exp(57 x 1.3) = 1e32 times the design tension). Such a link gets the rest length
    # that gives it layer 1's strain: every layer starts in layer 1's state.
    length = lambda e: np.linalg.norm(points[e[:, 1]] - points[e[:, 0]], axis=1)  # noqa: E731
    rest = np.concatenate([law.rest[keep] * length(base + c * npts) / length(base) for c in range(nl)])
    kappa = np.tile(law.kappa[keep] / nl, nl)
    eta = np.tile(law.eta[keep], nl)
    direction = np.tile(law.direction[keep], nl)
    laws = np.full(m * nl, LAW_EXPONENTIAL)

    # cross-layer springs between the same (j, k) of adjacent layers, at rest when built
    stiffness_cross = cfg.cross_layer_stiffness_dyn_cm * cfg.stiffness_scale / nl
    cross = np.stack([np.arange(npts * (nl - 1)), np.arange(npts * (nl - 1)) + npts], axis=1)
    ends = np.concatenate([ends, cross])
    rest = np.concatenate([rest, np.full(len(cross), spacing)])
    kappa = np.concatenate([kappa, np.full(len(cross), stiffness_cross * spacing)])
    eta = np.concatenate([eta, np.zeros(len(cross))])
    direction = np.concatenate([direction, np.full(len(cross), DIRECTION_CROSS_LAYER)])
    laws = np.concatenate([laws, np.full(len(cross), LAW_LINEAR)])

    # targets: the fixed points of every layer; in the moved layers also the columns beside each
    # commissure, whose links to the commissure column are distorted by the cusps' opposite shifts
    j = jk[:, 0] % mesh.n_each
    beside = (layer > 0) & ((j == 1) | (j == mesh.n_each - 1))
    target = np.flatnonzero(fixed | beside)
    stiffness = np.full(len(target), cfg.target_stiffness_dyn_cm * cfg.stiffness_scale / nl)
    return Parts(points, layer, jk, fixed, ends, laws, rest, kappa, eta, direction, target, stiffness)


def split_long_links(parts: Parts, ds: float) -> Parts:
    """Split a link of length L into n = floor(L / ds) collinear pieces where n >= 2.

    Each piece keeps the link's strain (rest length R / n) and its kappa: for the exponential law
    the tension depends on the strain only, and linear links carry k_rel, so k = k_rel / R_i.
    """
    x = parts.points
    length = np.linalg.norm(x[parts.link_ends[:, 1]] - x[parts.link_ends[:, 0]], axis=1)
    pieces = np.floor(length / ds).astype(int)
    long = np.flatnonzero(pieces >= 2)
    if long.size == 0:
        return parts
    n = pieces[long]
    owner = np.repeat(long, n - 1)                                  # one row per new point
    step = np.concatenate([np.arange(1, k) for k in n]) / np.repeat(n, n - 1)
    a, b = parts.link_ends[owner, 0], parts.link_ends[owner, 1]
    new_points = x[a] + step[:, None] * (x[b] - x[a])
    new_ids = len(x) + np.arange(len(owner))
    # chain of each split link: a, new..., b
    first = np.concatenate([[0], np.cumsum(n - 1)[:-1]])
    chains = [np.concatenate([[parts.link_ends[i, 0]], new_ids[f:f + k - 1], [parts.link_ends[i, 1]]])
              for i, f, k in zip(long, first, n)]
    piece_ends = np.concatenate([np.stack([c[:-1], c[1:]], axis=1) for c in chains])
    source = np.repeat(long, n)
    keep = np.ones(len(parts.link_ends), bool)
    keep[long] = False

    def joined(old, new):
        return np.concatenate([old[keep], new])

    layer_of_new = np.where(parts.layer[a] == parts.layer[b], parts.layer[a], -1)
    return Parts(
        points=np.concatenate([x, new_points]),
        layer=np.concatenate([parts.layer, layer_of_new]),
        jk=np.concatenate([parts.jk, np.full((len(owner), 2), -1)]),
        fixed=np.concatenate([parts.fixed, np.zeros(len(owner), bool)]),
        link_ends=joined(parts.link_ends, piece_ends),
        link_law=joined(parts.link_law, parts.link_law[source]),
        link_rest=joined(parts.link_rest, parts.link_rest[source] / np.repeat(n, n)),
        link_kappa=joined(parts.link_kappa, parts.link_kappa[source]),
        link_eta=joined(parts.link_eta, parts.link_eta[source]),
        link_direction=joined(parts.link_direction, parts.link_direction[source]),
        target_point=parts.target_point,
        target_stiffness=parts.target_stiffness,
    )
