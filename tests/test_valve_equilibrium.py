"""The equilibrium solver: analytic Jacobian against finite differences, an exact discrete
solution, and Newton's quadratic convergence."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from zfwarp.valve.config import ValveConfig
from zfwarp.valve.design import loaded_network, solve_loaded
from zfwarp.valve.equilibrium import DesignTension, ExponentialLaw, Network, newton
from zfwarp.valve.mesh import LeafletMesh, initial_guess


def finite_difference_jacobian(net, x, p, h):
    free = np.flatnonzero(net.free)
    columns = []
    for c in range(3 * len(free)):
        plus, minus = x.copy(), x.copy()
        plus[free[c // 3], c % 3] += h
        minus[free[c // 3], c % 3] -= h
        columns.append((net.residual(plus, p) - net.residual(minus, p)).ravel() / (2 * h))
    return np.stack(columns, axis=1)


@pytest.fixture(scope="module")
def small():
    cfg = ValveConfig(n_circumferential=24)
    mesh = LeafletMesh.from_config(cfg)
    rng = np.random.default_rng(1)
    x = initial_guess(cfg, mesh).reshape(-1, 3)
    x = x + 2e-4 * rng.standard_normal(x.shape) * ~mesh.fixed[:, None]
    return cfg, mesh, x


def test_design_jacobian_matches_finite_differences(small):
    cfg, mesh, x = small
    net = loaded_network(cfg, mesh)
    p = -cfg.pressure_dyn_cm2
    exact = net.jacobian(x, p).toarray()
    approx = finite_difference_jacobian(net, x, p, 1e-8)
    assert np.abs(exact - approx).max() < 1e-6 * np.abs(exact).max()


def test_exponential_jacobian_matches_finite_differences(small):
    cfg, mesh, x = small
    base = loaded_network(cfg, mesh)
    length = np.linalg.norm(x[base.links[:, 1]] - x[base.links[:, 0]], axis=1)
    rng = np.random.default_rng(2)
    rest = length / rng.uniform(0.9, 1.2, len(length))     # some links slack, some taut
    law = ExponentialLaw(rng.uniform(1e-3, 1e-2, len(length)), rest, np.full(len(length), 22.4))
    net = Network(mesh.n_points, base.free, base.links, law, base.stencil)
    p = -0.1 * cfg.pressure_dyn_cm2
    exact = net.jacobian(x, p).toarray()
    approx = finite_difference_jacobian(net, x, p, 1e-9)
    assert np.abs(exact - approx).max() < 1e-5 * np.abs(exact).max()


def arch(n_segments, rows, half_width, spacing, law):
    """A strip: rows of n_segments links along x, ends clamped at x = +-half_width, rows `spacing`
    apart in y, no links between the rows; starts as a shallow parabola."""
    n_pts = n_segments + 1
    j, k = np.meshgrid(np.arange(n_pts), np.arange(rows), indexing="ij")
    s = np.linspace(-1.0, 1.0, n_pts)[j]
    x = np.stack([half_width * s, spacing * k, 0.1 * half_width * (1 - s ** 2)], -1).reshape(-1, 3)
    idx = lambda jj, kk: jj * rows + kk
    free = ((j > 0) & (j < n_segments)).ravel()
    jf, kf = j.ravel()[free], k.ravel()[free]
    kp, km = np.minimum(kf + 1, rows - 1), np.maximum(kf - 1, 0)
    m = 0.25 * 2.0 ** ((kp == kf).astype(int) + (km == kf).astype(int))
    stencil = (np.flatnonzero(free), idx(jf + 1, kf), idx(jf - 1, kf), idx(jf, kp), idx(jf, km), m)
    links = np.array([[idx(a, b), idx(a + 1, b)] for a in range(n_segments) for b in range(rows)])
    return Network(len(x), free, links, law(len(links)), stencil), x


def test_pressurized_strip_is_the_exact_discrete_circular_arc():
    """Under pressure p a strip of equal links is an arc of equal segments on a circle of radius
    R = f(L) / (p h cos(delta/2)), delta the angle of one segment: the discrete equations hold
    exactly there. (As the links shorten this is Laplace's R = T/p with T = f/h.)"""
    n, rows, c, h, p, peak, width = 16, 3, 0.02, 0.001, 1000.0, 0.1, 0.0025
    law = lambda m: DesignTension(np.full(m, peak), np.full(m, width))
    net, x0 = arch(n, rows, c, h, law)
    x, history, _, ok = newton(net, x0, p, 1e-13, 50)
    assert ok

    def balance(delta):
        radius = c / math.sin(n * delta / 2)
        length = 2 * radius * math.sin(delta / 2)
        return peak * length ** 2 / (length ** 2 + width ** 2) - p * h * radius * math.cos(delta / 2)

    delta = brentq(balance, 1e-4, math.pi / n, xtol=1e-15)  # flat (pressure wins) to a half circle
    radius = c / math.sin(n * delta / 2)
    theta = -n * delta / 2 + delta * np.arange(n + 1)
    grid = x.reshape(n + 1, rows, 3)
    for row in range(rows):
        assert np.allclose(grid[:, row, 0], radius * np.sin(theta), rtol=0, atol=1e-12)
        assert np.allclose(grid[:, row, 2], radius * (np.cos(theta) - math.cos(n * delta / 2)), rtol=0, atol=1e-12)
        assert np.allclose(grid[:, row, 1], h * row, rtol=0, atol=1e-14)


def test_newton_converges_quadratically_on_the_valve():
    cfg = ValveConfig(n_circumferential=96)
    _, record = solve_loaded(cfg, LeafletMesh.from_config(cfg))
    assert record.final_residual < 1e-3
    for history in record.histories:
        tail = np.array(history[-3:])
        assert tail[-1] < 1e-9
        # quadratic: e_{n+1} <= C e_n^2 with a moderate C (linear convergence would give C ~ 1/e_n)
        ratio = tail[1:] / tail[:-1] ** 2
        assert ratio.max() < 1e4
        assert math.log(tail[-1]) / math.log(tail[-2]) > 1.6
