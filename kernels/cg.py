"""Fused Jacobi-preconditioned conjugate gradients for the MAC pressure system (``mac.pressure_*``).

Three kernels per iteration, each one pass over the cells, with the dot products reduced in the
same pass (block reductions in float64 into a small scalar array ``s``):

    K1 cg_apply:     Ap = A p;                          s[PAP] += p.Ap
    K2 cg_update:    x += a p;  r -= a Ap  (a = rz/pAp); s[RZ_NEW] += r.D^-1 r;  s[RR] += r.r
    K3 cg_direction: p = D^-1 r + b p  (b = rz_new/rz)

The step lengths are read from ``s`` inside the kernels, so an iteration needs no host round trip
and can be captured in a CUDA graph. Slot bookkeeping is done by thread 0 of a kernel that does not
read the slots it resets: K1 moves RZ_NEW to RZ and clears RZ_NEW and RR; K3 clears PAP.
z = D^-1 r is never stored (D is the neighbour count, computed in place).

Each thread handles ``per_thread`` cells, ``threads`` apart (a grid-stride loop, so that
neighbouring threads touch neighbouring cells and loads coalesce), and reduces its partial sums
once. ``threads`` is a multiple of ``BLOCK`` so that every block is full for the tile reductions;
cells past the end contribute zero.

With the multigrid preconditioner, K1 stays and K2, K3 are replaced by the variants of
``kernels/multigrid.py`` (z = M^-1 r comes from a V-cycle between them instead of D^-1 r in place).
"""

from typing import Any

import warp as wp

from .overloads import declare_real_overloads
from .mac import FLUID, lumen_faces

BLOCK = 256

# slots of the scalar array s (float64)
PAP = 0
RZ = 1
RZ_NEW = 2
RR = 3
BB = 4
ITERATIONS = 5  # iterations of the solve so far (a float64, as the other slots)
N_SLOTS = 6
# the solve log (``cg_log``): row 0 holds the count in its first column, each solve a row after it
LOG_ITERATIONS, LOG_RR, LOG_BB = 0, 1, 2


@wp.struct
class CellLoop:
    """Which cells a CG kernel's threads visit, and each cell's stencil code (``cell_codes``)."""

    code: wp.array(dtype=wp.uint8)        # per cell: which neighbours exist, which z faces are lumen
    stride_i: int                         # ny nz: the flat offset of the i-neighbour
    stride_j: int                         # nz
    size: int                             # nx ny nz
    threads: int                          # launched threads, a multiple of BLOCK
    per_thread: int                       # cells a thread handles, threads apart
    thread_step: wp.vec3i                 # threads as (i, j, k) offsets, 0 <= j < ny, 0 <= k < nz


@wp.func
def fluid_at(flags: wp.array3d(dtype=wp.uint8), i: int, j: int, k: int):
    return (int(flags[i, j, k]) & FLUID) != 0


@wp.kernel
def cell_codes(n: wp.vec3i, lumen_lo: wp.array2d(dtype=wp.int32), lumen_hi: wp.array2d(dtype=wp.int32),
               flags: wp.array3d(dtype=wp.uint8), code: wp.array(dtype=wp.uint8)):
    """Encode the pressure operator (see mac.py) per cell, so that its kernels need no (i, j, k):
    bits 0-5 the fluid neighbours i-1, i+1, j-1, j+1, k-1, k+1; bits 6, 7 lumen faces at z low
    and z high. A solid cell gets code 0: no unknown (its row is zero and stays zero).
    (Index arithmetic and boundary branches made the CG compute-bound.)"""
    i, j, k = wp.tid()
    bits = 0
    if fluid_at(flags, i, j, k):
        if i > 0 and fluid_at(flags, i - 1, j, k):
            bits = bits | 1
        if i < n[0] - 1 and fluid_at(flags, i + 1, j, k):
            bits = bits | 2
        if j > 0 and fluid_at(flags, i, j - 1, k):
            bits = bits | 4
        if j < n[1] - 1 and fluid_at(flags, i, j + 1, k):
            bits = bits | 8
        if k > 0 and fluid_at(flags, i, j, k - 1):
            bits = bits | 16
        if k < n[2] - 1 and fluid_at(flags, i, j, k + 1):
            bits = bits | 32
        lumen = lumen_faces(i, j, k, n, lumen_lo, lumen_hi)
        bits = bits | (64 * lumen[0]) | (128 * lumen[1])
    code[(i * n[1] + j) * n[2] + k] = wp.uint8(bits)


