"""The verification problems by name, in the order ``zfwarp verify`` runs them, and each check's
tolerance beside the error it gave when the tolerance was set.

Every tolerance is within about 3 times the error measured then (CPU, a 2-core x86, warp-lang
1.19.0, quick and full sizes, float64 and float32), so that a regression fails rather than passes:
- an error of the discretization (the same in float64, float32 and on CUDA to 3 digits): 1.15 times
  the larger of the two precisions', rounded up to two digits (1.15 to 1.25 times); the membrane's
  radius against its equilibrium, a residual of 1e-5 and less, 1.5 times;
- an error of rounding or of a solver's stopping tolerance (it moves between devices and
  precisions): 3 times the error, the larger of the CPU's and CUDA's where CUDA was measured;
- a fitted order (``Order``): its expected value and the band about it; ``measured`` is the
  fitted order when the band was set;
- the stability limit, which has no exact value: its bisection's result against the recorded one
  (``ib_problems.RECORDED_STABLE_DT_S``), to one step of the bisection.
"""

from __future__ import annotations

from dataclasses import dataclass

from zfwarp.verification.rows import Row


@dataclass(frozen=True)
class Bound:
    measured: float
    tolerance: float


@dataclass(frozen=True)
class Order:
    expected: float
    within: float
    measured: float


def problems():
    from zfwarp.verification import fluid_problems, ib_problems

    return {
        "poisson": fluid_problems.poisson,
        "divergence": fluid_problems.divergence,
        "duct_poiseuille": fluid_problems.duct_poiseuille,
        "duct_startup": fluid_problems.duct_startup,
        "fluid_time_order": fluid_problems.fluid_time_order,
        "manufactured_flow": fluid_problems.manufactured_flow,
        "damping": fluid_problems.damping,
        "cpu_gpu_agreement": fluid_problems.cpu_gpu_agreement,
        "delta_moments": ib_problems.delta_moments,
        "ib_adjoint": ib_problems.ib_adjoint,
        "ib_interp_order": ib_problems.ib_interp_order,
        "membrane_laplace": ib_problems.membrane_laplace,
        "membrane_relaxation": ib_problems.membrane_relaxation,
        "ib_tube_poiseuille": ib_problems.ib_tube_poiseuille,
        "stability_limit": ib_problems.stability_limit,
    }


def bound(problem: str, check: str, precision: str) -> Bound | Order:
    """The tolerance of one check (``Bound``) or the band of one fitted order (``Order``)."""
    entry = BOUNDS[problem][check]
    if isinstance(entry, Order):
        return entry
    if len(entry) == 2:  # the same in both precisions
        return Bound(*entry)
    return Bound(*entry[:2]) if precision == "float64" else Bound(*entry[2:])


def bounds_of(problem: str, precision: str):
    """``check -> bound`` for one problem in one precision (what ``rows.convergence`` asks)."""
    return lambda check: bound(problem, check, precision)


def judged(problem: str, device: str, precision: str, check: str, error: float, note: str) -> Row:
    """The row of one check (no order), judged against its tolerance."""
    b = bound(problem, check, precision)
    error = float(error)
    return Row(problem, device, precision, check, error, b.tolerance, None, error <= b.tolerance, note, b.measured)


