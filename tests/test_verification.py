"""The verification problems (fluid and immersed boundary) at their quick sizes, on every device
and in both precisions: every check's error within its tolerance, each within about 3 times the
error measured when it was set (zfwarp/verification/registry.py), and every observed order, a
least-squares slope over at least three resolutions, within its band about the expected order.

Each problem compares the solver with an exact answer (series solutions, a manufactured flow, a
closed-form damping decay, the spring network's own equilibrium) or with scipy's sparse direct
solve; see zfwarp/verification.
"""

from functools import lru_cache

import numpy as np
import pytest

from zfwarp.verification import registry
from zfwarp.verification.registry import Bound, Order, problems
from zfwarp.verification.rows import convergence, fit_order

PROBLEMS = [name for name in problems() if name != "cpu_gpu_agreement"]
# the problems that fit an order in quick mode, and how many
FITTED = {"duct_poiseuille": 1, "duct_startup": 2, "fluid_time_order": 1, "manufactured_flow": 1,
          "ib_interp_order": 3, "ib_tube_poiseuille": 1}


@lru_cache(maxsize=None)
def quick_rows(name, device, precision):
    """A problem's quick rows, computed once: the tests of their quantities reuse the pass test's run."""
    return problems()[name](device, precision, quick=True)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("name", PROBLEMS)
def test_problem_passes(name, precision, device):
    rows = quick_rows(name, device, precision)
    assert rows, f"{name} produced no rows"
    fits = [row for row in rows if row.study is not None]
    assert len(fits) == FITTED.get(name, 0)
    for row in rows:
        assert row.error <= row.tolerance, f"{row.name} {row.resolution}: error {row.error:.3e} > tolerance " \
                                           f"{row.tolerance:.2e} (measured {row.measured:.2e}; {row.note})"
        assert row.passed
    for row in fits:
        study = row.study
        assert len(study["errors"]) >= 3 and len(set(study["inverse_h"])) == len(study["inverse_h"])
        assert abs(row.order - study["expected_order"]) <= study["order_within"], row.note
        assert all(e <= t for e, t in zip(study["errors"], study["tolerances"]))


def test_every_tolerance_is_within_3x_of_the_error_measured_when_it_was_set():
    for problem, checks in registry.BOUNDS.items():
        for check, entry in checks.items():
            if isinstance(entry, Order):
                assert abs(entry.measured - entry.expected) <= entry.within, (problem, check)
                continue
            for precision in ("float64", "float32"):
                b = registry.bound(problem, check, precision)
                assert b.measured <= b.tolerance, (problem, check, precision)
                if b.measured == 0.0:  # a regression of a bisection's result: the tolerance is its step
                    assert problem == "stability_limit" and b.tolerance <= 0.16, (problem, check)
                else:
                    assert b.tolerance <= 3.5 * b.measured, (problem, check, precision)


def test_the_least_squares_order_of_a_power_law_and_of_a_perturbed_one():
    order, residual = fit_order([1.0, 0.25, 0.0625], [1, 2, 4])
    assert order == pytest.approx(2.0, abs=1e-12) and residual < 1e-12
    # the middle error off the power law by a factor exp(d): the slope stays, the line moves up by d/3,
    # and the residuals are (-d/3, 2d/3, -d/3), RMS d sqrt(2) / 3
    d = 0.3
    order, residual = fit_order([1.0, 0.25 * np.exp(d), 0.0625], [1, 2, 4])
    assert order == pytest.approx(2.0, abs=1e-12) and residual == pytest.approx(d * np.sqrt(2.0) / 3.0, rel=1e-12)


def test_a_regression_fails_its_check_and_its_order():
    """An error twice the measured one fails its row; an order off its band fails the fit row."""
    bounds = {"8": Bound(1.0e-2, 1.2e-2), "16": Bound(2.5e-3, 3.0e-3), "32": Bound(6.25e-4, 7.5e-4),
              "fit 8,16,32": Order(2.0, 0.1, 2.0)}
    good = convergence("p", "cpu", "float64", "q", ["8", "16", "32"], [8, 16, 32], [1.0e-2, 2.5e-3, 6.25e-4],
                       [""] * 3, bounds.get)
    assert all(r.passed for r in good) and good[-1].order == pytest.approx(2.0)
    worse = convergence("p", "cpu", "float64", "q", ["8", "16", "32"], [8, 16, 32], [1.0e-2, 2.5e-3, 1.25e-3],
                        [""] * 3, bounds.get)
    assert [r.passed for r in worse] == [True, True, False, False]  # the 32 row and the order (1.5)
    assert worse[-1].order == pytest.approx(1.5, abs=1e-12)  # log2 errors 0, -2, -3 at log2 n 3, 4, 5


def test_the_network_equilibrium_balances_a_uniform_pressure():
    """The membrane's reference: at the positions network_equilibrium finds, the spring forces are
    p times the gradient of the enclosed volume, with p from the virial 3 V p = sum T L."""
    from zfwarp.structure.builders.membrane import enclosed_volume_cm3
    from zfwarp.verification.ib_problems import network_equilibrium, sphere_membrane, volume_gradient

    level = 3
    body, tri = sphere_membrane(np.zeros(3), 1.0, 1.5 * 1.1 * 4.0 / (2 ** level * 3.8), 1.0)
    x = network_equilibrium(level)
    d = x[body.link_ends[:, 1]] - x[body.link_ends[:, 0]]
    length = np.linalg.norm(d, axis=1)
    tension = body.link_kappa_dyn * (length / body.link_rest_length_cm - 1.0)
    force = np.zeros_like(x)
    np.add.at(force, body.link_ends[:, 0], (tension / length)[:, None] * d)
    np.add.at(force, body.link_ends[:, 1], -(tension / length)[:, None] * d)
    pressure = np.sum(tension * length) / (3.0 * enclosed_volume_cm3(x, tri))
    balance = force + pressure * volume_gradient(x, tri)
    assert np.abs(balance).max() < 1e-6 * np.abs(force).max()
    assert enclosed_volume_cm3(x, tri) == pytest.approx(enclosed_volume_cm3(body.points_cm, tri), rel=1e-12)
    # not the sphere: its points' distances spread by about 0.1%
    distance = np.linalg.norm(x, axis=1)
    assert 5e-4 < distance.std() / distance.mean() < 5e-3
