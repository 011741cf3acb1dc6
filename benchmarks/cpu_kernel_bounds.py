"""Each CPU kernel of a scene's launched step against what one core can do: ms a call (the median
of every call over ``--steps`` steps: robust to the time slices another process takes), calls a
step, the bytes and flops a call must move and compute, and the single-core bound they set.

    python benchmarks/cpu_kernel_bounds.py --config configs/zebrafish_small.toml [--steps 100] [--json F]

The core's rates are measured in the same run: ``copy_gb_s``, a numpy copy of an array of the
size of one face array (the step's arrays fit the L2 and L3 caches, so cache bandwidth, not DRAM,
is the bytes' bound); ``peak_gflop_s``, a one-thread matrix product in the scene's precision (the
core's vector rate). A kernel's bound is max(bytes / copy rate, flops / peak rate); ``times_bound``
is how far its median call is from it. Bytes count each array a kernel streams once (read or
written) and, for the gathers and scatters of the IB kernels, each face access of the stencil
(cache traffic); flops count the arithmetic of one element's formula (a square root, a division,
an exponential: one each). Kernels without a count here (memsets, one-thread kernels) are listed
with their times only; ``counted_ms_step`` and ``counted_bound_ms_step`` sum the counted ones.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the peak rate of one core
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from step_profile import CpuActivityTiming  # noqa: E402  (this folder is the script's path)
from zfwarp.config.errors import ConfigError  # noqa: E402
from zfwarp.config.scene import load_scene  # noqa: E402
from zfwarp.timestepping import FSIModel, scene_structure  # noqa: E402


def core_rates(face_values: int, dtype, repeats: int = 2000) -> dict:
    """One core's cache-resident copy rate (GB/s, read + write) of ``face_values`` values and its
    vector rate (GFLOP/s), both in ``dtype``."""
    x = np.random.rand(face_values).astype(dtype)
    y = np.empty_like(x)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.copyto(y, x)
        times.append(time.perf_counter() - t0)
    copy = 2 * x.nbytes / np.median(times) / 1e9
    a = np.random.rand(256, 256).astype(dtype)
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        a @ a
        times.append(time.perf_counter() - t0)
    peak = 2 * 256 ** 3 / np.median(times) / 1e9
    return {"copy_gb_s": copy, "copy_array_bytes": x.nbytes, "peak_gflop_s": peak}


def kernel_work(model: FSIModel) -> dict:
    """(bytes, flops) a call of each counted kernel in the model's step (see the module docstring)."""
    fluid = model.fluid
    s = np.dtype(fluid.np_real).itemsize
    cells = fluid.grid.n_cells
    faces = [int(np.prod(fluid.grid.face_shape(a))) for a in range(3)]
    face_mean = sum(faces) / 3
    ghost = sum(g.shape[0] for g in fluid._ghost_faces) / 3
    points = model.integrator.structure.n_points if model.integrator is not None else 0
    links = model.integrator.structure.link_ends.shape[0] if model.integrator is not None else 0
    support = {"IB_4": 4, "IB_5": 5, "BSPLINE_3": 4}[model.integrator.coupling.kernel_name] if points else 4
    stencil = support ** 3
    levels = fluid.poisson.multigrid.levels if fluid.poisson.multigrid is not None else []
    coarse1 = levels[0].rhs.shape[0] if levels else 0
    coarse_rest = sum(level.rhs.shape[0] for level in levels[1:-1]) if len(levels) > 2 else 0
    coarsest = levels[-1].rhs.shape[0] if levels else 0
    # the stencil's weights: support phi evaluations an axis (IB_4: 9 flops and a square root each),
    # then a product an (x, y) pair and a multiply-add a face
    weights_flops = 3 * support * 10
    ib_flops = weights_flops + support ** 2 + 2 * stencil
    # the CPU's stored stencils (delta.point_weights): 3 vec3i starts and 9 rows of 5 weights a point,
    # 6 weight sets evaluated a point
    stored = 9 * 5 * s + 3 * 12
    predict = ((5 * face_mean + 2 * face_mean) * s + 2 * cells, 35 * face_mean)
    rhs = ((sum(faces) + cells) * s, 8 * cells)
    projection = ((4 * face_mean + cells) * s + 2 * cells, 5 * face_mean)
    dense = ((coarsest ** 2 + 2 * coarsest) * s, 2 * coarsest ** 2)
    return {
        # q_a (7-point), q_b, q_c (4 each, streamed once), force, adv_prev in and out, q_star; 2 flag bytes
        "momentum_predict": predict,
        "momentum_predict_columns": predict,
        # the same formula from ghost-aware gathers at the listed faces: 16 face values and 6 flags a face
        "momentum_predict_ghost": (ghost * (16 * s + 6 + 12), 40 * ghost),
        # the same 16 values a face from its row of the stencil table (16 int32)
        "momentum_predict_listed": (ghost * (16 * s + 16 * 4), 40 * ghost),
        "pressure_rhs": rhs,
        "pressure_rhs_columns": rhs,
        # q_star, q in, q out, q_mean out; the pressure once; 2 flag bytes
        "project": projection,
        "project_columns": projection,
        # positions in, velocities out, and each face of the stencil read (cache traffic)
        "interpolate": (3 * points * (stencil * s + 2 * 3 * s / 3), 3 * points * ib_flops),
        "spread": (3 * points * (2 * stencil * s + 2 * 3 * s / 3), 3 * points * ib_flops),
        # positions in, the stored stencils out
        "point_weights": (points * (3 * s + stored), points * 2 * weights_flops),
        # the stored stencils, each face of the three stencils read (written too by the spreading), the
        # velocities out or the forces in
        "interpolate_weighted": (points * (stored + 3 * stencil * s + 3 * s), 3 * points * (ib_flops - weights_flops)),
        "spread_weighted": (points * (stored + 6 * stencil * s + 3 * s), 3 * points * (ib_flops - weights_flops)),
        # the link's ends, law and 3 parameters; its two points read, their forces added to
        "link_forces": (links * (12 + 3 * s + 2 * 3 * s + 2 * 2 * 3 * s), 25 * links),
        # b, x read; r, z written; the 7-point stencil reads x (streamed), codes 1 byte
        "mg_cg_start": ((4 * cells) * s + cells, 14 * cells),
        "cg_apply": (2 * cells * s + cells, 8 * cells),
        "mg_cg_update": ((6 * cells) * s + cells, 9 * cells),
        "mg_cg_direction": (3 * cells * s, 2 * cells),
        # r, z (fine) read, codes; coarse rhs, pre written
        "mg_restrict_fine": ((2 * cells + 3 * coarse1) * s + cells, 6 * cells),
        "mg_restrict": (((7 * coarse1 + 3 * coarse_rest) if len(levels) > 1 else 0) * s, 13 * coarse1),
        "mg_dense": dense,
        "mg_dense_rows": dense,
        "mg_prolong_smooth": ((9 * coarse1 + coarse1 / 8) * s, 20 * coarse1),
        # r, pre read, z written, the parent's correction, codes
        "mg_prolong_smooth_fine": ((3 * cells + coarse1) * s + cells, 22 * cells),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    try:
        scene = load_scene(args.config)
    except ConfigError as err:
        parser.error(str(err))
    wp.init()
    structure, _ = scene_structure(scene)
    # FSIModel(scene, device, structure) before the model was composed from its parts: this script
    # measures that code too, against the current one
    build = getattr(FSIModel, "from_scene", None)
    model = (build(scene, device="cpu", structure=structure, graph=False) if build is not None
             else FSIModel(scene, "cpu", structure, graph=False))
    for _ in range(20):
        model.step()
    with CpuActivityTiming() as timing:
        t0 = time.perf_counter()
        for _ in range(args.steps):
            model.step()
        step_ms = 1e3 * (time.perf_counter() - t0) / args.steps
    rates = core_rates(int(np.prod(model.fluid.grid.face_shape(0))), model.fluid.np_real)
    work = kernel_work(model)
    rows = []
    for name, calls in timing.calls.items():
        row = {"name": name, "ms_call": float(np.median(calls)), "calls_step": len(calls) / args.steps}
        row["ms_step"] = row["ms_call"] * row["calls_step"]
        nbytes, flops = work.get(name, (None, None))
        if nbytes is not None:
            bound_ms = 1e3 * max(nbytes / (rates["copy_gb_s"] * 1e9), flops / (rates["peak_gflop_s"] * 1e9))
            row.update(bytes_call=nbytes, flops_call=flops, bound_ms=bound_ms, times_bound=row["ms_call"] / bound_ms)
        rows.append(row)
    rows.sort(key=lambda r: -r["ms_step"])
    counted = [r for r in rows if "bound_ms" in r]
    out = {"scene": scene.name, "precision": scene.precision, "steps": args.steps, "step_ms": step_ms,
           "kernels_ms_step": sum(r["ms_step"] for r in rows),
           "counted_ms_step": sum(r["ms_step"] for r in counted),
           "counted_bound_ms_step": sum(r["bound_ms"] * r["calls_step"] for r in counted), **rates, "kernels": rows}
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{scene.name} {scene.precision}: step {step_ms:.3f} ms (launched), kernels {out['kernels_ms_step']:.3f} "
          f"ms a step (medians), of which counted {out['counted_ms_step']:.3f} against a bound of "
          f"{out['counted_bound_ms_step']:.3f}; copy {rates['copy_gb_s']:.1f} GB/s, "
          f"peak {rates['peak_gflop_s']:.1f} GFLOP/s")
    print(f"{'kernel':24s} {'ms/call':>8s} {'calls':>6s} {'ms/step':>8s} {'kB/call':>8s} {'kflop':>8s} "
          f"{'bound ms':>9s} {'x bound':>8s}")
    for r in rows:
        extra = (f"{r['bytes_call'] / 1e3:8.1f} {r['flops_call'] / 1e3:8.1f} {r['bound_ms']:9.4f} "
                 f"{r['times_bound']:8.1f}" if "bound_ms" in r else "")
        print(f"{r['name']:24s} {r['ms_call']:8.4f} {r['calls_step']:6.2f} {r['ms_step']:8.4f} {extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
