"""The default valve scene through the Python API, the model made from its parts, with a callback
of one's own.

    python examples/valve_small.py [OUT_DIR] [STOP_TIME_S]

Builds the valve from configs/zebrafish_small.toml, puts it into the scene's fluid between the
inlet's ventricular pressure and the outlet's RCR, runs it (one cardiac cycle, 0.32 s, by default:
~5 minutes on a laptop CPU) writing the usual files into OUT_DIR, prints the flow through the valve
and the aortic pressure every 10 ms of simulated time, then reads the results back with
zfwarp.open_run (xarray for the series and the fields, pyvista for a snapshot).
"""

import sys
from pathlib import Path

import zfwarp
from zfwarp.config.units import ML_PER_UL, dyn_cm2_to_mmhg
from zfwarp.structure.model import save_h5

out = Path(sys.argv[1] if len(sys.argv) > 1 else "valve_small_run")
stop_time_s = float(sys.argv[2]) if len(sys.argv) > 2 else 0.32

scene = zfwarp.load_scene(Path(__file__).resolve().parent.parent / "configs" / "zebrafish_small.toml")
valve, _ = zfwarp.scene_structure(scene)                         # design-based elasticity: ~10 s
fluid = zfwarp.FluidSolver.from_scene(scene, "cpu", grid=zfwarp.Grid.from_scene(scene))
inlet = zfwarp.inlet_from_scene(scene)                              # the ventricular pressure waveform
model = zfwarp.FSIModel(fluid, dt_s=scene.time.dt_s, structure=valve, ib=scene.ib, inlet=inlet,
                        outlet=zfwarp.outlet_from_scene(scene, inlet),  # the RCR Windkessel
                        flux_disc_radius_cm=scene.valve.radius_cm)    # the flow through the annulus


def report(sim):
    r = sim.record
    print(f"t = {sim.time_s * 1e3:6.1f} ms  Q_valve = {r.q_plane_ml_s / ML_PER_UL:8.2f} ul/s  "
          f"P_Ao = {dyn_cm2_to_mmhg(r.p_ao_dyn_cm2):.3f} mmHg")


out.mkdir(parents=True, exist_ok=True)
save_h5(valve, out / "model.h5")  # as zfwarp simulate does: open_run's snapshots draw the leaflets from it
steps = model.steps_for(stop_time_s)
sim = zfwarp.Simulation(model, stop_step=steps, writers=zfwarp.scene_writers(scene, model, out, steps),
                        callbacks=[zfwarp.Callback(report, zfwarp.TimeInterval(0.01))])
sim.run()
print(f"{sim.step} steps; wrote {out}/ (model.h5, timeseries.h5, structure.h5, fields.h5 and fields.xdmf, checkpoints)")

with zfwarp.open_run(out) as run:                    # the results, read back
    q_ul_s = run.timeseries["q_valve_ml_s"] / ML_PER_UL  # xarray, over the time t_s
    w_annulus = run.fields["w_cm_s"].sel(z_face_cm=0.0, method="nearest").isel(t_s=-1)  # one plane, read lazily
    fluid, leaflets, t_s = run.snapshot(-1)          # pyvista ImageData and PolyData
    print(f"largest valve flow {float(q_ul_s.max()):.2f} ul/s at {float(q_ul_s.idxmax()) * 1e3:.1f} ms; at "
          f"{t_s * 1e3:.1f} ms |w| at the annulus up to {float(abs(w_annulus).max()):.3f} cm/s, the fluid's speed "
          f"up to {fluid.cell_data['speed_cm_s'].max():.3f} cm/s, {leaflets.n_cells} structure cells")
