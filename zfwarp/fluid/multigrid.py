"""The levels of the multigrid V-cycle that preconditions the pressure CG (kernels/multigrid.py).

Built once on the host from the fine cells' stencil codes (float64 numpy), then held on the device;
a V-cycle is a fixed sequence of recorded launches with no host synchronisation, so that the CG
blocks that contain it can still be captured as CUDA graphs.

Coarse operators: piecewise-constant aggregation of 2 x 2 x 2 cells. The Galerkin product P^T A P
of that prolongation sums the fine face conductances between two aggregates into their coarse face
weight and the Dirichlet (lumen) terms of an aggregate into its diagonal, so solid cells, lumen
faces and walls carry over whatever their shape. It is about twice too stiff for smooth errors
(a piecewise-constant P puts the whole jump of a smooth error on one face in two), so every level
is scaled by ``COARSE_SCALE``: 0.5 undoes the factor exactly on a uniform grid, and a little more
(the over-correction of aggregation multigrid) converged faster in the tests below.

The preconditioner is symmetric positive definite for any coarse scale > 0 as long as the Jacobi
sweep converges, i.e. omega < 1 (every row's off-diagonal sum is at most its diagonal, so
lambda_max(D^-1 A) <= 2): M^-1 = S' + (I - S A) P M_c^-1 P^T (I - A S) with S = omega D^-1 and
S' = 2 S - S A S positive definite, and M_c^-1 positive semi-definite by recursion (the coarsest
pseudo-inverse). So CG stays valid, also for the singular (all-Neumann) systems.

Measured with a numpy model of this cycle (float64, random b, rtol 1e-6, zero start), iterations:
32^3 with disc lumens, Jacobi 186, scale 0.5 / omega 0.8: 17, 0.6 / 0.9: 14; 52 x 52 x 128: 435,
21, 16; 20 x 20 x 40 with the tube as solid cells: 129, 15, 13; a closed 24^3 box: 115, 14, 13.
Two sweeps a level instead of one save 40% of the iterations but cost as many more passes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from zfwarp.kernels import cg
from zfwarp.kernels import multigrid as mg

# Coarsen until a level has at most this many cells; its dense pseudo-inverse is then one
# matrix-vector product a cycle of at most that size squared. On CUDA, where a level's launches cost
# latency more than bytes: 1024 (4 MB float32); at 512 the fine and coarse scenes had a sixth level
# (4 x 4 x 8), 1024 stops at 7 x 7 x 16 (one restriction and one prolongation fewer a V-cycle) and
# its exact solve takes 16 -> 14 (fine) and 14 -> 12 (coarse) iterations of a cold solve (random
# right-hand side, float32, rtol 1e-5). On the CPU, whose launches are one thread, the product's
# n^2 is what counts: 512 (at 1024 the product costs far more than the two launches it saves:
# docs/performance.md).
COARSEST_CELLS_CUDA = 1024
COARSEST_CELLS_CPU = 512
# Threads that share a row of the coarsest solve's product (on CUDA: one row of at most 1024 entries).
DENSE_BLOCK = 128
# Jacobi damping; below 1 the preconditioner is positive definite (module docstring).
OMEGA = 0.9
# Each coarse level is COARSE_SCALE P^T A P (module docstring).
COARSE_SCALE = 0.6


def fine_operator(codes: np.ndarray):
    """(wx, wy, wz, dirichlet): face conductances to the + neighbour and the lumen diagonal terms of
    the fine operator, from its (nx, ny, nz) stencil codes (kernels/cg.py ``cell_codes``)."""
    codes = codes.astype(np.int64)
    weights = [((codes >> bit) & 1).astype(np.float64) for bit in (1, 3, 5)]
    dirichlet = 2.0 * (((codes >> 6) & 1) + ((codes >> 7) & 1)).astype(np.float64)
    return (*weights, dirichlet)


def coarsen(wx: np.ndarray, wy: np.ndarray, wz: np.ndarray, dirichlet: np.ndarray, scale: float = COARSE_SCALE):
    """The next level's (wx, wy, wz, dirichlet): ``scale`` times the Galerkin product of
    piecewise-constant aggregation of 2 x 2 x 2 cells (an odd axis ends in a one-cell aggregate)."""
    n = dirichlet.shape
    nc = tuple((m + 1) // 2 for m in n)

    def blocks(a):  # (nc0, 2, nc1, 2, nc2, 2), zero-padded to even sizes
        padded = np.zeros(tuple(2 * m for m in nc))
        padded[:n[0], :n[1], :n[2]] = a
        return padded.reshape(nc[0], 2, nc[1], 2, nc[2], 2)

    # the faces leaving an aggregate on its + side are those of its children at the odd index
    wx_c = blocks(wx)[:, 1].sum(axis=(2, 4))
    wy_c = blocks(wy)[:, :, :, 1].sum(axis=(1, 4))
    wz_c = blocks(wz)[..., 1].sum(axis=(1, 3))
    d_c = blocks(dirichlet).sum(axis=(1, 3, 5))
    return scale * wx_c, scale * wy_c, scale * wz_c, scale * d_c


def diagonal(wx, wy, wz, dirichlet) -> np.ndarray:
    """The operator's diagonal: the weights of the six faces and the Dirichlet terms."""
    d = dirichlet + wx + wy + wz
    d[1:] += wx[:-1]
    d[:, 1:] += wy[:, :-1]
    d[:, :, 1:] += wz[:, :, :-1]
    return d


