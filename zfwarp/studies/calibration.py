"""Construction parameters that give a target valve geometry, as the paper's authors found theirs by
trial and error: scipy's least_squares (trust region) moves the parameters (in log, so that all are
of size 1) until the built valve's metrics meet the targets (in um). Every evaluation is a
build_valve point on Dask (``sweep_tasks.run_points``); the finite-difference Jacobian's builds run
at once, one per parameter. At each N of the stages in turn, starting from the previous N's answer:
a coarse N finds the neighbourhood cheaply, a finer one corrects for the discretization. The command
is ``zfwarp calibrate`` (``zfwarp/calibrate.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError, ZfwarpError
from zfwarp.studies.sweep_spec import make_point
from zfwarp.studies.sweep_tasks import run_points

PAPER_TARGETS = {"free_edge_length_um": 571.0, "leaflet_height_um": 169.0}
FD_STEP = 1e-4          # forward-difference step in log(parameter): 0.01 %
PENALTY_UM = 1e3        # residual of a trial valve that cannot be built: far off, so the trust region shrinks


class _Reached(Exception):
    """A build met every target within the tolerance: the stage ends there."""

    def __init__(self, u):
        super().__init__()
        self.u = u


class Evaluations:
    """Builds of the base scene at given parameter values, as Dask tasks; remembers every one in order."""

    def __init__(self, client, base: dict, names: list[str], targets: dict, points_dir: Path, where: str):
        self.client, self.base, self.names, self.targets = client, base, names, targets
        self.points_dir, self.where = points_dir, where
        self.log: list[dict] = []
        self.seen: set[str] = set()
        self.n = None
        self.tolerance_um = 0.0

    def build(self, xs: list[np.ndarray], role: str) -> list[dict]:
        values = [{"valve.n_circumferential": self.n, **{k: float(v) for k, v in zip(self.names, x)}} for x in xs]
        points = [make_point(self.base, v, len(self.log) + i, self.where) for i, v in enumerate(values)]
        records, _ = run_points(self.client, "build_valve", points, self.points_dir)
        found = [records[p.hash] for p in points]
        for point, record in zip(points, found):
            if point.hash in self.seen:  # the Jacobian's base point is the step just taken: built once
                continue
            self.seen.add(point.hash)
            self.log.append({"evaluation": len(self.log), "role": role, "n_circumferential": self.n,
                             **{k: point.values[k] for k in self.names}, "status": record["status"],
                             **{m: record["metrics"].get(m) for m in self.targets}, "error": record["error"],
                             "scene_hash": point.hash})
        return found

    def residual(self, record: dict) -> np.ndarray:
        for metric in self.targets:
            if metric not in record["metrics"]:
                raise ConfigError(f"--target {metric}: not a number of the build's summary (expected one of: "
                                  f"{', '.join(sorted(record['metrics']))})")
        return np.array([record["metrics"][m] - goal for m, goal in self.targets.items()])

    def fun(self, u: np.ndarray) -> np.ndarray:
        (record,) = self.build([np.exp(u)], "step")
        if record["status"] != "ok":
            return np.full(len(self.targets), PENALTY_UM)
        residual = self.residual(record)
        if np.abs(residual).max() <= self.tolerance_um:
            raise _Reached(u)
        return residual

    def jac(self, u: np.ndarray) -> np.ndarray:
        shifted = [u] + [u + FD_STEP * e for e in np.eye(len(u))]
        found = self.build([np.exp(s) for s in shifted], "jacobian")
        for record, s in zip(found, shifted):
            if record["status"] != "ok":
                values = ", ".join(f"{k} = {v:.6g}" for k, v in zip(self.names, np.exp(s)))
                raise ZfwarpError(f"the build at {values} (N = {self.n}) failed: {record['error']}")
        r0 = self.residual(found[0])
        return np.column_stack([(self.residual(r) - r0) / FD_STEP for r in found[1:]])


def calibrate(evaluations: Evaluations, start: np.ndarray, stages: list[int], max_evaluations: int) -> list[dict]:
    from scipy.optimize import least_squares
    u, results = np.log(start), []
    for n in stages:
        evaluations.n = n
        first = len(evaluations.log)
        try:
            fit = least_squares(evaluations.fun, u, jac=evaluations.jac, method="trf", x_scale=1.0,
                                xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=max_evaluations)
            u, message = fit.x, fit.message
        except _Reached as reached:
            u, message = reached.u, f"every target met within {evaluations.tolerance_um:g} um"
        (final,) = evaluations.build([np.exp(u)], "answer")
        results.append({"n_circumferential": n, "parameters": dict(zip(evaluations.names, np.exp(u).tolist())),
                        "metrics": {m: final["metrics"].get(m) for m in evaluations.targets},
                        "residual_um": float(np.abs(evaluations.residual(final)).max()),
                        "builds": len(evaluations.log) - first, "message": message})
    return results


def write_chart(path: Path, log: list[dict], names: list[str], targets: dict, scene_values: list[float]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [row for row in log if row["status"] == "ok" and row["role"] != "jacobian"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for n in sorted({row["n_circumferential"] for row in ok}):
        path_n = [row for row in ok if row["n_circumferential"] == n]
        left.plot([r[names[0]] for r in path_n], [r[names[-1]] for r in path_n], "o-", ms=4, label=f"N = {n}")
        error = [max(abs(r[m] - g) for m, g in targets.items()) for r in path_n]
        right.semilogy([r["evaluation"] for r in path_n], error, "o-", ms=4, label=f"N = {n}")
    left.plot(scene_values[0], scene_values[-1], "k*", ms=12, label="scene (paper) values")
    left.set_xlabel(names[0])
    left.set_ylabel(names[-1])
    left.legend(fontsize=8)
    left.set_title("path of the trial points", fontsize=9)
    right.set_xlabel("build (evaluation) number")
    right.set_ylabel("max |metric - target| (um)")
    right.set_title("distance to " + ", ".join(f"{m} = {g:g}" for m, g in targets.items()), fontsize=8)
    right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
