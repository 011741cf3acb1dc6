"""The verification problems (fluid and immersed boundary) at their smallest sizes, on every
device and in both precisions.

Each problem compares the solver with an exact answer (series solutions, a manufactured flow, a
closed-form damping decay) or with scipy's sparse direct solve; see zfwarp/verification.
"""

from functools import lru_cache

import pytest

from zfwarp.verification.registry import problems

PROBLEMS = [name for name in problems() if name != "cpu_gpu_agreement"]


@lru_cache(maxsize=None)
def quick_rows(name, device, precision):
    """A problem's quick rows, computed once: the tests of their quantities reuse the pass test's run."""
    return problems()[name](device, precision, quick=True)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("name", PROBLEMS)
def test_problem_passes(name, precision, device):
    rows = quick_rows(name, device, precision)
    assert rows, f"{name} produced no rows"
    for row in rows:
        assert row.passed, f"{row.name} {row.resolution}: error {row.error:.3e} > tolerance {row.tolerance:.1e} " \
                           f"or order {row.order} ({row.note})"


def test_second_order_in_space():
    rows = problems()["duct_poiseuille"]("cpu", "float64", quick=True)
    assert rows[-1].order == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_first_order_in_time(precision):
    scheme, *rows = quick_rows("fluid_time_order", "cpu", precision)
    assert scheme.error < (1e-9 if precision == "float64" else 1e-4)  # the solver is forward Euler on L_h
    errors = [row.error for row in rows]
    assert errors[0] > errors[1] > errors[2] > 0
    assert [row.order for row in rows[1:]] == pytest.approx([1.0, 1.0], abs=0.05)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_membrane_relaxes_to_the_sphere_of_its_volume(precision):
    rows = quick_rows("membrane_relaxation", "cpu", precision)
    volume, radius = rows[0::2], rows[1::2]
    assert len(volume) == len(radius) == 2
    assert all(row.error < 2e-3 for row in volume)  # the enclosed volume kept to 0.2%
    assert all(row.error < 1e-3 for row in radius)  # the relaxed mean radius within 0.1% of (V0 / V_sphere)^(1/3) R
    aspect = [float(row.note.split("aspect ratio ")[1].split(",")[0]) for row in radius]
    assert abs(aspect[-1] - 1.0) < 5e-3 and abs(aspect[-1] - 1.0) < abs(aspect[0] - 1.0)
