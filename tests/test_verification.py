"""The verification problems (fluid and immersed boundary) at their smallest sizes, on every
device and in both precisions.

Each problem compares the solver with an exact answer (series solutions, a manufactured flow, a
closed-form damping decay) or with scipy's sparse direct solve; see zfwarp/verification.
"""

import pytest

from zfwarp.verification import problems

PROBLEMS = [name for name in problems() if name != "cpu_gpu_agreement"]


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("name", PROBLEMS)
def test_problem_passes(name, precision, device):
    rows = problems()[name](device, precision, quick=True)
    assert rows, f"{name} produced no rows"
    for row in rows:
        assert row.passed, f"{row.name} {row.resolution}: error {row.error:.3e} > tolerance {row.tolerance:.1e} " \
                           f"or order {row.order} ({row.note})"


def test_second_order_in_space():
    rows = problems()["duct_poiseuille"]("cpu", "float64", quick=True)
    assert rows[-1].order == pytest.approx(2.0, abs=0.1)
