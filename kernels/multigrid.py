"""A geometric multigrid V-cycle as the preconditioner of the pressure CG (``kernels/cg.py``).

Levels: the fine cells (level 0, the operator of ``cg.coded_stencil``) and coarser grids made by
aggregating 2 x 2 x 2 cells (a last aggregate of an odd-sized axis has one cell along it). A coarse
level's operator is stored as face weights to the + neighbour (``wx``, ``wy``, ``wz``), its full
diagonal ``diag``, its Dirichlet (lumen) part ``dirichlet`` and the Jacobi factor ``smooth`` =
omega / diag (0 where the diagonal is 0: an aggregate of solid cells only, which then never
changes). Transfers are piecewise constant: the restriction sums the children, the prolongation
copies the parent to each child (its transpose), so that the V-cycle is symmetric. The coarsest
level is solved by a dense (pseudo-)inverse.

One V-cycle, z = M r, with one damped Jacobi sweep before and after each coarse correction:

    level 0:  z1 = omega D^-1 r                  fused into the CG kernel that updates r
              r1 = R (r - A z1)                  mg_restrict_fine (with z1' = omega D1^-1 r1)
    level l:  r_{l+1} = R (r_l - A_l z_l)        mg_restrict
    coarsest: u = A^+ r                          mg_dense (a block a row)
    level l:  v = z_l + P u_{l+1};  u_l = v + omega D_l^-1 (r_l - A_l v)    mg_prolong_smooth
    level 0:  the same with the codes, writing z and s[RZ_NEW] += r.z      mg_prolong_smooth_fine

The prolongation is folded into the post-smoothing sweep (v is formed where it is read), so a level
costs two passes. Every kernel reads its neighbours from arrays that it does not write.
"""

from typing import Any

import warp as wp

from .overloads import declare_real_overloads
from .cg import (
    BB,
    PAP,
    RR,
    RZ,
    RZ_NEW,
    CellLoop,
    advance_cell,
    block_add,
    coded_diagonal,
    coded_stencil,
    jacobi_divisor,
    ratio_or_zero,
)
from .mac import flat


@wp.func
def fine_jacobi(rc: Any, bits: int, omega: Any):
    """omega rc / D at a fine cell; 0 at a solid cell (code 0), which keeps z out of the solid."""
    zc = type(rc)(0.0)
    if bits != 0:
        zc = omega * rc / type(rc)(jacobi_divisor(bits))
    return zc


@wp.func
def parent_steps(i: int, j: int, k: int, nc: wp.vec3i):
    """The flat offsets from a cell's parent to the parents of its six neighbours (-x, +x, -y, +y,
    -z, +z): 0 when the neighbour is in the same aggregate (spares an index computation each)."""
    sic = nc[1] * nc[2]
    sjc = nc[2]
    return (sic * (1 - (i & 1)), sic * (i & 1), sjc * (1 - (j & 1)), sjc * (j & 1), 1 - (k & 1), k & 1)


@wp.kernel
def mg_cg_start(b: wp.array(dtype=Any), x: wp.array(dtype=Any), r: wp.array(dtype=Any), z: wp.array(dtype=Any),
                loop: CellLoop, s: wp.array(dtype=wp.float64), omega: Any):
    """r = b - A x, the first pre-smoothing z = omega D^-1 r; s[RR] += r.r, s[BB] += b.b."""
    t = wp.tid()
    rr = wp.float64(0.0)
    bb = wp.float64(0.0)
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            bits = int(loop.code[c])
            rc = b[c] - coded_stencil(x, c, bits, loop)
            r[c] = rc
            z[c] = fine_jacobi(rc, bits, omega)
            rr += wp.float64(rc) * wp.float64(rc)
            bb += wp.float64(b[c]) * wp.float64(b[c])
    block_add(s, RR, rr)
    block_add(s, BB, bb)