def dense_operator(wx, wy, wz, dirichlet) -> np.ndarray:
    """The level's operator as a dense matrix (flat cells in (i, j, k) order)."""
    n = dirichlet.shape
    index = np.arange(dirichlet.size).reshape(n)
    matrix = np.diag(diagonal(wx, wy, wz, dirichlet).ravel())
    for axis, w in enumerate((wx, wy, wz)):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        a, b, weight = index[tuple(lo)].ravel(), index[tuple(hi)].ravel(), w[tuple(lo)].ravel()
        matrix[a, b] -= weight
        matrix[b, a] -= weight
    return matrix


def pseudo_inverse(matrix: np.ndarray) -> np.ndarray:
    """The symmetric positive semi-definite matrix's pseudo-inverse: its null space (the constant
    of a closed box, the cells of solid aggregates) is dropped, which keeps it semi-definite."""
    values, vectors = np.linalg.eigh(matrix)
    keep = values > 1e-10 * max(values.max(), 1e-300)
    inverse = (vectors[:, keep] / values[keep]) @ vectors[:, keep].T
    return 0.5 * (inverse + inverse.T)  # symmetric to the last bit, as the V-cycle must be


@dataclass
class Level:
    """One coarse level on the device: its operator and its vectors (flat cells)."""

    shape: tuple[int, int, int]
    n: wp.vec3i
    wx: wp.array
    wy: wp.array
    wz: wp.array
    diag: wp.array
    dirichlet: wp.array   # the lumen part of the diagonal (the rest is the sum of the face weights)
    smooth: wp.array      # omega / diag, 0 where the diagonal is 0
    rhs: wp.array
    pre: wp.array         # after the pre-smoothing sweep
    up: wp.array          # after the coarse correction and the post-smoothing sweep (the coarsest: its solve)


