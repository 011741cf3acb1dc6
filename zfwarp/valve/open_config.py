"""The open, unloaded configuration: the FSI's initial positions.

The authors' route: hold the free edge at a constructed open position, put every column on the
straight line from its annulus point toward its free-edge point at lambda_r times the cumulative
radial rest length, solve the equilibrium with the derived law while the pressure steps from a
fraction of p down to 0, then let the free edge go without a further solve.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from zfwarp.config.errors import SolverError
from zfwarp.valve.config import ValveConfig
from zfwarp.valve.constitutive import LeafletLaw
from zfwarp.valve.equilibrium import ExponentialLaw, Network, solve_with_continuation
from zfwarp.valve.mesh import LeafletMesh


def _free_edge_points(ring, columns, total, y_max):
    """x of the ring point, y = y_max sgn(sin th) sin^2 th, z so the column's length is ``total``."""
    th = np.arctan2(ring[columns, 1], ring[columns, 0])
    y = y_max * np.sign(np.sin(th)) * np.sin(th) ** 2
    z = ring[columns, 2] + np.sqrt(np.maximum(total[columns] ** 2 - (ring[columns, 1] - y) ** 2, 0.0))
    return np.stack([ring[columns, 0], y, z], axis=1)


def _polyline_length(points):
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _respace(points, rest):
    """Move the interior points along the polyline so every piece has the same strain."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    share = np.concatenate([[0.0], np.cumsum(rest)]) / rest.sum() * arc[-1]
    return np.stack([np.interp(share, arc, points[:, c]) for c in range(3)], axis=1)


def open_guess(cfg: ValveConfig, mesh: LeafletMesh, law: LeafletLaw, x_loaded: np.ndarray) -> np.ndarray:
    n, kk, ne = mesh.n, mesh.k_max, mesh.n_each
    grid = x_loaded.reshape(n, kk, 3).copy()
    ring = grid[:, 0]
    radial_rest = law.rest[mesh.n_points:].reshape(n, kk - 1)
    cumulative = cfg.stretch_radial * np.concatenate([np.zeros((n, 1)), np.cumsum(radial_rest, axis=1)], axis=1)
    circ_rest = law.rest[:mesh.n_points].reshape(n, kk)[:, kk - 1]
    for leaflet in range(mesh.n_leaflets):
        first = leaflet * ne
        columns = first + np.arange(1, ne)
        ends = grid[[first, (first + ne) % n], kk - 1]
        rest = circ_rest[first:first + ne]

        def edge(y_max):
            return np.vstack([ends[:1], _free_edge_points(ring, columns, cumulative[:, -1], y_max), ends[1:]])

        mismatch = lambda y: _polyline_length(edge(y)) - rest.sum()
        low, high = 1e-3 * cfg.radius_cm, cfg.radius_cm
        if mismatch(low) * mismatch(high) > 0:  # no open free edge has its rest length (e.g. alpha far too low)
            raise SolverError(f"open configuration, leaflet {leaflet + 1}: no free-edge bulge y_max in "
                              f"[{low:.3g}, {high:.3g}] cm gives the free edge its rest length "
                              f"{rest.sum() * 1e4:.4g} um; the loaded valve's free edge is too short or too long "
                              "(check alpha, beta and the a-range)")
        y_max = brentq(mismatch, low, high, xtol=1e-14)
        points = edge(y_max)
        for _ in range(20):
            points = _respace(points, rest)
        tip = points[1:-1]
        # each column straight from its annulus point to its tip, evenly stretched along its rest lengths
        fraction = cumulative[columns] / cumulative[columns, -1:]
        grid[columns] = ring[columns, None, :] + fraction[:, :, None] * (tip - ring[columns])[:, None, :]
    return grid.reshape(-1, 3)


def solve_open(cfg: ValveConfig, mesh: LeafletMesh, law: LeafletLaw, x_loaded: np.ndarray):
    """Returns the open configuration, free edge let go, and the solve's record."""
    x0 = open_guess(cfg, mesh, law, x_loaded)
    fixed = mesh.fixed | (mesh.jk[:, 1] == mesh.k_max - 1)
    use = law.has_law & ~(fixed[law.links[:, 0]] & fixed[law.links[:, 1]])
    net = Network(mesh.n_points, ~fixed, law.links[use],
                  ExponentialLaw(law.kappa[use], law.rest[use], law.eta[use]), mesh.pressure_stencil(~fixed))
    return solve_with_continuation(net, x0, -cfg.open_start_fraction * cfg.pressure_dyn_cm2, 0.0,
                                   tol=cfg.open_tolerance_dyn, max_iter=cfg.max_newton_iterations,
                                   max_cuts=cfg.max_continuation_cuts, stage="open solve",
                                   hint=", or a smaller open_start_fraction", damping=cfg.open_damping)
