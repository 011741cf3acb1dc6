"""The verification problems by name, in the order ``zfwarp verify`` runs them."""

from __future__ import annotations

from zfwarp.verification import fluid_problems, ib_problems


def problems():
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
