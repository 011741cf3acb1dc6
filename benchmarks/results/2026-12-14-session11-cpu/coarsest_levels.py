import numpy as np, warp as wp
wp.config.quiet = True
from zfwarp.scene import load_scene
from zfwarp.bench import _pressure_solvers
from zfwarp.fluid import multigrid
import sys
scene = load_scene(sys.argv[1])
d = list(multigrid.MultigridPreconditioner.__init__.__defaults__)
for cells in (512, 1024):
    d[-1] = cells
    multigrid.MultigridPreconditioner.__init__.__defaults__ = tuple(d)
    make, rhs = _pressure_solvers(scene, wp.float32, "cpu")
    s = make("multigrid")
    s.rhs.assign(rhs.astype(np.float32)); s.solution.zero_()
    it = s.solve()
    print(cells, s.multigrid.shapes, "iterations", it)
