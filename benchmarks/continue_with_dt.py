"""Continue a run from one of its checkpoints with another time step, to tell a time-step
instability from a state that fails at any dt (docs/studies.md, "The largest stable dt"):

    python benchmarks/continue_with_dt.py RUN_DIR/checkpoint_000055000.h5 --config SCENE --dt 4e-6 --until 0.5

SCENE is the scene file the run was made with (its hash must match the checkpoint's); the model is
RUN_DIR/model.h5. It prints the largest fluid speed every --every steps and stops at a non-finite
or a speed above --max-speed. The first step after the change extrapolates the advection term
(Adams-Bashforth 2) over the old dt's history, a one-step inconsistency of O(dt) that a stability
probe can ignore.
"""

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from zfwarp.config.errors import SolverError
from zfwarp.config.scene import load_scene
from zfwarp.output.checkpoint import read_checkpoint
from zfwarp.structure.model import load_h5
from zfwarp.timestepping import FSIModel


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--config", type=Path, required=True, help="the run's scene file")
    parser.add_argument("--dt", type=float, required=True, help="the new time step (s)")
    parser.add_argument("--until", type=float, required=True, help="simulated time to reach (s)")
    parser.add_argument("--every", type=int, default=250)
    parser.add_argument("--max-speed", type=float, default=500.0, help="cm/s")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--viscosity-poise", type=float,
                        help="a probe of the explicit viscous term's part in the limit: the same state with another mu")
    args = parser.parse_args()
    scene = load_scene(args.config)
    saved = read_checkpoint(args.checkpoint)
    if saved.scene_hash != scene.hash:
        sys.exit(f"{args.checkpoint} is a checkpoint of scene {saved.scene_hash}, not of {args.config} ({scene.hash})")
    scene = dataclasses.replace(scene, time=dataclasses.replace(scene.time, dt_s=args.dt))
    if args.viscosity_poise is not None:
        scene = dataclasses.replace(scene, fluid=dataclasses.replace(scene.fluid, viscosity_poise=args.viscosity_poise))
    sim = FSIModel.from_scene(scene, device=args.device, structure=load_h5(args.checkpoint.parent / "model.h5"),
                              graph=False)
    sim.load_state_dict({**saved.arrays, **saved.scalars})
    print(f"from t = {sim.time_s:.6f} s with dt = {args.dt:g} s to {args.until:g} s, viscosity "
          f"{scene.fluid.viscosity_poise:g} P")
    steps = 0
    try:
        while sim.time_s < args.until:
            sim.step()
            steps += 1
            if steps % args.every == 0:
                speed = max(float(np.abs(c.numpy()).max()) for c in sim.fluid.state.velocity)
                print(f"t = {sim.time_s:.5f} s  max |u| = {speed:.3g} cm/s", flush=True)
                if not np.isfinite(speed) or speed > args.max_speed:
                    print(f"unstable by t = {sim.time_s:.5f} s")
                    return 3
    except SolverError as err:
        print(f"unstable at t = {sim.time_s:.5f} s: {err}")
        return 3
    print(f"stable to t = {sim.time_s:.5f} s ({steps} steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
