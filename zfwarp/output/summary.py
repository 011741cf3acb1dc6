"""What a run says about itself: the header printed before the first step, summary.json's numbers
and the closing lines, from the model and the run loop (never changing either)."""

from __future__ import annotations

import numpy as np

from zfwarp import __version__
from zfwarp.config.device import device_description
from zfwarp.config.parse import as_dict
from zfwarp.config.units import ML_PER_UL, mmhg_to_dyn_cm2
from zfwarp.analysis.exact import duct_flow_rate

SUMMARY_FORMAT_VERSION = 2  # summary.json's keys and meanings (docs/outputs.md); raised when they change


def series_attrs(scene, model) -> dict:
    """The attributes of timeseries.h5: the scene, the fluid's constants, the cycle and the disc the
    flux at z = 0 is measured on (a valve's annulus: ``tube_radius_cm``, which the report reads)."""
    attrs = {"scene": scene.name, "scene_hash": scene.hash, "scene_config": as_dict(scene),
             "density_g_cm3": scene.fluid.density_g_cm3, "viscosity_poise": scene.fluid.viscosity_poise}
    if model.cycle_s is not None:
        attrs["cycle_s"] = model.cycle_s
    if model.flux_disc_radius_cm is not None:
        attrs["tube_radius_cm"] = model.flux_disc_radius_cm
    targets = getattr(model.inlet, "calibration_targets", None)
    if targets is not None:  # absent where the waveform declares nothing
        attrs["calibration_targets"] = ",".join(targets)
    return attrs


def header(scene, model, steps: int, structure_source: str | None) -> str:
    """The lines a run prints before its first step: the scene, the grid, the step, the device, the
    structure and the boundary models."""
    grid = model.fluid.grid
    if not model.graph:
        stepping = f"launched step by step ({model.graph_obstacle() or '--graph off'})"
    elif model.outlet_every_steps == 1:
        stepping = "each step one captured graph"
    else:
        stepping = (f"each step one captured graph, a block of {model.outlet_every_steps} steps one graph where it "
                    "ends before the run's next check, sample, snapshot or checkpoint")
    lines = [f"zfwarp {__version__}: scene '{scene.name}' ({scene.source}), {grid.shape} cells, "
             f"h = {grid.h_cm * 1e4:g} um, dt = {model.dt_s:g} s, {steps} steps, {scene.precision}, "
             f"{device_description(model.device)}, {stepping}"]
    if model.integrator is not None:
        s = model.structure
        beams = f", {s.beam_points.shape[0]} beams" if s.beam_points.shape[0] else ""
        lines.append(f"structure: {s.n_points} points, {s.link_ends.shape[0]} links, {s.target_point.shape[0]} "
                     f"targets{beams} ({structure_source}); delta {model.ib.delta}, {model.ib.scheme} rule")
    if scene.inlet is not None:
        stats = model.inlet.stats_mmhg()
        lines.append(f"inlet: P_V from {model.inlet.source} ({model.inlet.n_terms} Fourier terms), cycle "
                     f"{model.cycle_s:g} s, min / max / mean {stats['min']:.3f} / {stats['max']:.3f} / "
                     f"{stats['mean']:.3f} mmHg")
    if scene.outlet is not None:
        p = model.outlet.params
        how = "derived from the authors' data" if scene.outlet.parameters == "derived" else "given"
        lines.append(f"outlet: RCR {how}: R_p = {p.r_p_dyn_s_cm5:.5g} dyn s/cm^5, C = {p.c_cm5_dyn:.5g} cm^5/dyn, "
                     f"R_d = {p.r_d_dyn_s_cm5:.5g} dyn s/cm^5 (the paper prints R_p = 1.3e4; see docs/boundary.md)")
        if scene.outlet.startup:
            held = "held at" if scene.outlet.hold_windkessel_in_startup else "integrated from"
            lines.append(f"outlet start-up: P_out = P_V, then a ramp to the Windkessel until t_on = "
                         f"{model.outlet.t_on_s:g} s, its P_wk {held} {scene.outlet.p_wk_initial_mmhg:g} mmHg")
    return "\n".join(lines)


def duct_reference_ml_s(scene, model) -> float | None:
    """The exact steady flux (cm^3/s) when the scene is a rectangular duct open over both z faces."""
    b = scene.boundary
    if (b.inlet.shape != "full" or b.outlet.shape != "full" or scene.damping.outside_radius_cm > 0
            or scene.inlet is not None or scene.outlet is not None or scene.ib is not None):
        return None
    nx, ny, nz = model.fluid.grid.shape
    h = model.fluid.grid.h_cm
    gradient = mmhg_to_dyn_cm2(b.inlet.pressure_mmhg - b.outlet.pressure_mmhg) / (nz * h)
    a, c = sorted((nx * h / 2, ny * h / 2))
    return duct_flow_rate(a, c, gradient, scene.fluid.viscosity_poise)


def run_summary(scene, sim, wall_time_s: float, resumed_from: list[int]) -> dict:
    """summary.json's numbers for a finished run (the valve metrics are added by ``report``)."""
    model = sim.model
    steps, iterations = sim.stop_step, model.fluid.poisson.iterations
    summary = {
        "format_version": SUMMARY_FORMAT_VERSION,
        "scene": scene.name, "scene_hash": scene.hash, "scene_file": scene.origin, "zfwarp": __version__,
        "device": device_description(model.device), "precision": scene.precision,
        "cells": list(model.fluid.grid.shape), "h_cm": model.fluid.grid.h_cm, "dt_s": model.dt_s, "steps": steps,
        "time_s": model.time_s, "wall_time_s": wall_time_s, "ms_per_step": 1e3 * wall_time_s / steps,
        "graph": model.graph, "steps_in_block_graphs": model.block_graph_steps,
        "cg_iterations_mean": float(np.mean(iterations)), "cg_iterations_max": int(np.max(iterations)),
        "q_outlet_ul_s": model.last.q_outlet_ml_s / ML_PER_UL,
    }
    if resumed_from:
        summary["resumed_from_steps"] = resumed_from
    if model.integrator is not None:
        moved = np.linalg.norm(model.positions_numpy() - model.structure_model.points_cm, axis=1)
        summary.update({"structure_points": int(moved.size), "delta": model.ib.delta, "scheme": model.ib.scheme,
                        "max_point_displacement_um": float(moved.max() * 1e4),
                        "model_file": scene.ib.model_file or "model.h5"})  # relative: the run's own
    reference = duct_reference_ml_s(scene, model)
    if reference is not None:
        summary["q_exact_steady_ul_s"] = reference / ML_PER_UL
        summary["q_relative_error"] = summary["q_outlet_ul_s"] / summary["q_exact_steady_ul_s"] - 1.0
    return summary


def closing_lines(summary: dict) -> list[str]:
    """What a finished run prints about its flow and its cost."""
    lines = [f"outlet flow Q = {summary['q_outlet_ul_s']:.6g} ul/s at t = {summary['time_s'] * 1e3:.4g} ms"]
    if "q_exact_steady_ul_s" in summary:
        lines.append(f"exact steady duct flow {summary['q_exact_steady_ul_s']:.6g} ul/s: relative difference "
                     f"{summary['q_relative_error']:+.2%} (second order in h; see docs/fluid.md)")
    return lines


def cost_line(summary: dict) -> str:
    return (f"{summary['steps']} steps in {summary['wall_time_s']:.1f} s ({summary['ms_per_step']:.3g} ms/step), "
            f"CG iterations mean {summary['cg_iterations_mean']:.1f}, max {summary['cg_iterations_max']}")