# problem -> check -> (measured, tolerance) for both precisions, (measured float64, tolerance float64,
# measured float32, tolerance float32), or an Order. A check is a row's resolution as the problem labels it.
BOUNDS: dict[str, dict[str, tuple | Order]] = {
    "poisson": {  # CG's stopping tolerance: 3x
        "10x12x14 disc inlet, jacobi": (1.209e-12, 3.7e-12, 2.060e-06, 6.2e-06),
        "10x12x14 closed box, jacobi": (2.502e-12, 7.6e-12, 1.492e-06, 4.5e-06),
        "10x12x14 disc inlet, multigrid": (3.476e-13, 1.1e-12, 3.271e-07, 9.9e-07),
        "10x12x14 closed box, multigrid": (4.137e-13, 1.3e-12, 3.057e-07, 9.2e-07),
    },
    "divergence": {  # 3x; float32: CUDA's 2.61e-5
        "12x12x16": (8.688e-12, 2.7e-11, 2.611e-05, 7.9e-05),
    },
    "duct_poiseuille": {  # the discretization: 1.15x
        "8x8x8": (3.470e-02, 4.0e-02),
        "12x12x8": (1.573e-02, 1.9e-02),
        "16x16x8": (8.915e-03, 1.1e-02),
        "24x24x8": (3.984e-03, 4.6e-03),
        "32x32x8": (2.244e-03, 2.6e-03),
        "fit 8,12,16": Order(2.0, 0.1, 1.960),
        "fit 8,12,16,24,32": Order(2.0, 0.1, 1.976),
    },
    "duct_startup": {  # 1.15x
        "8x8x8 t = 0.05 W^2/nu": (6.613e-02, 7.7e-02),
        "12x12x8 t = 0.05 W^2/nu": (3.009e-02, 3.5e-02),
        "16x16x8 t = 0.05 W^2/nu": (1.708e-02, 2.0e-02),
        "24x24x8 t = 0.05 W^2/nu": (7.643e-03, 8.8e-03),
        "32x32x8 t = 0.05 W^2/nu": (4.311e-03, 5.0e-03),
        "8x8x8 t = 0.1 W^2/nu": (6.009e-02, 7.0e-02),
        "12x12x8 t = 0.1 W^2/nu": (2.715e-02, 3.2e-02),
        "16x16x8 t = 0.1 W^2/nu": (1.537e-02, 1.8e-02),
        "24x24x8 t = 0.1 W^2/nu": (6.867e-03, 7.9e-03),
        "32x32x8 t = 0.1 W^2/nu": (3.870e-03, 4.5e-03),
        "fit 8,12,16 t = 0.05 W^2/nu": Order(2.0, 0.1, 1.952),
        "fit 8,12,16 t = 0.1 W^2/nu": Order(2.0, 0.1, 1.966),
        "fit 8,12,16,24,32 t = 0.05 W^2/nu": Order(2.0, 0.1, 1.971),
        "fit 8,12,16,24,32 t = 0.1 W^2/nu": Order(2.0, 0.1, 1.979),
    },
    "fluid_time_order": {  # the recurrence: rounding, 3x; the time error: 1.15x
        "8x8x8 scheme": (1.044e-13, 3.2e-13, 2.136e-07, 6.5e-07),
        "16x16x8 scheme": (8.303e-14, 2.5e-13, 1.777e-07, 5.4e-07),
        "8x8x8 dt/1": (1.471e-02, 1.7e-02),
        "8x8x8 dt/2": (7.251e-03, 8.4e-03),
        "8x8x8 dt/4": (3.599e-03, 4.2e-03),
        "16x16x8 dt/1": (3.764e-03, 4.4e-03),
        "16x16x8 dt/2": (1.875e-03, 2.2e-03),
        "16x16x8 dt/4": (9.357e-04, 1.1e-03),
        "fit 1,2,4 8x8x8": Order(1.0, 0.05, 1.016),
        "fit 1,2,4 16x16x8": Order(1.0, 0.05, 1.004),
    },
    "manufactured_flow": {  # 1.15x
        "8^3": (5.269e-02, 6.1e-02),
        "12^3": (2.332e-02, 2.7e-02),
        "16^3": (1.310e-02, 1.6e-02),
        "24^3": (5.821e-03, 6.7e-03),
        "32^3": (3.274e-03, 3.8e-03),
        "fit 8,12,16": Order(2.0, 0.1, 2.008),
        "fit 8,12,16,24,32": Order(2.0, 0.1, 2.004),
    },
    "damping": {  # rounding: 3x
        "8x8x8": (2.328e-16, 7.0e-16, 3.521e-08, 1.1e-07),
    },
    "delta_moments": {  # float64 whatever the arrays' precision: 3x
        "IB_4": (3.920e-16, 1.2e-15),
        "IB_5": (6.939e-16, 2.1e-15),
        "BSPLINE_3": (3.331e-16, 1.0e-15),
    },
    "ib_adjoint": {  # rounding: 3x the largest of the three kernels in float64 (IB_5 and BSPLINE_3 gave 0)
        "IB_4": (2.176e-16, 6.6e-16, 6.951e-08, 2.1e-07),
        "IB_5": (2.176e-16, 6.6e-16, 6.687e-08, 2.1e-07),
        "BSPLINE_3": (2.176e-16, 6.6e-16, 1.731e-07, 5.2e-07),
    },
    "ib_interp_order": {  # 1.15x
        "IB_4 16^3": (1.055e-01, 1.3e-01),
        "IB_4 32^3": (2.753e-02, 3.2e-02),
        "IB_4 64^3": (6.925e-03, 8.0e-03),
        "IB_4 128^3": (1.732e-03, 2.0e-03),
        "IB_5 16^3": (9.842e-02, 1.2e-01),
        "IB_5 32^3": (2.564e-02, 3.0e-02),
        "IB_5 64^3": (6.475e-03, 7.5e-03),
        "IB_5 128^3": (1.623e-03, 1.9e-03),
        "BSPLINE_3 16^3": (6.750e-02, 7.8e-02),
        "BSPLINE_3 32^3": (1.735e-02, 2.0e-02),
        "BSPLINE_3 64^3": (4.366e-03, 5.1e-03),
        "BSPLINE_3 128^3": (1.093e-03, 1.3e-03),
        "fit 16,32,64 IB_4": Order(2.0, 0.1, 1.964),
        "fit 16,32,64,128 IB_4": Order(2.0, 0.1, 1.978),
        "fit 16,32,64 IB_5": Order(2.0, 0.1, 1.963),
        "fit 16,32,64,128 IB_5": Order(2.0, 0.1, 1.975),
        "fit 16,32,64 BSPLINE_3": Order(2.0, 0.1, 1.975),
        "fit 16,32,64,128 BSPLINE_3": Order(2.0, 0.1, 1.983),
    },
    "membrane_laplace": {  # 1.15x (float64 and float32 agree to 0.2%)
        "16^3, 2562 points pressure jump": (1.263e-03, 1.5e-03),
        "16^3, 2562 points volume drift": (1.140e-04, 1.4e-04),
        "24^3, 10242 points pressure jump": (3.628e-04, 4.2e-04),
        "24^3, 10242 points volume drift": (3.609e-05, 4.2e-05),
        "32^3, 10242 points pressure jump": (1.606e-04, 1.9e-04),
        "32^3, 10242 points volume drift": (1.686e-05, 2.0e-05),
        "48^3, 40962 points pressure jump": (2.481e-04, 2.9e-04),
        "48^3, 40962 points volume drift": (4.686e-06, 5.4e-06),
    },
    "membrane_relaxation": {  # volume and shape 1.15x; the radius, a residual of 1e-5 and less, 1.5x
        "12^3, 2562 points volume": (3.949e-04, 4.6e-04),
        "12^3, 2562 points radius": (2.104e-05, 3.2e-05),
        "12^3, 2562 points shape": (2.269e-02, 2.7e-02),
        "16^3, 2562 points volume": (5.076e-04, 5.9e-04),
        "16^3, 2562 points radius": (3.056e-06, 4.6e-06),
        "16^3, 2562 points shape": (8.495e-03, 9.8e-03),
        "20^3, 2562 points volume": (4.745e-04, 5.5e-04),
        "20^3, 2562 points radius": (7.903e-06, 1.2e-05),
        "20^3, 2562 points shape": (2.841e-03, 3.3e-03),
        "24^3, 10242 points volume": (4.233e-04, 4.9e-04),
        "24^3, 10242 points radius": (2.161e-06, 3.3e-06),
        "24^3, 10242 points shape": (1.237e-03, 1.5e-03),
        "32^3, 10242 points volume": (3.144e-04, 3.7e-04),
        "32^3, 10242 points radius": (1.015e-05, 1.6e-05),
        "32^3, 10242 points shape": (3.934e-04, 4.6e-04),
    },
    "ib_tube_poiseuille": {  # 1.15x; the order of R - R_eff: 1 +- 0.2 (R_eff = R - 0.60 h to R - 0.63 h)
        "R = 5 h": (1.260e-01, 1.5e-01),
        "R = 6 h": (1.048e-01, 1.3e-01),
        "R = 7 h": (8.781e-02, 1.1e-01),
        "R = 8 h": (7.480e-02, 8.7e-02),
        "R = 10 h": (6.111e-02, 7.1e-02),
        "R = 12 h": (5.193e-02, 6.0e-02),
        "fit 5,6,7": Order(1.0, 0.2, 1.074),
        "fit 5,6,8,10,12": Order(1.0, 0.2, 1.026),
    },
    "stability_limit": {  # the stable dt against the recorded: one step of the bisection
        "12^3, 5 halvings": (0.0, 0.16),
        "16^3, 5 halvings": (0.0, 0.16),
        "16^3, 7 halvings": (0.0, 0.04),
        "24^3, 7 halvings": (0.0, 0.04),
        "16^3, 7 halvings, euler": (0.0, 0.04),
        "12,16 exponent": Order(1.5, 0.5, 1.500),
        "16,24 exponent": Order(1.5, 0.25, 1.556),
    },
    "cpu_gpu_agreement": {  # float64 rounding through a CG of rtol 1e-12: 3x (an H100 against the CPU)
        "16x16x8": (9.262e-14, 2.8e-13),
    },
}
