"""Volume fluxes through z planes of faces, each within a mask: the inlet's, the outlet's, one between."""

from typing import Any

import warp as wp

from .overloads import declare_real_overloads
from .mac import along


@wp.kernel
def z_plane_fluxes(w: wp.array3d(dtype=Any), planes: wp.vec3i, masks: wp.array3d(dtype=wp.int32), area: wp.float64,
                   threads: int, out: wp.array(dtype=wp.float64)):
    """out[n] += the volume flux through the z-faces of plane planes[n] where masks[n] is set, for
    n = 0, 1, 2 (float64); dim (3, threads), ``threads`` a multiple of the block size: each thread
    sums its share of a plane's faces, each block adds its threads' sums, one atomic add a block
    (instead of one a face; the measurements: docs/performance.md)."""
    n, lane = wp.tid()
    k = along(n, planes[0], planes[1], planes[2])
    ny = masks.shape[2]
    total = wp.float64(0.0)
    for e in range(lane, masks.shape[1] * ny, threads):
        if masks[n, e / ny, e % ny] != 0:
            total += wp.float64(w[e / ny, e % ny, k]) * area
    block_total = wp.tile_sum(wp.tile(total))
    if lane % wp.block_dim() == 0:
        wp.atomic_add(out, n, block_total[0])


declare_real_overloads(z_plane_fluxes)
