"""The constitutive law derived from the loaded solution, and its stress estimator.

Every link of the loaded valve carries the design tension du T(L). Prescribing the design stretch
lambda* fixes its rest length R = L / lambda* and, through tau = kappa (exp(eta (L/R - 1)) - 1),
its stiffness kappa = du T(L) / (exp(eta eps*) - 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zfwarp.valve.config import ValveConfig
from zfwarp.valve.mesh import LeafletMesh


@dataclass(frozen=True)
class LeafletLaw:
    """Per grid link (circumferential links first, then radial, as LeafletMesh lists them).

    Links between two fixed points carry no law: kappa = 0 and rest length 0 there.
    """

    links: np.ndarray       # (m, 2)
    direction: np.ndarray   # (m,) 0 circ., 1 radial
    rest: np.ndarray        # (m,) cm
    kappa: np.ndarray       # (m,) dyn
    eta: np.ndarray         # (m,)

    @property
    def has_law(self) -> np.ndarray:
        return self.kappa > 0.0


def derive_law(cfg: ValveConfig, links, direction, design_law, x_loaded, acting) -> LeafletLaw:
    length = np.linalg.norm(x_loaded[links[:, 1]] - x_loaded[links[:, 0]], axis=1)
    tension, _ = design_law(length)
    stretch = np.where(direction == 0, cfg.stretch_circ, cfg.stretch_radial)
    eta = np.where(direction == 0, cfg.eta_circ, cfg.eta_radial)
    kappa = np.where(acting, tension / np.expm1(eta * (stretch - 1.0)), 0.0)
    rest = np.where(acting, length / stretch, 0.0)
    return LeafletLaw(links, direction, rest, kappa, eta)


def free_edge_length(mesh: LeafletMesh, law: LeafletLaw, leaflet: int = 0) -> float:
    """Sum of the rest lengths along the free-edge row of one leaflet (reference configuration)."""
    n_circ = mesh.n_points
    j = leaflet * mesh.n_each + np.arange(mesh.n_each)
    return float(law.rest[:n_circ].reshape(mesh.n, mesh.k_max)[j, mesh.k_max - 1].sum())


def leaflet_height(mesh: LeafletMesh, law: LeafletLaw, leaflet: int = 0) -> float:
    """Sum of the rest lengths along the leaflet's central radial column (geometric height)."""
    radial = law.rest[mesh.n_points:].reshape(mesh.n, mesh.k_max - 1)
    return float(radial[leaflet * mesh.n_each + mesh.n_each // 2].sum())


@dataclass(frozen=True)
class StressEstimate:
    """Per point (N, K) and direction: stress and tangent modulus (dyn/cm^2), zero where undefined."""

    stress_circ: np.ndarray
    stress_radial: np.ndarray
    modulus_circ: np.ndarray
    modulus_radial: np.ndarray

    @staticmethod
    def mean(values: np.ndarray) -> float:
        """The authors' leaflet mean: over the points where the value is nonzero."""
        nonzero = values[values != 0.0]
        return float(nonzero.mean()) if nonzero.size else 0.0


def estimate_stress(mesh: LeafletMesh, law: LeafletLaw, x: np.ndarray, thickness_cm: float) -> StressEstimate:
    """The authors' estimator (``estimate_tangent_modulus_aortic_with_reference``).

    At each point and direction: the mean over the links of that direction at the point (to j-1 and
    j+1, or to k-1 and k+1) of tau / (w t) and (d tau / d eps) / (w t), where w is half the sum of the
    distances to the point's neighbours in the cross direction. Links without a law (both ends
    fixed) are skipped.
    """
    n, kk = mesh.n, mesh.k_max
    grid = x.reshape(n, kk, 3)
    length = np.linalg.norm(x[law.links[:, 1]] - x[law.links[:, 0]], axis=1)
    strain = np.where(law.has_law, length / np.where(law.has_law, law.rest, 1.0) - 1.0, 0.0)
    grow = np.exp(law.eta * np.maximum(strain, 0.0))
    tau = np.where(strain > 0, law.kappa * (grow - 1.0), 0.0)
    dtau = np.where(strain > 0, law.kappa * law.eta * grow, 0.0)
    n_circ = n * kk
    circ = [v[:n_circ].reshape(n, kk) for v in (tau, dtau, law.has_law)]
    radial = [np.pad(v[n_circ:].reshape(n, kk - 1), ((0, 0), (0, 1))) for v in (tau, dtau, law.has_law)]

    # cross-direction widths: circumferential links span the radial neighbours and vice versa
    dk = np.linalg.norm(np.diff(grid, axis=1), axis=2)                         # (n, kk-1)
    width_circ = 0.5 * (np.pad(dk, ((0, 0), (1, 0))) + np.pad(dk, ((0, 0), (0, 1))))
    dj = np.linalg.norm(np.roll(grid, -1, axis=0) - grid, axis=2)              # (n, kk) to j+1
    width_radial = 0.5 * (dj + np.roll(dj, 1, axis=0))

    def per_point(values, mask, width, shift):
        """Mean over the two links at each point: link (p) and the one ending at p (shifted)."""
        total = values + shift(values)
        count = mask.astype(float) + shift(mask.astype(float))
        return np.where(count > 0, total / np.maximum(count, 1.0), 0.0) / (width * thickness_cm)

    prev_j = lambda a: np.roll(a, 1, axis=0)
    prev_k = lambda a: np.pad(a[:, :-1], ((0, 0), (1, 0)))
    return StressEstimate(
        stress_circ=per_point(circ[0], circ[2], width_circ, prev_j),
        stress_radial=per_point(radial[0], radial[2], width_radial, prev_k),
        modulus_circ=per_point(circ[1], circ[2], width_circ, prev_j),
        modulus_radial=per_point(radial[1], radial[2], width_radial, prev_k),
    )
