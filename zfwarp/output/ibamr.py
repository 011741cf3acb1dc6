"""IBAMR's structure files: a zfwarp structure written as ``NAME.vertex``, ``NAME.spring`` and
``NAME.target`` (what IBAMR's IBStandardInitializer reads), and such a set read back.

- ``.vertex``: the number of points, then ``x y z`` a line (cm).
- ``.spring``: the number of links, then ``i j stiffness rest_length force_fcn_idx [parameters]``
  a line (0-based indices). A linear link is IBAMR's default spring (force function 0):
  T = stiffness (L - R), stiffness = kappa / R in dyn/cm. An exponential link is force function 1
  with one parameter, eta: T = kappa (exp(eta (L / R - 1)) - 1) for L > R, else 0, where the
  stiffness column holds kappa in dyn; IBAMR runs it as a user spring function registered as 1.
- ``.target``: the number of targets, then ``i stiffness`` a line (dyn/cm). IBAMR tethers a
  target to its point's initial position, so a structure whose targets sit elsewhere is refused.

A ``#`` starts a comment (IBAMR discards it), which the first line of each file uses to say what
the file holds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.structure.body import LagrangianBody
from zfwarp.structure.model import LAW_EXPONENTIAL, LAW_LINEAR

LINEAR_SPRING, EXPONENTIAL_SPRING = 0, 1  # IBAMR force function indices


def write_ibamr(body, directory: str | Path, name: str) -> dict[str, Path]:
    """Write ``body`` (a StructureModel or LagrangianBody) as IBAMR structure files; their paths."""
    directory = Path(directory)
    x = np.asarray(body.points_cm, dtype=float)
    moved = np.abs(np.asarray(body.target_position_cm) - x[np.asarray(body.target_point, dtype=int)])
    if moved.size and moved.max() > 1e-12 * max(1.0, np.abs(x).max()):
        raise ConfigError(f"{name}: a target sits {moved.max():.3g} cm from its point's initial position; IBAMR "
                          "tethers targets to the initial positions")
    directory.mkdir(parents=True, exist_ok=True)
    paths = {kind: directory / f"{name}.{kind}" for kind in ("vertex", "spring", "target")}
    with paths["vertex"].open("w") as f:
        f.write(f"{len(x)}  # points of {name}: x y z (cm), written by zfwarp\n")
        np.savetxt(f, x, fmt="%.17g")
    rest = np.asarray(body.link_rest_length_cm, dtype=float)
    kappa, eta, law = (np.asarray(a) for a in (body.link_kappa_dyn, body.link_eta, body.link_law))
    unknown = sorted(set(law.tolist()) - {LAW_LINEAR, LAW_EXPONENTIAL})
    if unknown:
        raise ConfigError(f"{name}: link law codes {unknown} have no IBAMR spring function here")
    with paths["spring"].open("w") as f:
        f.write(f"{len(rest)}  # links of {name}: i j stiffness rest_length(cm) force_fcn [eta]; force_fcn 0: "
                "T = stiffness (L - R), stiffness in dyn/cm; 1: T = stiffness (exp(eta (L/R - 1)) - 1) for L > R, "
                "stiffness in dyn\n")
        for (i, j), r, k, e, code in zip(np.asarray(body.link_ends), rest, kappa, eta, law):
            if code == LAW_LINEAR:
                f.write(f"{i} {j} {k / r:.17g} {r:.17g} {LINEAR_SPRING}\n")
            else:
                f.write(f"{i} {j} {k:.17g} {r:.17g} {EXPONENTIAL_SPRING} {e:.17g}\n")
    with paths["target"].open("w") as f:
        f.write(f"{len(body.target_point)}  # targets of {name}: i stiffness (dyn/cm)\n")
        for i, k in zip(np.asarray(body.target_point), np.asarray(body.target_stiffness_dyn_cm)):
            f.write(f"{i} {k:.17g}\n")
    return paths


def _rows(path: Path) -> list[list[str]]:
    """The data lines of an IBAMR file (comments dropped), checked against the count on line 1."""
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    lines = [line.split("#", 1)[0].split() for line in path.read_text().splitlines()]
    lines = [line for line in lines if line]
    try:
        count = int(lines[0][0])
    except (IndexError, ValueError):
        raise ConfigError(f"{path}: line 1 should hold the number of entries") from None
    if len(lines) - 1 != count:
        raise ConfigError(f"{path}: line 1 says {count} entries, the file has {len(lines) - 1}")
    return lines[1:]


def read_ibamr(directory: str | Path, name: str) -> LagrangianBody:
    """Read ``NAME.vertex`` and, where present, ``NAME.spring`` and ``NAME.target`` into a body."""
    directory = Path(directory)
    try:
        points = np.array([[float(v) for v in row[:3]] for row in _rows(directory / f"{name}.vertex")])
        springs = _rows(directory / f"{name}.spring") if (directory / f"{name}.spring").is_file() else []
        targets = _rows(directory / f"{name}.target") if (directory / f"{name}.target").is_file() else []
        ends = np.array([[int(r[0]), int(r[1])] for r in springs], dtype=np.int64).reshape(-1, 2)
        stiffness = np.array([float(r[2]) for r in springs])
        rest = np.array([float(r[3]) for r in springs])
        fcn = np.array([int(r[4]) if len(r) > 4 else LINEAR_SPRING for r in springs], dtype=np.int64)
        eta = np.array([float(r[5]) if len(r) > 5 else 0.0 for r in springs])
        target_point = np.array([int(r[0]) for r in targets], dtype=np.int64)
        target_k = np.array([float(r[1]) for r in targets])
    except (IndexError, ValueError) as err:
        raise ConfigError(f"{directory}/{name}.*: not an IBAMR structure ({err})") from None
    if set(fcn.tolist()) - {LINEAR_SPRING, EXPONENTIAL_SPRING}:
        raise ConfigError(f"{directory}/{name}.spring: force functions {sorted(set(fcn.tolist()))}; zfwarp reads 0 "
                          "(linear) and 1 (exponential, one parameter eta)")
    if ends.size and (ends.min() < 0 or ends.max() >= len(points)):
        raise ConfigError(f"{directory}/{name}.spring: a link names a point outside 0 .. {len(points) - 1}")
    linear = fcn == LINEAR_SPRING
    law = np.where(linear, LAW_LINEAR, LAW_EXPONENTIAL).astype(np.int32)
    kappa = np.where(linear, stiffness * rest, stiffness)
    return LagrangianBody(points, ends, law, rest, kappa, np.where(linear, 0.0, eta), target_point, target_k,
                          points[target_point] if target_point.size else np.zeros((0, 3)))
