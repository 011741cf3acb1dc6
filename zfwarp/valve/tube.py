"""The Lagrangian test chamber: a cylinder of radius r around the valve, with an
inlet flow extender, linear springs in r, theta and z, and every point a target."""

from __future__ import annotations

import math

import numpy as np

from zfwarp.structure.leaflets import DIRECTION_TUBE
from zfwarp.structure.model import LAW_LINEAR
from zfwarp.valve.config import TubeConfig, ValveConfig
from zfwarp.valve.layers import Parts


def tube_radius(cfg: TubeConfig, valve: ValveConfig, z: np.ndarray) -> np.ndarray:
    """r, plus the extender's extra radius blended back to 0 by a cosine over its length."""
    length = cfg.extender_length_um * 1e-4
    extra = cfg.extender_extra_radius_um * 1e-4
    inside = z <= cfg.z_min_cm + length
    blend = 0.5 * (np.cos(math.pi * (z - cfg.z_min_cm) / max(length, 1e-300)) + 1.0)
    return valve.radius_cm + np.where(inside, extra * blend, 0.0)


def build_tube(cfg: TubeConfig, valve: ValveConfig) -> Parts:
    ds = valve.ds_cm
    n_theta, n_r = valve.n_circumferential, cfg.n_wall_layers
    n_z = math.ceil((cfg.z_max_cm - cfg.z_min_cm) / ds - 1e-9)
    theta = 2 * math.pi * np.arange(n_theta) / n_theta
    z = cfg.z_min_cm + ds * np.arange(n_z)
    zz, rr, tt = np.meshgrid(z, np.arange(n_r), theta, indexing="ij")     # index (z, r, theta)
    radius = tube_radius(cfg, valve, zz) + rr * ds
    points = np.stack([radius * np.cos(tt), radius * np.sin(tt), zz], axis=-1).reshape(-1, 3)
    index = np.arange(points.shape[0]).reshape(n_z, n_r, n_theta)
    ends = np.concatenate([
        np.stack([index.ravel(), np.roll(index, -1, axis=2).ravel()], axis=1),
        np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], axis=1),
        np.stack([index[:-1].ravel(), index[1:].ravel()], axis=1),
    ])
    rest = np.linalg.norm(points[ends[:, 1]] - points[ends[:, 0]], axis=1)
    n_links, n = len(ends), len(points)
    k_rel = cfg.spring_k_rel_dyn * (valve.stiffness_reference_n / valve.n_circumferential) / valve.n_layers
    k_target = cfg.target_stiffness_dyn_cm * valve.stiffness_scale / valve.n_layers
    return Parts(points=points, layer=np.full(n, -1), jk=np.full((n, 2), -1), fixed=np.zeros(n, bool),
                 link_ends=ends, link_law=np.full(n_links, LAW_LINEAR), link_rest=rest,
                 link_kappa=np.full(n_links, k_rel), link_eta=np.zeros(n_links),
                 link_direction=np.full(n_links, DIRECTION_TUBE),
                 target_point=np.arange(n), target_stiffness=np.full(n, k_target))