@wp.kernel
def mg_cg_update(x: wp.array(dtype=Any), r: wp.array(dtype=Any), p: wp.array(dtype=Any), ap: wp.array(dtype=Any),
                 z: wp.array(dtype=Any), loop: CellLoop, s: wp.array(dtype=wp.float64), omega: Any):
    """K2 of cg.py without r.D^-1 r, plus the V-cycle's first sweep: x += a p, r -= a Ap,
    z = omega D^-1 r; s[RR] += r.r."""
    t = wp.tid()
    rr = wp.float64(0.0)
    alpha = ratio_or_zero(s[RZ], s[PAP])
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            rc = advance_cell(x, r, p, ap, c, alpha)
            z[c] = fine_jacobi(rc, int(loop.code[c]), omega)
            rr += wp.float64(rc) * wp.float64(rc)
    block_add(s, RR, rr)


@wp.kernel
def mg_presmooth(r: wp.array(dtype=Any), z: wp.array(dtype=Any), loop: CellLoop, omega: Any):
    """z = omega D^-1 r alone: the first sweep of a V-cycle applied outside the CG."""
    c = wp.tid()
    z[c] = fine_jacobi(r[c], int(loop.code[c]), omega)


@wp.kernel
def mg_cg_direction(z: wp.array(dtype=Any), p: wp.array(dtype=Any), loop: CellLoop, s: wp.array(dtype=wp.float64)):
    """K3 with the V-cycle's z: p = z + b p, b = rz_new / rz."""
    t = wp.tid()
    if t == 0:
        s[PAP] = wp.float64(0.0)
    beta = ratio_or_zero(s[RZ_NEW], s[RZ])
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            zc = z[c]
            p[c] = zc + type(zc)(beta) * p[c]


@wp.kernel
def mg_restrict_fine(r: wp.array(dtype=Any), z: wp.array(dtype=Any), loop: CellLoop, n: wp.vec3i, nc: wp.vec3i,
                     rhs_c: wp.array(dtype=Any), pre_c: wp.array(dtype=Any), smooth_c: wp.array(dtype=Any)):
    """Level 1's right-hand side, the fine residual summed over each aggregate, and its first
    sweep pre_c = omega D1^-1 rhs_c (one thread per coarse cell, so that the sum is deterministic).

    Summed over an aggregate, the terms of A z on the faces inside it cancel in pairs, so only
    the faces that leave it are evaluated (the low-side face of an even child, the high-side face
    of an odd one) with the lumen terms: 3 differences a child instead of a 7-point stencil."""
    ci, cj, ck = wp.tid()
    cc = flat(ci, cj, ck, nc)
    weight = smooth_c[cc]
    total = type(weight)(0.0)
    for di in range(2):
        for dj in range(2):
            for dk in range(2):
                i = 2 * ci + di
                j = 2 * cj + dj
                k = 2 * ck + dk
                if i < n[0] and j < n[1] and k < n[2]:
                    c = flat(i, j, k, n)
                    bits = int(loop.code[c])
                    if bits != 0:
                        zc = z[c]
                        az = type(zc)(2 * (((bits >> 6) & 1) + ((bits >> 7) & 1))) * zc
                        if di == 0:
                            if bits & 1:
                                az = az + (zc - z[c - loop.stride_i])
                        elif bits & 2:
                            az = az + (zc - z[c + loop.stride_i])
                        if dj == 0:
                            if bits & 4:
                                az = az + (zc - z[c - loop.stride_j])
                        elif bits & 8:
                            az = az + (zc - z[c + loop.stride_j])
                        if dk == 0:
                            if bits & 16:
                                az = az + (zc - z[c - 1])
                        elif bits & 32:
                            az = az + (zc - z[c + 1])
                        total += r[c] - az
    rhs_c[cc] = total
    pre_c[cc] = weight * total


