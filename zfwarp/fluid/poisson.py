"""The pressure Poisson solve: preconditioned conjugate gradients on the MAC cells.

The operator A (h^2-scaled negative Laplacian with the lumen faces as Dirichlet boundaries, walls
as Neumann) and the fused CG iteration are Warp kernels (``zfwarp.kernels.cg``; the right-hand side
in ``zfwarp.kernels.projection``). Warp's own ``warp.optim.linear.cg`` was measured first: on the CPU
its dot products (tiled reductions) cost the same whatever the size, far more an iteration than
these fused kernels on a small grid (docs/fluid.md).

Convergence: ||r||_2 <= rtol ||b||_2, checked every ``check_every`` iterations (the iteration
count is therefore a multiple of it) by a one-thread kernel (``cg_check``) that sets the loop's
condition on the device. The loop is ``wp.capture_while``: inside a captured step it is a
conditional graph node and the solve never waits for the host; launched alone, it reads the
condition once a block (on CUDA a block of ``check_every`` iterations is itself a CUDA graph).
Each solve appends its iterations, r.r and b.b to a device log, which ``finish`` reads: every
solve's iteration count and relative residual are kept, and a non-finite residual or the cap
reached is a SolverError there.

Preconditioners: "jacobi" (the diagonal, fused into the three CG kernels) or "multigrid" (one
V-cycle of ``zfwarp.fluid.multigrid`` an iteration: 14-16 iterations for a cold solve of the coarse
or fine scene instead of 362 and 735, each iteration 2 x levels + 2 launches instead of 3 and about
19 fine-grid array passes instead of 11; docs/performance.md, the multigrid preconditioner).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from zfwarp.config.device import DeviceReadback
from zfwarp.config.errors import ConfigError, SolverError
from zfwarp.fluid.grid import Grid
from zfwarp.fluid.multigrid import MultigridPreconditioner
from zfwarp.kernels import arrays, cg
from zfwarp.kernels import multigrid as mg
from zfwarp.kernels.mac import FLUID

# The smallest relative residual float32 CG reaches reliably on these systems.
FLOAT32_RTOL_FLOOR = 1e-6
# Cells each CUDA thread of the CG kernels handles: the fastest of 1, 2, 4 and 8 on the fine grid
# (docs/performance.md, the fused CG kernels).
DEFAULT_CELLS_PER_THREAD_CUDA = 8
# On the CPU (2 cores, 32 x 32 x 64 float32, docs/performance.md) every count above 1 was
# faster than 1 in three runs (fewer block reductions); 4 sits in the middle of them.
DEFAULT_CELLS_PER_THREAD_CPU = 4
# Iterations between convergence checks on CUDA. Jacobi needs hundreds, so 10 costs little. A
# multigrid solve takes 5-20 iterations, each about ten times a check's cost (a graph launch and a
# read-back; docs/performance.md): every 2 runs half an iteration too many on average, every 4 one
# and a half, which outweighs the checks saved.
DEFAULT_CHECK_EVERY_CUDA = {"jacobi": 10, "multigrid": 2}
PRECONDITIONERS = ("jacobi", "multigrid")


class PressureSolver:
    """Solves A solution = rhs for flat cell arrays, warm-started from the current ``solution``."""

    def __init__(self, grid: Grid, lumen_lo: wp.array, lumen_hi: wp.array, real, device: str,
                 rtol: float = 1e-8, max_iterations: int = 1000, check_every: int = 0,
                 singular: bool = False, cells_per_thread: int = 0, extrapolate: bool = False,
                 flags: wp.array | None = None, preconditioner: str = "jacobi"):
        """``flags``: the cells' FLUID / NEAR_SOLID flags (kernels/mac.py); None: every cell is fluid.
        ``preconditioner``: "jacobi" or "multigrid"."""
        if preconditioner not in PRECONDITIONERS:
            raise ConfigError(f"[pressure_solver] preconditioner = {preconditioner!r}: expected one of "
                              f"{', '.join(PRECONDITIONERS)}")
        if real == wp.float32 and rtol < FLOAT32_RTOL_FLOOR:
            raise ConfigError(f"[pressure_solver] rtol = {rtol:g}: float32 CG cannot reach below "
                              f"{FLOAT32_RTOL_FLOOR:g}; raise rtol or use precision = 'float64'")
        self.grid = grid
        self.real = real
        self.device = device
        self.is_cuda = wp.get_device(device).is_cuda
        self.n = wp.vec3i(*grid.shape)
        self.lumen_lo = lumen_lo
        self.lumen_hi = lumen_hi
        self.singular = singular
        self.rtol = rtol
        self.max_iterations = max_iterations
        self.preconditioner = preconditioner
        self.check_every = check_every if check_every > 0 else (
            DEFAULT_CHECK_EVERY_CUDA[preconditioner] if self.is_cuda else 1)
        self.size = grid.n_cells
        vector = lambda: wp.zeros(self.size, dtype=real, device=device)  # noqa: E731
        self.rhs = vector()
        self.solution = vector()
        # Warm start by extrapolation: the pressure is smooth in time, so 2 p^n - p^(n-1) starts the
        # solve closer than p^n does (fewer iterations for the same rtol; docs/performance.md).
        self.previous = vector() if extrapolate else None
        self.solves = 0
        self._r, self._p, self._ap = vector(), vector(), vector()
        self._s = wp.zeros(cg.N_SLOTS, dtype=wp.float64, device=device)
        self._codes = wp.zeros(self.size, dtype=wp.uint8, device=device)
        self._more = wp.zeros(1, dtype=wp.int32, device=device)
        self._trivial = wp.zeros(1, dtype=wp.int32, device=device)
        self._check = wp.launch(cg.cg_check, dim=1, device=device, record_cmd=True,
                                inputs=[self._s, wp.float64(rtol * rtol), max_iterations, 0, self._more, self._trivial])
        if flags is None:
            flags = wp.full(grid.shape, FLUID, dtype=wp.uint8, device=device)
        wp.launch(cg.cell_codes, dim=grid.shape, device=device, inputs=[self.n, lumen_lo, lumen_hi, flags, self._codes])
        self.multigrid = None
        if preconditioner == "multigrid":
            self.multigrid = MultigridPreconditioner(grid.shape, self._codes, real, device)
            self._z = vector()
        self.set_cells_per_thread(cells_per_thread or (DEFAULT_CELLS_PER_THREAD_CUDA if self.is_cuda
                                                        else DEFAULT_CELLS_PER_THREAD_CPU))
        self.iterations: list[int] = []
        self.residuals: list[float] = []
        self.set_log_capacity(1)

    def set_log_capacity(self, solves: int) -> None:
        """How many solves may be enqueued between two ``finish`` calls (the solve log's rows)."""
        self._log = wp.zeros((max(1, solves) + 1, 3), dtype=wp.float64, device=self.device)  # row 0: the count
        self._log_values = DeviceReadback(self._log)
        self._log_launch = wp.launch(cg.cg_log, dim=1, inputs=[self._s, self._log],
                                     device=self.device, record_cmd=True)

    def checkpoint_arrays(self) -> dict[str, wp.array]:
        """The device arrays a restart restores besides ``solution`` (the fluid's pressure): the
        solution before it, which the extrapolated warm start reads (with the counter ``solves``)."""
        return {} if self.previous is None else {"previous": self.previous}

    def set_cells_per_thread(self, count: int) -> None:
        """Record the CG launches with each thread handling ``count`` cells."""
        self.cells_per_thread = count
        loop = cg.CellLoop()
        loop.code = self._codes
        loop.stride_i, loop.stride_j = self.grid.shape[1] * self.grid.shape[2], self.grid.shape[2]
        loop.size, loop.per_thread = self.size, count
        loop.threads = -(-(-(-self.size // count)) // cg.BLOCK) * cg.BLOCK
        ny, nz = self.grid.shape[1:]
        loop.thread_step = wp.vec3i(loop.threads // (ny * nz), loop.threads // nz % ny, loop.threads % nz)
        record = lambda kernel, vectors, *scalars: wp.launch(  # noqa: E731
            kernel, dim=loop.threads, block_dim=cg.BLOCK, device=self.device,
            inputs=vectors + [loop, self._s, *scalars], record_cmd=True)
        if self.multigrid is None:
            self._start = [record(cg.cg_start, [self.rhs, self.solution, self._r, self._p])]
            self._iteration = [record(cg.cg_apply, [self._p, self._ap]),
                               record(cg.cg_update, [self.solution, self._r, self._p, self._ap]),
                               record(cg.cg_direction, [self._r, self._p])]
        else:
            # the V-cycle's first sweep rides in the kernels that update r; r.z comes from its last
            omega, pre = self.multigrid.omega, self.multigrid.pre0
            vcycle = self.multigrid.record(loop, self._r, self._z, self._s)
            self._start = [record(mg.mg_cg_start, [self.rhs, self.solution, self._r, pre], omega), *vcycle]
            self._iteration = [record(cg.cg_apply, [self._p, self._ap]),
                               record(mg.mg_cg_update, [self.solution, self._r, self._p, self._ap, pre], omega),
                               *vcycle,
                               record(mg.mg_cg_direction, [self._z, self._p])]
        self._graph = None
        self._loop = loop

    def apply(self, x: wp.array, out: wp.array) -> None:
        """out = A x (flat cell arrays): the operator the CG solves with."""
        wp.launch(cg.pressure_apply, dim=self.size, device=self.device, inputs=[x, out, self._loop])

    def precondition(self, r: wp.array, z: wp.array) -> None:
        """z = M^-1 r (flat cell arrays) with the solver's preconditioner, outside a solve."""
        if self.multigrid is None:
            raise ValueError("precondition: only the multigrid preconditioner is a separate operation")
        self.multigrid.apply(self._loop, r, z)

    def _iterate(self, count: int) -> None:
        for _ in range(count):
            for cmd in self._iteration:
                cmd.launch()
        self._check.set_param_by_name("add_iterations", count)
        self._check.launch()

    def _iterate_block(self) -> None:
        """``check_every`` iterations and the check: replayed from a CUDA graph on the GPU (inside a
        capture of a whole step they are launched into that graph instead)."""
        device = wp.get_device(self.device)
        if not self.is_cuda or device.is_capturing:
            self._iterate(self.check_every)
            return
        if self._graph is None:
            with wp.ScopedCapture(device=self.device) as capture:
                self._iterate(self.check_every)
            self._graph = capture.graph
        wp.capture_launch(self._graph)

    def enqueue(self) -> None:
        """The device work of a solve, in place: no host synchronisation, so that it can be captured
        in a graph. The loop over blocks of ``check_every`` iterations runs while ``cg_check`` says
        so (``wp.capture_while``: on the device inside a graph, else by reading one int a block).
        ``finish`` reads the outcome."""
        if self.singular:
            self._remove_mean(self.rhs)
        if self.previous is not None:
            if self.solves == 0:
                wp.copy(self.previous, self.solution)
            wp.launch(arrays.extrapolate, dim=self.size, device=self.device, inputs=[self.solution, self.previous])
        self._s.zero_()
        for cmd in self._start:
            cmd.launch()
        if self.multigrid is not None:
            wp.copy(self._p, self._z)
        self._check.set_param_by_name("add_iterations", 0)
        self._check.launch()
        wp.capture_while(self._more, self._iterate_block)
        wp.capture_if(self._trivial, self.solution.zero_)  # b = 0: the answer is 0, whatever the start
        if self.singular:
            self._remove_mean(self.solution)
        self._log_launch.launch()

    def finish(self) -> int:
        """Read the outcome of every solve enqueued since the last call, keep each one's iterations
        and relative residual, and return the last one's iterations. A residual that is not finite,
        or the iteration cap reached above rtol, is a SolverError."""
        log = self._log_values.read()  # the count and the rows in one read-back
        count = int(log[0, 0])
        if count > log.shape[0] - 1:
            raise RuntimeError(f"pressure solver: {count} solves between two reads, more than the log's "
                               f"{log.shape[0] - 1} (set_log_capacity)")
        self._log_values.clear()
        for iterations, rr, bb in log[1:count + 1].tolist():
            iterations = int(iterations)
            if not (math.isfinite(rr) and math.isfinite(bb)):
                raise SolverError(f"pressure solve: the residual is not finite after {iterations} CG iterations "
                                  "(the velocity field is no longer finite; try a smaller dt)")
            relative = 0.0 if bb == 0.0 else math.sqrt(rr / bb)  # b = 0: the solution was set to 0
            if bb != 0.0 and rr > (self.rtol * self.rtol) * bb:  # cg_check's test, the same float64 operations
                raise SolverError(
                    f"pressure solve: CG reached the cap of {self.max_iterations} iterations at relative "
                    f"residual {relative:.3e} > rtol {self.rtol:.1e}; raise [pressure_solver] max_iterations "
                    "or rtol")
            self.iterations.append(iterations)
            self.residuals.append(relative)
        return self.iterations[-1] if count else 0

    def discard_unread(self) -> None:
        """Forget the solves enqueued since the last ``finish`` (a restored state replaces them)."""
        self._log_values.clear()

    def solve(self) -> int:
        """Solve in place; returns the number of CG iterations."""
        self.enqueue()
        self.solves += 1
        return self.finish()

    def _remove_mean(self, x: wp.array) -> None:
        mean = float(np.mean(x.numpy(), dtype=np.float64))
        wp.launch(arrays.add_scalar, dim=x.shape[0], inputs=[x, self.real(-mean)], device=self.device)
