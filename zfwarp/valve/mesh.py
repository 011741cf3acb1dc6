"""The leaflet parameter mesh: grid, annulus, posts, fixed points, initial guess.

Points live on an (N, K) grid, j around the annulus (periodic) and k from annulus (0) to free edge
(K - 1); point (j, k) has the flat index j K + k. Circumferential link (j, k) joins (j, k) to
(j + 1 mod N, k); radial link (j, k) joins (j, k) to (j, k + 1). Positions are CGS (cm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zfwarp.valve.config import ValveConfig


@dataclass(frozen=True)
class LeafletMesh:
    n: int          # N, columns around the annulus
    k_max: int      # K, rows from annulus to free edge
    n_leaflets: int

    @classmethod
    def from_config(cls, cfg: ValveConfig) -> "LeafletMesh":
        return cls(cfg.n_circumferential, cfg.k_max, cfg.n_leaflets)

    @property
    def n_each(self) -> int:
        return self.n // self.n_leaflets

    @property
    def n_points(self) -> int:
        return self.n * self.k_max

    def index(self, j, k):
        return np.asarray(j) % self.n * self.k_max + np.asarray(k)

    @property
    def jk(self) -> np.ndarray:
        """(n_points, 2) parameter indices of every point."""
        j, k = np.meshgrid(np.arange(self.n), np.arange(self.k_max), indexing="ij")
        return np.stack([j.ravel(), k.ravel()], axis=1)

    @property
    def commissure_columns(self) -> np.ndarray:
        return np.arange(self.n_leaflets) * self.n_each

    @property
    def fixed(self) -> np.ndarray:
        """Dirichlet points of the construction: the annulus row and the commissure columns."""
        j, k = self.jk.T
        return (k == 0) | (j % self.n_each == 0)

    def circ_links(self) -> np.ndarray:
        j, k = self.jk.T
        return np.stack([self.index(j, k), self.index(j + 1, k)], axis=1)

    def radial_links(self) -> np.ndarray:
        j, k = self.jk.T
        keep = k < self.k_max - 1
        return np.stack([self.index(j[keep], k[keep]), self.index(j[keep], k[keep] + 1)], axis=1)

    def pressure_stencil(self, free: np.ndarray):
        """For each free point: (point, j+1, j-1, k+1, k-1, m) of the discrete X_u x X_v.

        A missing neighbour (past the free edge) is replaced by the point itself and m doubles.
        """
        points = np.flatnonzero(free)
        j, k = self.jk[points].T
        has_kp = k < self.k_max - 1
        kp = np.where(has_kp, k + 1, k)
        km = np.where(k > 0, k - 1, k)
        missing = (~has_kp).astype(int) + (k == 0).astype(int)
        m = 0.25 * 2.0 ** missing
        return (points, self.index(j + 1, k), self.index(j - 1, k), self.index(j, kp), self.index(j, km), m)


def annulus(cfg: ValveConfig, samples_per_column: int = 1000) -> np.ndarray:
    """The k = 0 row: z = h1 2^q |x - 1/2|^q on the circle of radius r, re-spaced to equal arc length per cusp."""
    n, ne = cfg.n_circumferential, cfg.n_each
    r, h1, q = cfg.radius_cm, cfg.h1_cm, cfg.annulus_power
    t = np.linspace(0.0, 1.0, ne * samples_per_column + 1)       # fraction along one cusp
    z = h1 * 2.0 ** q * np.abs(t - 0.5) ** q
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(z), r * 2 * np.pi / cfg.n_leaflets * np.diff(t)))])
    t_even = np.interp(np.linspace(0.0, arc[-1], ne + 1)[:-1], arc, t)
    z_even = h1 * 2.0 ** q * np.abs(t_even - 0.5) ** q
    theta = 2 * np.pi * (np.arange(cfg.n_leaflets)[:, None] + t_even[None, :]) / cfg.n_leaflets
    z_all = np.broadcast_to(z_even, theta.shape)
    return np.stack([r * np.cos(theta), r * np.sin(theta), z_all], axis=-1).reshape(n, 3)


def initial_guess(cfg: ValveConfig, mesh: LeafletMesh) -> np.ndarray:
    """(N, K, 3) start of the loaded solve: free edge two straight segments per cusp, linear in k.

    The commissure columns come out as vertical posts from the annulus (z = h1) to h1 + hc.
    """
    n, ne, kk = mesh.n, mesh.n_each, mesh.k_max
    ring = annulus(cfg)
    top = cfg.h1_cm + cfg.post_height_cm
    theta_c = 2 * np.pi * mesh.commissure_columns / n
    comm = np.stack([cfg.radius_cm * np.cos(theta_c), cfg.radius_cm * np.sin(theta_c), np.full(len(theta_c), top)], 1)
    z_centre = 2 * np.pi * cfg.radius_cm / 6 + (top - 2 * np.pi * cfg.radius_cm / 6) / 2
    centre = np.array([0.0, 0.0, z_centre])
    m = np.arange(n) % ne
    cusp = np.arange(n) // ne
    half = ne // 2
    t = np.where(m <= half, m / half, (m - half) / half)[:, None]
    start = np.where((m <= half)[:, None], comm[cusp], centre)
    end = np.where((m <= half)[:, None], centre, comm[(cusp + 1) % mesh.n_leaflets])
    edge = (1 - t) * start + t * end
    s = (np.arange(kk) / (kk - 1))[None, :, None]
    return (1 - s) * ring[:, None, :] + s * edge[:, None, :]