@wp.func
def coded_diagonal(bits: int):
    """The diagonal of A: one per neighbour, two per lumen face."""
    count = 0
    for b in range(6):
        count += (bits >> b) & 1
    return count + 2 * ((bits >> 6) & 1) + 2 * ((bits >> 7) & 1)


@wp.func
def jacobi_divisor(bits: int):
    """The diagonal, as the Jacobi preconditioner divides by it; 1 for a solid cell (diagonal 0),
    whose residual is always 0, so that it stays 0 without a branch or a float64 division."""
    return wp.max(coded_diagonal(bits), 1)


@wp.func
def coded_stencil(x: wp.array(dtype=Any), c: int, bits: int, loop: CellLoop):
    """(A x) at flat cell c."""
    xc = x[c]
    s = type(xc)(coded_diagonal(bits)) * xc
    if bits & 1:
        s = s - x[c - loop.stride_i]
    if bits & 2:
        s = s - x[c + loop.stride_i]
    if bits & 4:
        s = s - x[c - loop.stride_j]
    if bits & 8:
        s = s - x[c + loop.stride_j]
    if bits & 16:
        s = s - x[c - 1]
    if bits & 32:
        s = s - x[c + 1]
    return s


@wp.func
def block_add(s: wp.array(dtype=wp.float64), slot: int, value: wp.float64):
    wp.tile_atomic_add(s, wp.tile_sum(wp.tile(value)), offset=slot)


@wp.kernel
def pressure_apply(x: wp.array(dtype=Any), out: wp.array(dtype=Any), loop: CellLoop):
    """out = A x (flat cell arrays); one thread per cell."""
    c = wp.tid()
    out[c] = coded_stencil(x, c, int(loop.code[c]), loop)


@wp.kernel
def cg_start(
    b: wp.array(dtype=Any),
    x: wp.array(dtype=Any),
    r: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    loop: CellLoop,
    s: wp.array(dtype=wp.float64),
):
    """r = b - A x, p = D^-1 r; s[RZ_NEW] += r.D^-1 r, s[RR] += r.r, s[BB] += b.b (s zeroed first)."""
    t = wp.tid()
    rz = wp.float64(0.0)
    rr = wp.float64(0.0)
    bb = wp.float64(0.0)
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            bits = int(loop.code[c])
            rc = b[c] - coded_stencil(x, c, bits, loop)
            zc = rc / type(rc)(jacobi_divisor(bits))
            r[c] = rc
            p[c] = zc
            rz += wp.float64(rc) * wp.float64(zc)
            rr += wp.float64(rc) * wp.float64(rc)
            bb += wp.float64(b[c]) * wp.float64(b[c])
    block_add(s, RZ_NEW, rz)
    block_add(s, RR, rr)
    block_add(s, BB, bb)


@wp.func
def ratio_or_zero(num: wp.float64, den: wp.float64):
    """num / den, or 0 where den is not positive (a converged or empty system: no step)."""
    out = wp.float64(0.0)
    if den > wp.float64(0.0):
        out = num / den
    return out


@wp.kernel
def cg_apply(
    p: wp.array(dtype=Any),
    ap: wp.array(dtype=Any),
    loop: CellLoop,
    s: wp.array(dtype=wp.float64),
):
    """K1: Ap = A p and s[PAP] += p.Ap."""
    t = wp.tid()
    if t == 0:
        s[RZ] = s[RZ_NEW]
        s[RZ_NEW] = wp.float64(0.0)
        s[RR] = wp.float64(0.0)
    pap = wp.float64(0.0)
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            apc = coded_stencil(p, c, int(loop.code[c]), loop)
            ap[c] = apc
            pap += wp.float64(p[c]) * wp.float64(apc)
    block_add(s, PAP, pap)


