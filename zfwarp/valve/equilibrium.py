"""Static equilibrium of a link network under pressure: residual, analytic Jacobian, Newton.

The residual at every free point is

    F = p m (X[j+1] - X[j-1]) x (X[k+1] - X[k-1]) + sum over links  f(L) (X_n - X) / L

where f is the link's tension (dyn) as a function of its length. Each law supplies f and df/dL,
so the same solver serves the design solve (f = du T(L)) and the open solve (exponential law).
The Jacobian is assembled from 3x3 blocks with numpy and factorized with SuperLU; Newton takes
full steps where it can and halves them until ||F|| drops.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from zfwarp.config.errors import SolverError


@dataclass(frozen=True)
class DesignTension:
    """f = peak L^2 / (L^2 + width^2): du alpha (1 - 1/(1 + L^2/(a du)^2)), per link."""

    peak: np.ndarray
    width: np.ndarray

    def __call__(self, length):
        w2 = self.width ** 2
        den = length ** 2 + w2
        return self.peak * length ** 2 / den, self.peak * 2.0 * length * w2 / den ** 2


@dataclass(frozen=True)
class ExponentialLaw:
    """f = kappa (exp(eta (L/R - 1)) - 1) in tension, 0 in compression."""

    kappa: np.ndarray
    rest: np.ndarray
    eta: np.ndarray

    def __call__(self, length):
        strain = length / self.rest - 1.0
        taut = strain > 0.0
        with np.errstate(over="ignore"):
            grow = np.exp(self.eta * np.where(taut, strain, 0.0))
        return (np.where(taut, self.kappa * (grow - 1.0), 0.0),
                np.where(taut, self.kappa * self.eta * grow / self.rest, 0.0))


@dataclass
class Network:
    """Points, which are free, links with one law, and the pressure stencil of the free points."""

    n_points: int
    free: np.ndarray            # (n,) bool
    links: np.ndarray           # (m, 2) int
    law: object                 # callable L -> (f, df/dL)
    stencil: tuple              # (points, jp, jm, kp, km, m) from LeafletMesh.pressure_stencil
    unknown: np.ndarray = field(init=False)

    def __post_init__(self):
        self.unknown = np.full(self.n_points, -1)
        self.unknown[self.free] = np.arange(int(self.free.sum()))
        if not np.array_equal(self.stencil[0], np.flatnonzero(self.free)):
            raise ValueError("the pressure stencil must list exactly the free points, in order")

    def _link_terms(self, x):
        d = x[self.links[:, 1]] - x[self.links[:, 0]]
        length = np.linalg.norm(d, axis=1)
        f, df = self.law(length)
        return d, length, f, df

    def residual(self, x: np.ndarray, p: float) -> np.ndarray:
        """(n_free, 3) forces at the free points."""
        pts, jp, jm, kp, km, m = self.stencil
        force = np.zeros((self.n_points, 3))
        d, length, f, _ = self._link_terms(x)
        pull = (f / length)[:, None] * d
        np.add.at(force, self.links[:, 0], pull)
        np.add.at(force, self.links[:, 1], -pull)
        out = force[pts]
        if p != 0.0:
            out += p * m[:, None] * np.cross(x[jp] - x[jm], x[kp] - x[km])
        return out

    def jacobian(self, x: np.ndarray, p: float) -> sp.csc_matrix:
        d, length, f, df = self._link_terms(x)
        n = d / length[:, None]
        g = f / length
        blk = g[:, None, None] * np.eye(3) + (df - g)[:, None, None] * n[:, :, None] * n[:, None, :]
        a, b = self.links[:, 0], self.links[:, 1]
        rows = [a, a, b, b]
        cols = [b, a, a, b]
        blocks = [blk, -blk, blk, -blk]
        if p != 0.0:
            pts, jp, jm, kp, km, m = self.stencil
            sa = _skew(x[jp] - x[jm]) * (p * m)[:, None, None]
            sb = _skew(x[kp] - x[km]) * (p * m)[:, None, None]
            rows += [pts] * 4
            cols += [jp, jm, kp, km]
            blocks += [-sb, sb, sa, -sa]
        return self._assemble(np.concatenate(rows), np.concatenate(cols), np.concatenate(blocks))

    def _assemble(self, rows, cols, blocks):
        """Sum the 3x3 blocks into a CSC matrix. The pattern depends only on whether the pressure
        term is there (the block count says which), so it is computed once for each."""
        patterns = self.__dict__.setdefault("_patterns", {})
        if len(rows) not in patterns:
            patterns[len(rows)] = self._csc_pattern(rows, cols)
        keep, inverse, indices, indptr = patterns[len(rows)]
        data = np.bincount(inverse, weights=blocks[keep].ravel(), minlength=len(indices))
        size = 3 * int(self.free.sum())
        return sp.csc_matrix((data, indices, indptr), shape=(size, size))

    def _csc_pattern(self, rows, cols):
        ur, uc = self.unknown[rows], self.unknown[cols]
        keep = (ur >= 0) & (uc >= 0)
        ur, uc = ur[keep], uc[keep]
        r = (3 * ur[:, None, None] + np.arange(3)[None, :, None]).repeat(3, axis=2).ravel()
        c = (3 * uc[:, None, None] + np.arange(3)[None, None, :]).repeat(3, axis=1).ravel()
        size = 3 * int(self.free.sum())
        unique, inverse = np.unique(c.astype(np.int64) * size + r, return_inverse=True)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(unique // size, minlength=size))])
        return keep, inverse, (unique % size).astype(np.int32), indptr.astype(np.int32)


def _skew(v):
    """[v]x, the matrix with [v]x w = v x w, for each row of v."""
    s = np.zeros(v.shape[:-1] + (3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


@dataclass
class SolveRecord:
    """What one solve did: the pressures it passed through and ||F||_2 after every Newton step."""

    stage: str
    pressures: list = field(default_factory=list)
    histories: list = field(default_factory=list)   # one residual history per pressure step
    line_search_halvings: list = field(default_factory=list)

    @property
    def iterations(self) -> int:
        return sum(len(h) - 1 for h in self.histories)

    @property
    def final_residual(self) -> float:
        return self.histories[-1][-1]


def newton(net: Network, x0: np.ndarray, p: float, tol: float, max_iter: int, damping: float = 0.0):
    """Newton with a backtracking line search (halve the step until ||F|| decreases).

    The step solves (J - mu d I) dx = -F, d the mean |diagonal| of J: a weak spring to the current
    position at every point. It steadies the points whose links are all slack, where J alone is
    nearly singular; mu shrinks with the residual after every full step (so the iteration ends as
    plain Newton, quadratically) and grows when the line search has to cut twice or more.
    Returns (x, history, halvings, converged); fixed points stay put.
    """
    x = x0.copy()
    free = net.free
    res = net.residual(x, p)
    history = [float(np.linalg.norm(res))]
    halvings = []
    mu = damping
    while history[-1] >= tol and len(history) <= max_iter:
        jac = net.jacobian(x, p)
        if mu > 0.0:
            jac = jac - mu * float(np.abs(jac.diagonal()).mean()) * sp.identity(jac.shape[0], format="csc")
        try:
            step = spla.splu(jac.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(-res.ravel())
        except RuntimeError:           # singular factor: no direction to take
            return x, history, halvings, False
        if not np.all(np.isfinite(step)):
            return x, history, halvings, False
        t, cut = 1.0, 0
        while True:
            trial = x.copy()
            trial[free] += t * step.reshape(-1, 3)
            with np.errstate(over="ignore", invalid="ignore"):
                trial_res = net.residual(trial, p)
                norm = float(np.linalg.norm(trial_res))
            if np.isfinite(norm) and norm < history[-1]:
                break
            t, cut = 0.5 * t, cut + 1
            if cut > 30:
                return x, history, halvings, False
        if damping > 0.0:
            mu = mu * min(1.0 / 3.0, norm / history[-1]) if cut == 0 else (max(mu, 1e-6) * 3.0 if cut > 1 else mu)
        x, res = trial, trial_res
        history.append(norm)
        halvings.append(cut)
    return x, history, halvings, history[-1] < tol


def solve_with_continuation(net: Network, x0: np.ndarray, p_start: float, p_goal: float, *, tol: float,
                            max_iter: int, max_cuts: int, stage: str, hint: str = "", damping: float = 0.0):
    """Solve at p_start, then step to p_goal, cutting a failed step by 4 (the authors' schedule).

    Raises SolverError naming the stage, the residual reached and what to try.
    """
    record = SolveRecord(stage)
    x, history, halvings, ok = newton(net, x0, p_start, tol, max_iter, damping)
    record.pressures.append(p_start)
    record.histories.append(history)
    record.line_search_halvings.append(halvings)
    if not ok:
        raise _failure(stage, p_start, history, max_iter, hint)
    p_done, step, cuts = p_start, p_goal - p_start, 0
    while p_done != p_goal:
        p_try = p_goal if abs(step) >= abs(p_goal - p_done) else p_done + step
        x_try, history, halvings, ok = newton(net, x, p_try, tol, max_iter, damping)
        if ok:
            x, p_done = x_try, p_try
            record.pressures.append(p_try)
            record.histories.append(history)
            record.line_search_halvings.append(halvings)
            continue
        cuts += 1
        if cuts > max_cuts:
            raise _failure(stage, p_try, history, max_iter, hint)
        step /= 4.0
    return x, record


def _failure(stage, p, history, max_iter, hint):
    return SolverError(f"{stage}: Newton did not converge at p = {p:.6g} dyn/cm^2: ||F||_2 = {history[-1]:.3e} dyn "
                       f"after {len(history) - 1} iterations (limit {max_iter}); try a larger "
                       f"max_newton_iterations or max_continuation_cuts{hint}")
