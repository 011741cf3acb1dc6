"""The default valve scene through the Python API, with a callback of one's own.

    python examples/valve_small.py [OUT_DIR] [STOP_TIME_S]

Builds the valve from configs/zebrafish_small.toml, runs it (one cardiac cycle, 0.32 s, by default:
~5 minutes on a laptop CPU) writing the usual files into OUT_DIR, and prints the flow through the
valve and the aortic pressure every 10 ms of simulated time.
"""

import sys
from pathlib import Path

import zfwarp
from zfwarp.config.units import ML_PER_UL, dyn_cm2_to_mmhg

out = Path(sys.argv[1] if len(sys.argv) > 1 else "valve_small_run")
stop_time_s = float(sys.argv[2]) if len(sys.argv) > 2 else 0.32

scene = zfwarp.load_scene(Path(__file__).resolve().parent.parent / "configs" / "zebrafish_small.toml")
structure, _ = zfwarp.scene_structure(scene)  # design-based elasticity: ~10 s
model = zfwarp.FSIModel(scene, "cpu", structure)


def report(sim):
    r = sim.record
    print(f"t = {sim.time_s * 1e3:6.1f} ms  Q_valve = {r.q_valve_ml_s / ML_PER_UL:8.2f} ul/s  "
          f"P_Ao = {dyn_cm2_to_mmhg(r.p_ao_dyn_cm2):.3f} mmHg")


out.mkdir(parents=True, exist_ok=True)
steps = model.steps_for(stop_time_s)
writers, checkpointer = zfwarp.scene_writers(model, out, steps)
sim = zfwarp.Simulation(model, stop_step=steps, writers=writers, checkpointer=checkpointer, out=out,
                        callbacks=[zfwarp.Callback(report, zfwarp.TimeInterval(0.01))])
sim.run()
print(f"{sim.step} steps; wrote {out}/ (timeseries.h5, structure.h5, checkpoints)")
