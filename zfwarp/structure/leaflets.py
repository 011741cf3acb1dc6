"""The valve builder's attributes of a structure, and what the valve's analyses read from them.

The valve builder (``zfwarp.valve.build``) gives every point its leaflet layer (``point_layer``, -1
off the leaflets), its leaflet grid indices (``point_jk``, -1 off the grid), its kind (leaflet or
tube) and whether the construction held it (``point_fixed``); every link its direction
(``link_direction``); and the structure the closed, loaded single layer (``loaded_points_cm`` in
the grid order ``loaded_jk``). Another builder's structure has none of them: ``is_valve`` is False
for it and ``require_valve`` names, in one line, what asked for them.
"""

from __future__ import annotations

import numpy as np

from zfwarp.config.errors import ConfigError

DIRECTION_CIRC, DIRECTION_RADIAL, DIRECTION_CROSS_LAYER, DIRECTION_TUBE = 0, 1, 2, 3
KIND_LEAFLET, KIND_TUBE = 0, 1
# what every valve analysis reads
VALVE_ATTRIBUTES = ("point_layer", "point_jk", "point_kind", "link_direction")


def is_valve(structure) -> bool:
    """Whether ``structure`` (a StructureModel, or any body) has the valve builder's attributes."""
    return structure is not None and all(hasattr(structure, name) for name in VALVE_ATTRIBUTES)


def require_valve(structure, what: str) -> None:
    """A ConfigError, one line, where ``structure`` is not a valve: ``what`` needs the valve's attributes."""
    if not is_valve(structure):
        made_by = getattr(structure, "metadata", {}).get("builder")
        raise ConfigError(f"{what}: for a valve only: the structure has no leaflet layers, (j, k) grid or link "
                          f"directions (the valve builder's attributes)"
                          + (f"; it was made by the {made_by} builder" if made_by else ""))


def leaflet_layer_grid(model, layer: int) -> np.ndarray:
    """(N, K) point ids of the (j, k) grid points of one leaflet layer."""
    jk = model.point_jk
    on = (model.point_layer == layer) & (model.point_kind == KIND_LEAFLET) & (jk[:, 0] >= 0)
    if not on.any():
        raise ValueError(f"the structure has no leaflet grid points in layer {layer}")
    ids = np.flatnonzero(on)
    n, kk = jk[ids, 0].max() + 1, jk[ids, 1].max() + 1
    if len(ids) != n * kk:
        raise ValueError(f"layer {layer}: {len(ids)} grid points do not fill an {n} x {kk} grid")
    grid = np.empty((n, kk), dtype=np.int64)
    grid[jk[ids, 0], jk[ids, 1]] = ids
    return grid


def leaflet_quads(model) -> np.ndarray:
    """(q, 4) point ids: the quads of every leaflet layer's (j, k) grid, (j, k), (j + 1, k), (j + 1, k + 1),
    (j, k + 1) with j periodic around the annulus, layer by layer; N (K - 1) a layer."""
    on_grid = (model.point_kind == KIND_LEAFLET) & (model.point_jk[:, 0] >= 0)
    quads = []
    for layer in np.unique(model.point_layer[on_grid]):
        grid = leaflet_layer_grid(model, layer)
        after = np.roll(grid, -1, axis=0)
        quads.append(np.stack([grid[:, :-1], after[:, :-1], after[:, 1:], grid[:, 1:]], axis=-1).reshape(-1, 4))
    return np.concatenate(quads) if quads else np.zeros((0, 4), dtype=np.int64)


def leaflet_tissue_volume_cm3(model, thickness_cm: float) -> float:
    """Leaflet area (the quads of layer 0's (j, k) grid at the open configuration) x thickness."""
    quads = leaflet_quads(model)
    q = quads[model.point_layer[quads[:, 0]] == 0]
    x = model.points_cm
    # half the diagonals' cross product: a warped quad's area projected on its mean plane (as VTK measures it)
    area = 0.5 * np.linalg.norm(np.cross(x[q[:, 2]] - x[q[:, 0]], x[q[:, 3]] - x[q[:, 1]]), axis=1).sum()
    return float(area) * thickness_cm
