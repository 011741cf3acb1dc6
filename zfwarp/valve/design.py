"""The loaded (closed) valve: the design equilibrium, with the decreasing-tension law."""

from __future__ import annotations

import numpy as np

from zfwarp.valve.config import ValveConfig
from zfwarp.valve.equilibrium import DesignTension, Network, solve_with_continuation
from zfwarp.valve.mesh import LeafletMesh, initial_guess


def design_links(cfg: ValveConfig, mesh: LeafletMesh):
    """All grid links with their direction (0 circ., 1 radial) and design law du T(L)."""
    circ, radial = mesh.circ_links(), mesh.radial_links()
    k_circ = mesh.jk[circ[:, 0], 1]
    a = cfg.a_annulus + (cfg.a_free_edge - cfg.a_annulus) * k_circ / (mesh.k_max - 1)
    links = np.concatenate([circ, radial])
    direction = np.concatenate([np.zeros(len(circ), int), np.ones(len(radial), int)])
    peak = cfg.du * np.where(direction == 0, cfg.alpha_dyn, cfg.beta_dyn)
    width = cfg.du * np.concatenate([a, np.full(len(radial), cfg.b)])
    return links, direction, DesignTension(peak, width)


def active(links: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """Links that touch a free point; a link between two fixed points never acts."""
    return ~(fixed[links[:, 0]] & fixed[links[:, 1]])


def loaded_network(cfg: ValveConfig, mesh: LeafletMesh) -> Network:
    links, _, law = design_links(cfg, mesh)
    fixed = mesh.fixed
    use = active(links, fixed)
    law = DesignTension(law.peak[use], law.width[use])
    return Network(mesh.n_points, ~fixed, links[use], law, mesh.pressure_stencil(~fixed))


def solve_loaded(cfg: ValveConfig, mesh: LeafletMesh):
    """The closed valve under p; the pressure acts toward the ventricle (-z), hence the sign."""
    net = loaded_network(cfg, mesh)
    x0 = initial_guess(cfg, mesh).reshape(-1, 3)
    return solve_with_continuation(net, x0, 0.0, -cfg.pressure_dyn_cm2, tol=cfg.loaded_tolerance_dyn,
                                   max_iter=cfg.max_newton_iterations, max_cuts=cfg.max_continuation_cuts,
                                   stage="loaded solve",
                                   hint=", or check the valve geometry (radius, heights) and a, b")
