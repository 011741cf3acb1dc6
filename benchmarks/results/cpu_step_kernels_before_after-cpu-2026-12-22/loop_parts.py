"""zfwarp simulate (the default scene, on the CPU) with each graph replay timed: the replays by CG
iterations and by part of the run, and the host's time between two replays, after a step with
nothing due and at the stops (every 10th step, the default scene's stability check).

    python loop_parts.py OUT_DIR --cycles 1        # or --steps 4000
"""
import sys, time
import numpy as np
import warp as wp
import zfwarp.timestepping.simulation as sim_mod
from zfwarp.simulate import main

orig = wp.capture_launch
marks = []
def timed(graph, stream=None):
    a = time.perf_counter(); orig(graph, stream); marks.append((a, time.perf_counter()))
wp.capture_launch = timed
keep = {}
orig_run = sim_mod.Simulation.run
def run(self):
    t = time.perf_counter()
    try:
        orig_run(self)
    finally:
        keep["loop_s"] = time.perf_counter() - t
        keep["iters"] = np.asarray(self.model.fluid.poisson.iterations)
sim_mod.Simulation.run = run
out = sys.argv[1]
main(["--device", "cpu", *sys.argv[2:], "--out", out, "--overwrite", "--no-pictures", "--no-progress"])
m = np.array(marks)
replay = (m[:, 1] - m[:, 0]) * 1e3
it = keep["iters"][1:1 + len(replay)]
gap = (m[1:, 0] - m[:-1, 1]) * 1e3
step = np.arange(2, 2 + len(gap))
plain = step % 10 != 0
np.savez(out + "_parts.npz", replay_ms=replay, iterations=it, gap_ms=gap)
print(f"loop {keep['loop_s']:.2f} s, {len(replay) + 1} steps: replays {replay.sum() / 1e3:.2f} s (mean {replay.mean():.4f} ms), "
      f"host between them {gap.sum() / 1e3:.2f} s: nothing due median {np.median(gap[plain]):.4f} mean {gap[plain].mean():.4f} ms, "
      f"stops median {np.median(gap[~plain]):.4f} mean {gap[~plain].mean():.4f} ms; CG iterations mean {it.mean():.3f}")
for k in range(0, 6):
    sel = replay[it == k]
    if len(sel):
        print(f"  {k} CG iterations: {len(sel)} steps, replay median {np.median(sel):.4f} mean {sel.mean():.4f} ms")
for a in range(0, len(replay), len(replay) // 8):
    s = slice(a, a + len(replay) // 8)
    print(f"  steps {a + 2}-: replay mean {replay[s].mean():.4f} median {np.median(replay[s]):.4f} ms, iterations {it[s].mean():.3f}")
