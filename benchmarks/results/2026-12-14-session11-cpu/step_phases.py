import time, numpy as np
from zfwarp.scene import load_scene
from zfwarp.simulation import Simulation
from zfwarp.kernels import ib as ibk
scene = load_scene("configs/zebrafish_small.toml")
from zfwarp.simulate import load_structure
model, _ = load_structure(scene)
sim = Simulation(scene, "cpu", model, graph=False)
for _ in range(300): sim.step()
it = sim.integrator; s, c, fluid = it.structure, it.coupling, it.fluid
dt = scene.time.dt_s; r = s.real; x = s.positions
T = {}
def tm(name, f):
    t0 = time.perf_counter(); f(); T[name] = T.get(name, 0) + time.perf_counter() - t0
N = 200
for _ in range(N):
    fluid.set_lumen_pressures(1000.0, 500.0)
    tm("zero_force", lambda: [f.zero_() for f in fluid.state.force])
    tm("interp_Xn", lambda: c.interpolate(x, fluid.state.velocity, it._u_start))
    tm("half", lambda: s.launches.launch(ibk.axpy_points, s.n_points, [x, it._u_start, r(0.5 * dt), it._half], a=r(0.5 * dt)))
    sort = c.sort(it._half) if s.n_points else None
    F = {}
    tm("forces", lambda: F.setdefault("f", s.compute_forces(it._half)))
    tm("spread", lambda: c.spread(it._half, F["f"], fluid.state.force, sort))
    tm("predictor", lambda: fluid.enqueue_predictor(dt))
    tm("pressure_rhs", lambda: fluid.enqueue_pressure_rhs(dt))
    tm("solve", fluid.poisson.enqueue)
    tm("projection", lambda: fluid.enqueue_projection(dt))
    tm("interp_mean", lambda: c.interpolate(it._half, it._velocity_moved, it._u_step, sort))
    tm("move", lambda: s.launches.launch(ibk.axpy_points, s.n_points, [x, it._u_step, r(dt), x], a=r(dt)))
    fluid.account_step(dt); fluid.poisson.finish()
tot = sum(T.values())
for k, v in sorted(T.items(), key=lambda kv: -kv[1]): print(f"{k:14s} {v/N*1e3:7.3f} ms  {v/tot:5.1%}")
print("total", tot / N * 1e3, "ms; cg", np.mean(fluid.poisson.iterations[-N:]))
print("faces", [int(np.prod(fluid.grid.face_shape(a))) for a in range(3)], "ghost", [g.shape[0] for g in fluid._ghost_faces])
import time as _t
for cmd_i, cmd in enumerate(fluid._momentum):
    t0=_t.perf_counter()
    for _ in range(50): cmd.launch()
    print(cmd_i, cmd.kernel.key if hasattr(cmd,'kernel') else '', (_t.perf_counter()-t0)/50*1e3, 'ms')
