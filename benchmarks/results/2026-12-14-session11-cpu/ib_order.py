import sys, time, numpy as np, warp as wp
wp.config.quiet = True
from zfwarp.scene import load_scene
from zfwarp.simulate import load_structure
from zfwarp.grid import Grid
from zfwarp.ib import IBCoupling
import os
cache = "/tmp/coarse_pts.npy"
if os.path.exists(cache):
    pts = np.load(cache)
else:
    scene = load_scene("configs/zebrafish_coarse.toml")
    model, _ = load_structure(scene)
    pts = model.points_cm; np.save(cache, pts)
grid = Grid((52, 52, 128), 1e-3, (-0.026, -0.026, -0.03))
rng = np.random.default_rng(1)
prec = sys.argv[1]
real = wp.float32 if prec == "float32" else wp.float64; npr = np.float32 if prec == "float32" else np.float64
vec = wp.vec3f if prec == "float32" else wp.vec3d
vel = [wp.array(rng.standard_normal(grid.face_shape(a)).astype(npr), dtype=real, device="cpu") for a in range(3)]
force = [wp.zeros(grid.face_shape(a), dtype=real, device="cpu") for a in range(3)]
x = wp.array(pts.astype(npr), dtype=vec, device="cpu")
F = wp.array(rng.standard_normal(pts.shape).astype(npr), dtype=vec, device="cpu")
out = wp.zeros(len(pts), dtype=vec, device="cpu")
c = IBCoupling(grid, "IB_5", "cpu", "atomic")
c.interpolate(x, vel, out); c.spread(x, F, force)
def best(f, n=5):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter(); f(); wp.synchronize(); ts.append(time.perf_counter() - t0)
    return min(ts) * 1e3
ti = best(lambda: c.interpolate(x, vel, out))
def sp():
    for f in force: f.zero_()
    c.spread(x, F, force)
ts = best(sp)
print(f"{prec}: interpolate {ti:.1f} ms, spread {ts:.1f} ms")
np.savez(sys.argv[2], u=out.numpy(), *[f.numpy() for f in force])