@wp.func
def advance_cell(x: wp.array(dtype=Any), r: wp.array(dtype=Any), p: wp.array(dtype=Any), ap: wp.array(dtype=Any),
                 c: int, alpha: wp.float64):
    """x[c] += a p[c] and r[c] -= a Ap[c], a = alpha in the arrays' precision; returns the new r[c]."""
    a = type(x[c])(alpha)
    x[c] = x[c] + a * p[c]
    rc = r[c] - a * ap[c]
    r[c] = rc
    return rc


@wp.kernel
def cg_update(
    x: wp.array(dtype=Any),
    r: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    ap: wp.array(dtype=Any),
    loop: CellLoop,
    s: wp.array(dtype=wp.float64),
):
    """K2: x += a p, r -= a Ap with a = rz / pAp; s[RZ_NEW] += r.D^-1 r, s[RR] += r.r."""
    t = wp.tid()
    rz = wp.float64(0.0)
    rr = wp.float64(0.0)
    alpha = ratio_or_zero(s[RZ], s[PAP])
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            rc = advance_cell(x, r, p, ap, c, alpha)
            rr_c = wp.float64(rc) * wp.float64(rc)
            rr += rr_c
            rz += rr_c / wp.float64(jacobi_divisor(int(loop.code[c])))
    block_add(s, RZ_NEW, rz)
    block_add(s, RR, rr)


@wp.kernel
def cg_direction(
    r: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    loop: CellLoop,
    s: wp.array(dtype=wp.float64),
):
    """K3: p = D^-1 r + b p with b = rz_new / rz."""
    t = wp.tid()
    if t == 0:
        s[PAP] = wp.float64(0.0)
    beta = ratio_or_zero(s[RZ_NEW], s[RZ])
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            rc = r[c]
            p[c] = rc / type(rc)(jacobi_divisor(int(loop.code[c]))) + type(rc)(beta) * p[c]


@wp.kernel
def cg_check(s: wp.array(dtype=wp.float64), rtol_sq: wp.float64, max_iterations: int, add_iterations: int,
             more: wp.array(dtype=wp.int32), trivial: wp.array(dtype=wp.int32)):
    """After ``add_iterations`` iterations (0 after the start): more = 1 while the solve must go on
    (r.r > rtol^2 b.b, both finite, b != 0 and the cap not reached); trivial = 1 when b = 0.

    The solve's loop reads ``more`` on the device (``wp.capture_while``), so a solve needs no host
    round trip and a whole time step can be one CUDA graph; the host reads the outcome afterwards."""
    iterations = s[ITERATIONS] + wp.float64(add_iterations)
    s[ITERATIONS] = iterations
    rr = s[RR]
    bb = s[BB]
    go = 1
    if not (wp.isfinite(rr) and wp.isfinite(bb)):
        go = 0
    elif bb == wp.float64(0.0):
        go = 0
    elif rr <= rtol_sq * bb:
        go = 0
    elif iterations >= wp.float64(max_iterations):
        go = 0
    more[0] = go
    trivial[0] = wp.where(bb == wp.float64(0.0), 1, 0)


@wp.kernel
def cg_log(s: wp.array(dtype=wp.float64), log: wp.array2d(dtype=wp.float64)):
    """Append the finished solve's iterations, r.r and b.b to ``log`` and count it in log[0, 0] (rows
    past the end are counted, not written: the host reads the log, count and rows in one copy, before
    it fills)."""
    c = int(log[0, 0])
    if c + 1 < log.shape[0]:
        log[c + 1, LOG_ITERATIONS] = s[ITERATIONS]
        log[c + 1, LOG_RR] = s[RR]
        log[c + 1, LOG_BB] = s[BB]
    log[0, 0] = wp.float64(c + 1)


declare_real_overloads(pressure_apply, cg_start, cg_apply, cg_update, cg_direction)