@wp.kernel
def mg_restrict(rhs: wp.array(dtype=Any), pre: wp.array(dtype=Any), n: wp.vec3i, wx: wp.array(dtype=Any),
                wy: wp.array(dtype=Any), wz: wp.array(dtype=Any), dirichlet: wp.array(dtype=Any), nc: wp.vec3i,
                rhs_c: wp.array(dtype=Any), pre_c: wp.array(dtype=Any), smooth_c: wp.array(dtype=Any)):
    """The next level's right-hand side R (rhs - A_l pre) and its first sweep. As in
    ``mg_restrict_fine``, the faces inside an aggregate cancel in the sum (the diagonal is the sum of
    the face weights and the Dirichlet term), so a child evaluates the faces that leave it and its
    Dirichlet term: 9 loads instead of the 15 of a full stencil."""
    ci, cj, ck = wp.tid()
    cc = flat(ci, cj, ck, nc)
    weight = smooth_c[cc]
    total = type(weight)(0.0)
    si = n[1] * n[2]
    sj = n[2]
    for di in range(2):
        for dj in range(2):
            for dk in range(2):
                i = 2 * ci + di
                j = 2 * cj + dj
                k = 2 * ck + dk
                if i < n[0] and j < n[1] and k < n[2]:
                    c = flat(i, j, k, n)
                    pc = pre[c]
                    av = dirichlet[c] * pc
                    if di == 0:
                        if i > 0:
                            av = av + wx[c - si] * (pc - pre[c - si])
                    elif i < n[0] - 1:
                        av = av + wx[c] * (pc - pre[c + si])
                    if dj == 0:
                        if j > 0:
                            av = av + wy[c - sj] * (pc - pre[c - sj])
                    elif j < n[1] - 1:
                        av = av + wy[c] * (pc - pre[c + sj])
                    if dk == 0:
                        if k > 0:
                            av = av + wz[c - 1] * (pc - pre[c - 1])
                    elif k < n[2] - 1:
                        av = av + wz[c] * (pc - pre[c + 1])
                    total += rhs[c] - av
    rhs_c[cc] = total
    pre_c[cc] = weight * total


@wp.kernel
def mg_dense(inverse: wp.array2d(dtype=Any), rhs: wp.array(dtype=Any), out: wp.array(dtype=Any)):
    """out = inverse rhs on the coarsest level; one block per row (launched tiled), each thread a
    strided part of the row, summed in the block (one thread a row is a chain of dependent loads:
    docs/performance.md). On the CPU a block is one thread, which takes the whole row, unless Warp's
    cooperative CPU blocks are on (the test that checks the block sum turns them on)."""
    row, lane = wp.tid()
    total = type(rhs[0])(0.0)
    for col in range(lane, rhs.shape[0], wp.block_dim()):
        total += inverse[row, col] * rhs[col]
    wp.tile_store(out, wp.tile_sum(wp.tile(total)), offset=row)


DENSE_ROWS_CPU = wp.constant(8)


@wp.kernel
def mg_dense_rows(inverse: wp.array2d(dtype=Any), rhs: wp.array(dtype=Any), out: wp.array(dtype=Any)):
    """``mg_dense`` on the CPU (whose one lane a row sums the columns in order): one thread for
    DENSE_ROWS_CPU rows, each summed in that order, all in step (independent chains of additions
    instead of one). The inverse is symmetric to the last bit, so a column's entries of the rows,
    inverse[col, first ..], are read where they lie side by side."""
    first = wp.tid() * DENSE_ROWS_CPU
    n = rhs.shape[0]
    if first + DENSE_ROWS_CPU <= n:
        total = wp.vector(length=DENSE_ROWS_CPU, dtype=rhs.dtype)
        for col in range(n):
            x = rhs[col]
            for m in range(DENSE_ROWS_CPU):
                total[m] = total[m] + inverse[col, first + m] * x
        for m in range(DENSE_ROWS_CPU):
            out[first + m] = total[m]
    else:
        for row in range(first, n):
            tail = rhs.dtype(0.0)
            for col in range(n):
                tail = tail + inverse[col, row] * rhs[col]
            out[row] = tail


