"""The whole construction, stage by stage, timed: what ``python -m zfwarp.build_valve`` runs."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from zfwarp import __version__
from zfwarp.config.parse import config_hash
from zfwarp.structure.leaflets import KIND_LEAFLET, KIND_TUBE
from zfwarp.structure.model import StructureModel
from zfwarp.valve.config import TubeConfig, ValveConfig
from zfwarp.valve.constitutive import (
    LeafletLaw,
    StressEstimate,
    derive_law,
    estimate_stress,
    free_edge_length,
    leaflet_height,
)
from zfwarp.valve.design import active, design_links, solve_loaded
from zfwarp.valve.equilibrium import ExponentialLaw, Network, SolveRecord
from zfwarp.valve.layers import Parts, leaflet_layers, split_long_links
from zfwarp.valve.mesh import LeafletMesh
from zfwarp.valve.open_config import solve_open
from zfwarp.valve.tube import build_tube

# Reference values (README): the paper, and the authors' code run at N = 384 and 192.
PAPER = {"free_edge_length_um": 571.0, "leaflet_height_um": 169.0,
         "mean_tangent_modulus_circ": 2.83e6, "mean_tangent_modulus_radial": 1.16e5}
AUTHORS_CODE = {
    384: {"mean_tangent_modulus_circ": 4.12e6, "mean_tangent_modulus_radial": 3.94e4,
          "mean_stress_circ": 7.16e4, "mean_stress_radial": 1.76e3},
    192: {"free_edge_length_um": 571.0, "leaflet_height_um": 169.3,
          "mean_tangent_modulus_circ": 4.52e6, "mean_tangent_modulus_radial": 4.02e4},
}


@dataclass
class ValveBuild:
    """Everything the construction produced: the model, the intermediate states and the numbers."""

    model: StructureModel
    mesh: LeafletMesh
    law: LeafletLaw
    x_loaded: np.ndarray
    x_open: np.ndarray
    estimate: StressEstimate
    records: dict
    summary: dict = field(default_factory=dict)


class _Clock:
    def __init__(self):
        self.times, self._last = {}, time.perf_counter()

    def lap(self, stage):
        now = time.perf_counter()
        self.times[stage] = round(now - self._last, 3)
        self._last = now


def build_valve(valve: ValveConfig, tube: TubeConfig | None, *, scene_hash: str = "") -> ValveBuild:
    clock = _Clock()
    mesh = LeafletMesh.from_config(valve)
    clock.lap("mesh_s")
    x_loaded, loaded = solve_loaded(valve, mesh)
    clock.lap("loaded_solve_s")
    links, direction, design = design_links(valve, mesh)
    law = derive_law(valve, links, direction, design, x_loaded, active(links, mesh.fixed))
    estimate = estimate_stress(mesh, law, x_loaded, valve.thickness_um * 1e-4)
    clock.lap("constitutive_s")
    x_open, opened = solve_open(valve, mesh, law, x_loaded)
    clock.lap("open_solve_s")
    leaflets = leaflet_layers(valve, mesh, law, x_open)
    if valve.split_links:
        leaflets = split_long_links(leaflets, valve.ds_cm)
    clock.lap("layers_s")
    parts = [leaflets]
    if tube is not None:
        parts.append(build_tube(tube, valve))
    clock.lap("tube_s")
    model = _join(parts, x_loaded, mesh)
    model.metadata.update({"builder": "valve", "scene_hash": scene_hash, "valve_config_hash": config_hash(valve),
                           "zfwarp_version": __version__, "n_circumferential": mesh.n, "n_radial": mesh.k_max,
                           "n_layers": valve.n_layers, "thickness_um": valve.thickness_um})
    clock.lap("assemble_s")
    built = ValveBuild(model, mesh, law, x_loaded, x_open, estimate, {"loaded": loaded, "open": opened})
    built.summary = summarize(built, valve, clock.times)
    return built


def _join(parts: list[Parts], x_loaded: np.ndarray, mesh: LeafletMesh) -> StructureModel:
    offsets = np.cumsum([0] + [len(p.points) for p in parts[:-1]])
    kinds = [KIND_LEAFLET] + [KIND_TUBE] * (len(parts) - 1)
    cat = lambda name, shift=False: np.concatenate(
        [getattr(p, name) + (o if shift else 0) for p, o in zip(parts, offsets)])
    # the valve's attributes (zfwarp.structure.leaflets): layers, grid, kinds, directions, the loaded state
    return StructureModel(
        points_cm=cat("points"), link_ends=cat("link_ends", True), link_law=cat("link_law"),
        link_rest_length_cm=cat("link_rest"), link_kappa_dyn=cat("link_kappa"), link_eta=cat("link_eta"),
        target_point=cat("target_point", True), target_stiffness_dyn_cm=cat("target_stiffness"),
        target_position_cm=cat("points")[cat("target_point", True)],
        point_data={"layer": cat("layer"), "jk": cat("jk"), "fixed": cat("fixed"),
                    "kind": np.concatenate([np.full(len(p.points), kind) for p, kind in zip(parts, kinds)])},
        link_data={"direction": cat("link_direction")},
        arrays={"loaded_points_cm": x_loaded, "loaded_jk": mesh.jk})


def _record_summary(record: SolveRecord) -> dict:
    return {"pressures_dyn_cm2": record.pressures, "residual_histories": record.histories,
            "line_search_halvings": record.line_search_halvings}


def free_edge_residual(built: ValveBuild) -> float:
    """||F||_2 (dyn) of the single-layer open valve once its free edge is let go: what the FSI starts from."""
    mesh, law = built.mesh, built.law
    use = law.has_law
    net = Network(mesh.n_points, ~mesh.fixed, law.links[use],
                  ExponentialLaw(law.kappa[use], law.rest[use], law.eta[use]), mesh.pressure_stencil(~mesh.fixed))
    return float(np.linalg.norm(net.residual(built.x_open, 0.0)))


def summarize(built: ValveBuild, valve: ValveConfig, times: dict) -> dict:
    mean = StressEstimate.mean
    est, loaded, opened = built.estimate, built.records["loaded"], built.records["open"]
    summary = {
        "n_circumferential": built.mesh.n, "n_radial": built.mesh.k_max,
        "free_edge_length_um": free_edge_length(built.mesh, built.law) * 1e4,
        "leaflet_height_um": leaflet_height(built.mesh, built.law) * 1e4,
        "mean_tangent_modulus_circ": mean(est.modulus_circ),
        "mean_tangent_modulus_radial": mean(est.modulus_radial),
        "mean_stress_circ": mean(est.stress_circ),
        "mean_stress_radial": mean(est.stress_radial),
        "residual_loaded": loaded.final_residual, "residual_open": opened.final_residual,
        "residual_open_free_edge": free_edge_residual(built),
        "newton_iterations_loaded": loaded.iterations, "newton_iterations_open": opened.iterations,
        "n_points": built.model.n_points, "n_links": built.model.n_links, "n_targets": built.model.n_targets,
        "n_leaflet_points": int((built.model.point_kind == KIND_LEAFLET).sum()),
        "n_tube_points": int((built.model.point_kind == KIND_TUBE).sum()),
        "stage_times_s": times, "build_time_s": round(sum(times.values()), 3),
        "solves": {"loaded": _record_summary(loaded), "open": _record_summary(opened)},
        "reference_paper": PAPER, "reference_authors_code": AUTHORS_CODE.get(built.mesh.n, {}),
    }
    return summary
