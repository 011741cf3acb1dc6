"""Exact solutions the verification problems and a duct run's summary compare with (float64 numpy,
independent of the solver).

Rectangular duct -a < x < a, -b < y < b, driven by a uniform pressure gradient G = -dp/dz, no-slip
walls, fluid of viscosity mu and kinematic viscosity nu (series of White, Viscous Fluid Flow, 3-48).
"""

from __future__ import annotations

import numpy as np

_ODD = np.arange(1, 402, 2, dtype=np.float64)


def duct_velocity(x, y, a: float, b: float, G: float, mu: float) -> np.ndarray:
    """Steady axial velocity w(x, y) (cm/s)."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    w = np.zeros_like(x)
    for n in _ODD:
        k = n * np.pi / (2.0 * a)
        # cosh ratio written with exponentials so that large n does not overflow
        ratio = np.exp(k * (np.abs(y) - b)) * (1.0 + np.exp(-2.0 * k * np.abs(y))) / (1.0 + np.exp(-2.0 * k * b))
        w += (-1.0) ** ((n - 1) / 2) * (1.0 - ratio) * np.cos(k * x) / n ** 3
    return 16.0 * a * a * G / (mu * np.pi ** 3) * w


def duct_flow_rate(a: float, b: float, G: float, mu: float) -> float:
    """Steady volume flux (cm^3/s)."""
    series = np.sum(np.tanh(_ODD * np.pi * b / (2.0 * a)) / _ODD ** 5)
    return 4.0 * a ** 3 * b * G / (3.0 * mu) * (1.0 - 192.0 * a / (np.pi ** 5 * b) * series)


def duct_startup_flow_rate(t_s, a: float, b: float, G: float, mu: float, nu: float, terms: int = 400) -> np.ndarray:
    """Volume flux Q(t) of the duct started from rest at t = 0 (double eigen-series)."""
    t = np.atleast_1d(np.asarray(t_s, float))
    m = np.arange(1, 2 * terms, 2, dtype=np.float64)
    M, N = np.meshgrid(m, m, indexing="ij")
    lam = (M * np.pi / (2.0 * a)) ** 2 + (N * np.pi / (2.0 * b)) ** 2
    coef = 256.0 * a * b * G / (mu * np.pi ** 4 * M ** 2 * N ** 2 * lam)
    return np.array([np.sum(coef * -np.expm1(-nu * lam * tk)) for tk in t])