@wp.kernel
def mg_prolong_smooth(rhs: wp.array(dtype=Any), pre: wp.array(dtype=Any), up_c: wp.array(dtype=Any), n: wp.vec3i,
                      nc: wp.vec3i, wx: wp.array(dtype=Any), wy: wp.array(dtype=Any), wz: wp.array(dtype=Any),
                      diag: wp.array(dtype=Any), smooth: wp.array(dtype=Any), up: wp.array(dtype=Any)):
    """up = v + omega D^-1 (rhs - A_l v) with v = pre + P up_c, formed where it is read."""
    i, j, k = wp.tid()
    si = n[1] * n[2]
    sj = n[2]
    c = flat(i, j, k, n)
    pc = flat(i >> 1, j >> 1, k >> 1, nc)
    step = parent_steps(i, j, k, nc)
    v = pre[c] + up_c[pc]
    av = diag[c] * v
    if i > 0:
        av = av - wx[c - si] * (pre[c - si] + up_c[pc - step[0]])
    if i < n[0] - 1:
        av = av - wx[c] * (pre[c + si] + up_c[pc + step[1]])
    if j > 0:
        av = av - wy[c - sj] * (pre[c - sj] + up_c[pc - step[2]])
    if j < n[1] - 1:
        av = av - wy[c] * (pre[c + sj] + up_c[pc + step[3]])
    if k > 0:
        av = av - wz[c - 1] * (pre[c - 1] + up_c[pc - step[4]])
    if k < n[2] - 1:
        av = av - wz[c] * (pre[c + 1] + up_c[pc + step[5]])
    up[c] = v + smooth[c] * (rhs[c] - av)


@wp.kernel
def mg_prolong_smooth_fine(r: wp.array(dtype=Any), pre: wp.array(dtype=Any), up_c: wp.array(dtype=Any),
                           loop: CellLoop, n: wp.vec3i, nc: wp.vec3i, z: wp.array(dtype=Any),
                           s: wp.array(dtype=wp.float64), omega: Any):
    """The V-cycle's last sweep on the fine cells: z = v + omega D^-1 (r - A v), v = pre + P up_c
    (0 in solid cells); s[RZ_NEW] += r.z. Flat cells in the CG's grid-stride order, so that the
    reduction runs over full blocks; (i, j, k), for the parent index only, is divided out of the
    first cell and then stepped by ``loop.thread_step`` with carries (two integer divisions a cell
    before)."""
    t = wp.tid()
    rz = wp.float64(0.0)
    # truncating "/" (t >= 0): "//" adds a remainder, a second division, on CUDA
    i = t / loop.stride_i
    rest = t - i * loop.stride_i
    j = rest / loop.stride_j
    k = rest - j * loop.stride_j
    for it in range(loop.per_thread):
        c = t + it * loop.threads
        if c < loop.size:
            bits = int(loop.code[c])
            rc = r[c]
            zc = type(rc)(0.0)
            if bits != 0:
                pc = flat(i >> 1, j >> 1, k >> 1, nc)
                step = parent_steps(i, j, k, nc)
                si = loop.stride_i
                sj = loop.stride_j
                v = pre[c] + up_c[pc]
                av = type(rc)(coded_diagonal(bits)) * v
                if bits & 1:
                    av = av - (pre[c - si] + up_c[pc - step[0]])
                if bits & 2:
                    av = av - (pre[c + si] + up_c[pc + step[1]])
                if bits & 4:
                    av = av - (pre[c - sj] + up_c[pc - step[2]])
                if bits & 8:
                    av = av - (pre[c + sj] + up_c[pc + step[3]])
                if bits & 16:
                    av = av - (pre[c - 1] + up_c[pc - step[4]])
                if bits & 32:
                    av = av - (pre[c + 1] + up_c[pc + step[5]])
                zc = v + fine_jacobi(rc - av, bits, omega)
            z[c] = zc
            rz += wp.float64(rc) * wp.float64(zc)
        k += loop.thread_step[2]
        if k >= n[2]:
            k -= n[2]
            j += 1
        j += loop.thread_step[1]
        if j >= n[1]:
            j -= n[1]
            i += 1
        i += loop.thread_step[0]
    block_add(s, RZ_NEW, rz)


declare_real_overloads(mg_cg_start, mg_cg_update, mg_presmooth, mg_cg_direction, mg_restrict_fine, mg_restrict,
                       mg_dense, mg_dense_rows, mg_prolong_smooth, mg_prolong_smooth_fine)
