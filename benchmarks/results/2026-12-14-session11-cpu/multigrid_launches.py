"""Each launch of a multigrid CG iteration timed alone on the CPU (best of 5 x 10 launches), on the bench's
32 x 32 x 64 scene: python multigrid_launches.py [COARSEST_CELLS]."""
import sys
import numpy as np, warp as wp, time
wp.config.quiet = True
from zfwarp.bench import _bench_scene, _pressure_solvers
scene = _bench_scene((32, 32, 64), "float32")
make, rhs = _pressure_solvers(scene, wp.float32, "cpu")
if len(sys.argv) > 1:  # another coarsest level than the device's default
    from zfwarp.fluid import multigrid
    defaults = list(multigrid.MultigridPreconditioner.__init__.__defaults__)
    defaults[-1] = int(sys.argv[1])
    multigrid.MultigridPreconditioner.__init__.__defaults__ = tuple(defaults)
p = make("multigrid")
p.rhs.assign(rhs.astype(np.float32)); p.solve()
for cmd in p._iteration:
    cmd.launch()
    best = 1e9
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(10): cmd.launch()
        best = min(best, (time.perf_counter() - t0) / 10)
    print(f"{cmd.kernel.key:26s} {best*1e3:8.3f} ms  {list(cmd.bounds.shape)} block {cmd.block_dim}")
