"""The host's part of Simulation.advance alone: the block's graph launch replaced by nothing."""
import sys, time
import warp as wp
from zfwarp.scene import load_scene
from zfwarp.simulate import load_structure
from zfwarp.simulation import Simulation
wp.config.quiet = True
scene = load_scene(sys.argv[1])
model, _ = load_structure(scene)
sim = Simulation(scene, "cpu", model)
for _ in range(20): sim.step()
while sim.steps_into_block: sim.step()
k = sim.outlet_every_steps
sim.advance(k)
launch = wp.capture_launch
wp.capture_launch = lambda graph: None
t0 = time.perf_counter()
for _ in range(200): sim.advance(k)
host = (time.perf_counter() - t0) / 200 * 1e3
wp.capture_launch = launch
print(f"host part of a block of {k} steps (graph launch skipped): {host:.3f} ms, {host / k:.4f} ms a step")