class MultigridPreconditioner:
    """z = M r by one V-cycle. ``pre0`` holds the fine pre-smoothed z (written by the CG kernels
    that update r, ``mg_cg_start`` / ``mg_cg_update``); ``record`` gives the launches that follow."""

    def __init__(self, shape, codes: wp.array, real, device: str, omega: float = OMEGA,
                 scale: float = COARSE_SCALE, coarsest_cells: int | None = None):
        self.shape = tuple(shape)
        if coarsest_cells is None:
            coarsest_cells = COARSEST_CELLS_CUDA if wp.get_device(device).is_cuda else COARSEST_CELLS_CPU
        self.coarsest_cells = coarsest_cells
        self.real = real
        self.device = device
        self.omega = real(omega)
        self.pre0 = wp.zeros(int(np.prod(shape)), dtype=real, device=device)
        operator = fine_operator(codes.numpy().reshape(self.shape))
        np_real = np.float32 if real == wp.float32 else np.float64
        device_array = lambda a: wp.array(np.ascontiguousarray(a, dtype=np_real).ravel(), dtype=real,  # noqa: E731
                                          device=device)
        self.levels: list[Level] = []
        while not self.levels or self.levels[-1].rhs.shape[0] > coarsest_cells:
            operator = coarsen(*operator, scale=scale)
            d = diagonal(*operator)
            smooth = np.divide(omega, d, out=np.zeros_like(d), where=d > 0.0)
            size = d.size
            self.levels.append(Level(d.shape, wp.vec3i(*d.shape), *(device_array(w) for w in operator[:3]),
                                     device_array(d), device_array(operator[3]), device_array(smooth),
                                     *(wp.zeros(size, dtype=real, device=device) for _ in range(3))))
        self.inverse = wp.array(pseudo_inverse(dense_operator(*operator)).astype(np_real), dtype=real, device=device)

    @property
    def shapes(self) -> list[tuple[int, int, int]]:
        """The grid of every level, the fine one first."""
        return [self.shape] + [level.shape for level in self.levels]

    def _launches(self, loop, r: wp.array, z: wp.array, s: wp.array, record: bool) -> list:
        """The V-cycle after its first sweep: restrictions, the coarsest solve, prolongations."""
        device, levels = self.device, self.levels

        def launch(kernel, dim, inputs, **kw):
            return wp.launch(kernel, dim=dim, inputs=inputs, device=device, record_cmd=record, **kw)

        first = levels[0]
        cmds = [launch(mg.mg_restrict_fine, first.shape, [r, self.pre0, loop, wp.vec3i(*self.shape), first.n,
                                                           first.rhs, first.pre, first.smooth])]
        for fine, coarse in zip(levels, levels[1:]):
            cmds.append(launch(mg.mg_restrict, coarse.shape, [fine.rhs, fine.pre, fine.n, fine.wx, fine.wy, fine.wz,
                                                              fine.dirichlet, coarse.n, coarse.rhs, coarse.pre,
                                                              coarse.smooth]))
        last = levels[-1]
        if wp.get_device(device).is_cuda:
            cmds.append(wp.launch_tiled(mg.mg_dense, dim=[last.rhs.shape[0]], inputs=[self.inverse, last.rhs, last.up],
                                        block_dim=DENSE_BLOCK, device=device, record_cmd=record))
        else:
            cmds.append(launch(mg.mg_dense_rows, -(-last.rhs.shape[0] // mg.DENSE_ROWS_CPU),
                               [self.inverse, last.rhs, last.up]))
        for fine, coarse in zip(reversed(levels[:-1]), reversed(levels[1:])):
            cmds.append(launch(mg.mg_prolong_smooth, fine.shape, [fine.rhs, fine.pre, coarse.up, fine.n, coarse.n,
                                                                  fine.wx, fine.wy, fine.wz, fine.diag, fine.smooth,
                                                                  fine.up]))
        cmds.append(launch(mg.mg_prolong_smooth_fine, loop.threads, [r, self.pre0, first.up, loop,
                                                                     wp.vec3i(*self.shape), first.n, z, s,
                                                                     self.omega], block_dim=cg.BLOCK))
        return cmds

    def record(self, loop, r: wp.array, z: wp.array, s: wp.array) -> list:
        """Recorded launches of the V-cycle after its first sweep, from r (and ``pre0``) to z;
        the last adds r.z to s[RZ_NEW]."""
        return self._launches(loop, r, z, s, record=True)

    def apply(self, loop, r: wp.array, z: wp.array) -> None:
        """z = M r, the whole V-cycle (tests; the CG fuses the first sweep into its own kernels)."""
        wp.launch(mg.mg_presmooth, dim=r.shape[0], inputs=[r, self.pre0, loop, self.omega], device=self.device)
        scratch = wp.zeros(cg.N_SLOTS, dtype=wp.float64, device=self.device)
        self._launches(loop, r, z, scratch, record=False)
