"""The parts of membrane_relaxation's radius error against the sphere of the enclosed volume, with
h, dt and the point spacing varied one at a time (docs/ib.md, "Why membrane_relaxation's radius
did not converge").

    python benchmarks/membrane_relaxation_parts.py run N DT_FRACTION SPACING_H > RUN.json
    python benchmarks/membrane_relaxation_parts.py table RUN.json ...

``run``: the problem's membrane (float64, CPU, IB_4, 32 relaxation times) on an N^3 box, the time
step DT_FRACTION of the viscous limit, the points SPACING_H cells apart at most; it prints the final
radius error against R (V0 / V_sphere)^(1/3), the enclosed volume and the aspect ratio at 32
instants. ``table``: for each run, that error split into the spring network's equilibrium against
the icosphere (``network_equilibrium``), the leak, (V_end / V0)^(1/3) - 1, and the rest, the mean
radius against the equilibrium at the final volume; and the leak's rate over the run's second half.
"""

import json
import sys

import numpy as np

from zfwarp.coupling.transfer import IBCoupling
from zfwarp.structure.body import IBStructure
from zfwarp.structure.builders.membrane import enclosed_volume_cm3
from zfwarp.timestepping.integrator import IBIntegrator
from zfwarp.verification.ib_problems import (MU_POISE, SIGMA_DYN_CM, closed_box, icosphere_level,
                                             network_equilibrium, sphere_membrane)

WIDTH_CM = 1.0e-2
RADIUS_CM = 0.3 * WIDTH_CM
T_END_S = 32.0 * MU_POISE * RADIUS_CM / SIGMA_DYN_CM


def run(n: int, fraction: float, spacing_h: float) -> dict:
    h = WIDTH_CM / n
    dt = T_END_S / int(np.ceil(T_END_S / (fraction * h * h / (6 * MU_POISE))))
    fluid = closed_box(n, WIDTH_CM, dt, "float64", "cpu", 1e-10)
    centre = np.full(3, WIDTH_CM / 2)
    body, tri = sphere_membrane(centre, RADIUS_CM, spacing_h * h, SIGMA_DYN_CM)
    volume_sphere = enclosed_volume_cm3(body.points_cm, tri)
    body.points_cm = centre + (body.points_cm - centre) * np.array([1.3, 1.3 ** -0.5, 1.3 ** -0.5])
    volume0 = enclosed_volume_cm3(body.points_cm, tri)
    radius_exact = RADIUS_CM * (volume0 / volume_sphere) ** (1.0 / 3.0)
    integrator = IBIntegrator(fluid, IBStructure(body, "float64", "cpu"), IBCoupling(fluid.grid, "IB_4", "cpu"))
    steps = int(round(T_END_S / dt))
    every = max(1, steps // 32)
    series = []
    for step in range(1, steps + 1):
        integrator.step(dt, 0.0, 0.0)
        if step % every == 0 or step == steps:
            x = integrator.positions_numpy()
            extent = x.max(axis=0) - x.min(axis=0)
            series.append((step * dt, enclosed_volume_cm3(x, tri) / volume0 - 1.0,
                           extent[0] / min(extent[1], extent[2])))
    distance = np.linalg.norm(x - x.mean(axis=0), axis=1)
    return {"n": n, "dt_fraction": fraction, "spacing_h": spacing_h, "points": len(x), "steps": steps, "dt_s": dt,
            "radius_error": distance.mean() / radius_exact - 1.0,
            "volume_change": enclosed_volume_cm3(x, tri) / volume0 - 1.0,
            "aspect": series[-1][2], "level": icosphere_level(RADIUS_CM, spacing_h * h),
            "series_t_volume_aspect": series}


def table(runs: list[dict]) -> str:
    lines = ["| cells | dt / viscous limit | spacing / h | points | radius error | equilibrium against icosphere | "
             "leak | rest | leak rate, second half, V0 a ms | aspect ratio |", "|" + "---|" * 10]
    for r in runs:
        equilibrium = np.linalg.norm(network_equilibrium(r["level"]), axis=1).mean() - 1.0
        leak = (1.0 + r["volume_change"]) ** (1.0 / 3.0) - 1.0
        rest = (1.0 + r["radius_error"]) / ((1.0 + equilibrium) * (1.0 + leak)) - 1.0
        t, dv, _ = np.array(r["series_t_volume_aspect"]).T
        late = t >= 0.5 * t[-1]
        rate = -np.polyfit(t[late], dv[late], 1)[0] * 1e-3
        lines.append(f"| {r['n']} | {r['dt_fraction']:g} | {r['spacing_h']:g} | {r['points']} | "
                     f"{r['radius_error']:.3e} | {equilibrium:.3e} | {leak:.3e} | {rest:.2e} | {rate:.3e} | "
                     f"{r['aspect']:.4f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1] == "run":
        print(json.dumps(run(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]))))
    else:
        print(table([json.loads(open(path).read()) for path in sys.argv[2:]]))
