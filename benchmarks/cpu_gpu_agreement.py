"""The same steps on two devices agree: run a scene for N steps on one device and save its
state; compare two saves.

    python benchmarks/cpu_gpu_agreement.py run --config SCENE --device cuda --steps 200 --model MODEL.h5 --out gpu.npz
    python benchmarks/cpu_gpu_agreement.py compare cpu.npz gpu.npz

``--graph off`` runs the steps launched kernel by kernel instead of as one captured graph each
(the default where the scene allows it), so that the two ways can be compared on one device too.

The structure is built once (here) and carried as MODEL.h5, so both devices start from the same
points to the last bit. What is compared: the face velocities, the pressure and the points'
displacement over the run (the points themselves agree trivially), each as max |a - b| / max |a|.
The scene should be float64 with a CG tolerance far below the 1e-6 asked for (the GPU checks
convergence every 10 iterations, the CPU every iteration).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def run(args) -> int:
    from zfwarp.config.scene import load_scene
    from zfwarp.structure.model import load_h5, save_h5
    from zfwarp.timestepping import FSIModel
    from zfwarp.valve.build import build_valve

    scene = load_scene(args.config)
    if args.model.is_file():
        model = load_h5(args.model)
    else:
        model = build_valve(scene.valve, scene.tube, scene_hash=scene.hash).model
        save_h5(model, args.model)
    sim = FSIModel.from_scene(scene, device=args.device, structure=model,
                              graph={"auto": None, "on": True, "off": False}[args.graph])
    start = sim.positions_numpy()
    started = time.perf_counter()
    iterations = [sim.step().cg_iterations for _ in range(args.steps)]
    seconds = time.perf_counter() - started
    state = sim.state_arrays()
    state["displacement_cm"] = state.pop("points_cm") - start
    np.savez(args.out, **state)
    print(json.dumps(dict(device=args.device, graph=sim.graph, steps=args.steps, seconds=round(seconds, 3),
                          cg_iterations_mean=float(np.mean(iterations)), time_s=sim.time_s)))
    return 0


def compare(args) -> int:
    a, b = np.load(args.a), np.load(args.b)
    worst = 0.0
    for name in ("u_cm_s", "v_cm_s", "w_cm_s", "p_dyn_cm2", "displacement_cm"):
        scale = float(np.max(np.abs(a[name])))
        error = float(np.max(np.abs(a[name] - b[name]))) / scale
        worst = max(worst, error) if name != "p_dyn_cm2" else worst
        print(f"{name:16s} max |a| = {scale:.4g}   max |a - b| / max |a| = {error:.3g}")
    verdict = "agree" if worst <= args.tolerance else "DISAGREE"
    print(f"velocity and displacement: {worst:.3g} relative, tolerance {args.tolerance:g}: {verdict}")
    return 0 if worst <= args.tolerance else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("--config", type=Path, required=True)
    r.add_argument("--device", default="cpu")
    r.add_argument("--steps", type=int, default=200)
    r.add_argument("--model", type=Path, required=True, help="the structure: read if it exists, else built and written")
    r.add_argument("--graph", choices=("auto", "on", "off"), default="auto",
                   help="each step one captured graph (as python -m zfwarp.simulate --graph)")
    r.add_argument("--out", type=Path, required=True)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--tolerance", type=float, default=1e-6)
    args = parser.parse_args(argv)
    return run(args) if args.command == "run" else compare(args)


if __name__ == "__main__":
    sys.exit(main())
