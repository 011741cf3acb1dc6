"""IBAMR's structure files, read as IBAMR's IBStandardInitializer reads them and written for it.

A structure STEM is ``STEM.vertex`` (required) and, where present, ``STEM.spring``, ``STEM.target``
and ``STEM.beam``. Line 1 of each holds the number of entries; each of the next that many lines
holds one entry; text after ``#``, ``!`` or ``%`` is a comment; lines after the entries are not
read. Indices count the vertex file's points from 0.

- ``.vertex``: ``x y z``.
- ``.spring``: ``i j stiffness rest_length [force_fcn [parameters ...]]``, stiffness and rest
  length >= 0, force_fcn 0 where absent. Force function 0 is IBAMR's default spring,
  T = stiffness (L - R) (zfwarp's LAW_SPRING, stiffness in force / length; R = 0 allowed; further
  parameters unread, as IBAMR's default spring leaves them). zfwarp's exponential law is the force
  function ``exponential_force_function`` (1 unless declared otherwise) with one parameter, eta:
  T = stiffness (exp(eta (L / R - 1)) - 1) for L > R, else 0, stiffness a force; an IBAMR run
  registers it as a user spring function of that index. A spring that repeats the pair of points of
  an earlier one (in either order) is skipped, as IBAMR skips it.
- ``.target``: ``i stiffness [damping]``: the point is tethered to its initial position,
  F = stiffness (X0 - X) (force / length); zfwarp's targets have no damping, so a damping other
  than 0 is refused. A repeated point is skipped, as IBAMR skips it.
- ``.beam``: ``previous centre next rigidity [cx cy cz]``: the bending force of the energy
  rigidity |X_next + X_previous - 2 X_centre - C|^2 / 2 (rigidity in force / length, C the rest
  curvature, 0 where absent). A repeated (centre, next, previous) is skipped, as IBAMR skips it.

Units: the files' numbers are in units of their own; ``length_unit_cm`` (IBAMR's
length_scale_factor) multiplies positions and rest lengths, and here also rest curvatures, which
IBAMR leaves unscaled; ``force_unit_dyn`` / ``length_unit_cm`` multiplies the stiffnesses of
springs, targets and beams, ``force_unit_dyn`` an exponential spring's; ``offset_cm`` is then
added to every position. IBAMR's other structure files (.xspring, .rod, .anchor, .mass, .director,
.source) hold what zfwarp's structures have no place for: a STEM with one is refused; .inst
(flow meters) is left out with a warning. Bad input is a ConfigError naming the file, the line
and what was expected.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.structure.model import LAW_EXPONENTIAL, LAW_LINEAR, LAW_SPRING, StructureModel

LOG = logging.getLogger("zfwarp")
LINEAR_SPRING = 0  # IBAMR's default spring function
EXPONENTIAL_SPRING = 1  # zfwarp's exponential law, unless a reader or writer declares another index
REFUSED = {"xspring": "cross-structure springs", "rod": "Kirchhoff rods", "anchor": "anchor points",
           "mass": "boundary masses", "director": "rod directors", "source": "sources and sinks"}
_COMMENT = re.compile(r"[!#%].*")


@dataclass(frozen=True)
class Units:
    """What the files' numbers are in: their unit of length (cm) and of force (dyn), and where the
    structure sits (cm, added to every position after scaling)."""

    length_unit_cm: float = 1.0
    force_unit_dyn: float = 1.0
    offset_cm: tuple = (0.0, 0.0, 0.0)

    @property
    def stiffness_dyn_cm(self) -> float:
        return self.force_unit_dyn / self.length_unit_cm


class _File:
    """One structure file's entries: ``rows`` of (line number, tokens), checked against line 1."""

    def __init__(self, path: Path):
        self.path = path
        try:
            lines = path.read_text().splitlines()
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: not a text file: expected IBAMR's {path.suffix} format") from None
        first = _COMMENT.sub("", lines[0]).split() if lines else []
        try:
            count = int(first[0])
        except (IndexError, ValueError):
            raise ConfigError(f"{path}, line 1: {lines[0] if lines else ''!r}: expected the number of entries") from None
        if count <= 0:
            raise ConfigError(f"{path}, line 1: {count} entries: expected a positive number (IBAMR refuses an empty "
                              "file: leave the file out)")
        if len(lines) - 1 < count:
            raise ConfigError(f"{path}, line {len(lines) + 1}: the file ends: line 1 says {count} entries, the file "
                              f"has {len(lines) - 1}")
        self.rows = [(n + 2, _COMMENT.sub("", line).split()) for n, line in enumerate(lines[1:count + 1])]
        if any(_COMMENT.sub("", line).strip() for line in lines[count + 1:]):
            LOG.warning("%s: lines after the %d entries that line 1 announces: not read (as IBAMR does)", path, count)

    def fail(self, line: int, what: str) -> ConfigError:
        return ConfigError(f"{self.path}, line {line}: {what}")

    def number(self, line: int, tokens: list, at: int, what: str, minimum: float | None = 0.0) -> float:
        try:
            value = float(tokens[at])
        except IndexError:
            raise self.fail(line, f"expected {what} in column {at + 1}") from None
        except ValueError:
            raise self.fail(line, f"{tokens[at]!r}: expected {what} (a number) in column {at + 1}") from None
        if not math.isfinite(value) or (minimum is not None and value < minimum):
            raise self.fail(line, f"{what} {tokens[at]}: expected a finite number"
                            + (f" >= {minimum:g}" if minimum is not None else ""))
        return value

    def index(self, line: int, tokens: list, at: int, n_points: int, what: str = "a point index") -> int:
        try:
            value = int(tokens[at])
        except IndexError:
            raise self.fail(line, f"expected {what} in column {at + 1}") from None
        except ValueError:
            raise self.fail(line, f"{tokens[at]!r}: expected {what} (an integer) in column {at + 1}") from None
        if n_points is not None and not 0 <= value < n_points:
            raise self.fail(line, f"point index {value}: expected 0 .. {n_points - 1} (the vertex file's "
                            f"{n_points} points)")
        return value


def read_ibamr(directory: str | Path, name: str, units: Units = Units(),
               exponential_force_function: int = EXPONENTIAL_SPRING) -> StructureModel:
    """The structure of ``DIRECTORY/NAME.vertex`` and, where present, ``.spring``, ``.target`` and
    ``.beam`` (the module's docstring says how each is read), in CGS."""
    stem = Path(directory) / name
    refused = [ext for ext in REFUSED if stem.with_name(f"{name}.{ext}").is_file()]
    if refused:
        raise ConfigError(f"{stem}.{refused[0]}: IBAMR's {REFUSED[refused[0]]}, which zfwarp's structures do not "
                          "have: expected only .vertex, .spring, .target and .beam files (move it away to run the rest)")
    if stem.with_name(f"{name}.inst").is_file():
        LOG.warning("%s.inst: IBAMR's flow meters are not read", stem)
    vertex = stem.with_name(f"{name}.vertex")
    if not vertex.is_file():
        raise ConfigError(f"{vertex}: no such file (an IBAMR structure needs its .vertex file)")
    points = _points(_File(vertex), units)
    n = len(points)
    optional = {ext: _File(stem.with_name(f"{name}.{ext}")) for ext in ("spring", "target", "beam")
                if stem.with_name(f"{name}.{ext}").is_file()}
    links = _springs(optional.get("spring"), n, units, exponential_force_function)
    target_point, target_k = _targets(optional.get("target"), n, units)
    beams = _beams(optional.get("beam"), n, units)
    return StructureModel(points, *links, target_point, target_k, points[target_point], *beams,
                          metadata={"builder": "ibamr", "ibamr_stem": str(stem),
                                    "ibamr_files": ", ".join([".vertex"] + [f".{ext}" for ext in optional]),
                                    "length_unit_cm": units.length_unit_cm, "force_unit_dyn": units.force_unit_dyn})


def _points(file: _File, units: Units) -> np.ndarray:
    x = np.empty((len(file.rows), 3))
    for row, (line, tokens) in enumerate(file.rows):
        if len(tokens) < 3:
            raise file.fail(line, f"{len(tokens)} numbers: expected x y z (zfwarp's structures are 3D)")
        x[row] = [file.number(line, tokens, d, "xyz"[d], minimum=None) for d in range(3)]
    return units.length_unit_cm * x + np.asarray(units.offset_cm, dtype=float)


def _springs(file: _File | None, n: int, units: Units, exponential: int):
    ends, law, rest, kappa, eta, seen = [], [], [], [], [], set()
    for line, tokens in file.rows if file else ():
        i, j = file.index(line, tokens, 0, n), file.index(line, tokens, 1, n)
        stiffness = file.number(line, tokens, 2, "the spring constant")
        length = file.number(line, tokens, 3, "the rest length")
        function = file.index(line, tokens, 4, None, "the force function index") if len(tokens) > 4 else LINEAR_SPRING
        if (min(i, j), max(i, j)) in seen:
            LOG.warning("%s, line %d: a second spring between points %d and %d: skipped (as IBAMR does)",
                        file.path, line, i, j)
            continue
        seen.add((min(i, j), max(i, j)))
        if function == LINEAR_SPRING:
            law.append(LAW_SPRING)
            kappa.append(stiffness * units.stiffness_dyn_cm)
            eta.append(0.0)
        elif function == exponential:
            if length == 0.0:
                raise file.fail(line, "rest length 0: zfwarp's exponential law needs a positive rest length")
            law.append(LAW_EXPONENTIAL)
            kappa.append(stiffness * units.force_unit_dyn)
            eta.append(file.number(line, tokens, 5, "eta, the exponential law's parameter,"))
        else:
            raise file.fail(line, f"force function {function}: expected {LINEAR_SPRING} (IBAMR's linear spring) or "
                            f"{exponential} (zfwarp's exponential law: [structure.ibamr] exponential_force_function)")
        ends.append((i, j))
        rest.append(length * units.length_unit_cm)
    return (np.array(ends, dtype=np.int64).reshape(-1, 2), np.array(law, dtype=np.int32), np.array(rest),
            np.array(kappa), np.array(eta))


def _targets(file: _File | None, n: int, units: Units):
    point, stiffness, seen = [], [], set()
    for line, tokens in file.rows if file else ():
        i = file.index(line, tokens, 0, n)
        k = file.number(line, tokens, 1, "the target's spring constant")
        if len(tokens) > 2 and file.number(line, tokens, 2, "the target's damping") != 0.0:
            raise file.fail(line, f"damping {tokens[2]}: zfwarp's targets have no damping; expected 0 or nothing")
        if i in seen:
            LOG.warning("%s, line %d: point %d is a target already: skipped (as IBAMR does)", file.path, line, i)
            continue
        seen.add(i)
        point.append(i)
        stiffness.append(k * units.stiffness_dyn_cm)
    return np.array(point, dtype=np.int64), np.array(stiffness)


def _beams(file: _File | None, n: int, units: Units):
    triples, rigidity, curvature, seen = [], [], [], set()
    for line, tokens in file.rows if file else ():
        previous, centre, after = (file.index(line, tokens, c, n) for c in range(3))
        k = file.number(line, tokens, 3, "the bending rigidity")
        if len(tokens) not in (4, 7):
            raise file.fail(line, f"{len(tokens)} columns: expected previous centre next rigidity, then the rest "
                            "curvature's 3 components or nothing")
        c = [file.number(line, tokens, 4 + d, f"curvature {'xyz'[d]}", minimum=None) for d in range(len(tokens) - 4)]
        if (centre, after, previous) in seen:
            LOG.warning("%s, line %d: a second beam on points %d %d %d: skipped (as IBAMR does)", file.path, line,
                        previous, centre, after)
            continue
        seen.add((centre, after, previous))
        triples.append((previous, centre, after))
        rigidity.append(k * units.stiffness_dyn_cm)
        curvature.append(np.asarray(c or [0.0, 0.0, 0.0]) * units.length_unit_cm)
    return (np.array(triples, dtype=np.int64).reshape(-1, 3), np.array(rigidity),
            np.array(curvature, dtype=float).reshape(-1, 3))


def write_ibamr(body, directory: str | Path, name: str,
                exponential_force_function: int = EXPONENTIAL_SPRING) -> dict[str, Path]:
    """Write ``body`` (a StructureModel or LagrangianBody) as IBAMR structure files in cm and dyn;
    their paths. A file with no entries is left out (IBAMR refuses an empty one), and removed where
    an earlier structure left one. Linear links
    become IBAMR's default spring, stiffness kappa / R; springs keep theirs; exponential links are
    ``exponential_force_function`` with their eta."""
    directory = Path(directory)
    x = np.asarray(body.points_cm, dtype=float)
    moved = np.abs(np.asarray(body.target_position_cm) - x[np.asarray(body.target_point, dtype=int)])
    if moved.size and moved.max() > 1e-12 * max(1.0, np.abs(x).max()):
        raise ConfigError(f"{name}: a target sits {moved.max():.3g} cm from its point's initial position; IBAMR "
                          "tethers targets to the initial positions")
    rest = np.asarray(body.link_rest_length_cm, dtype=float)
    kappa, eta, law = (np.asarray(a) for a in (body.link_kappa_dyn, body.link_eta, body.link_law))
    unknown = sorted(set(law.tolist()) - {LAW_LINEAR, LAW_EXPONENTIAL, LAW_SPRING})
    if unknown:
        raise ConfigError(f"{name}: link law codes {unknown} have no IBAMR spring function here")
    beams = np.asarray(getattr(body, "beam_points", np.zeros((0, 3), int)))
    lines = {"vertex": (f"{len(x)}  # points of {name}: x y z (cm), written by zfwarp",
                        [" ".join(f"{v:.17g}" for v in p) for p in x])}
    springs = []
    for (i, j), r, k, e, code in zip(np.asarray(body.link_ends), rest, kappa, eta, law):
        if code == LAW_EXPONENTIAL:
            springs.append(f"{i} {j} {k:.17g} {r:.17g} {exponential_force_function} {e:.17g}")
        else:
            springs.append(f"{i} {j} {k / r if code == LAW_LINEAR else k:.17g} {r:.17g} {LINEAR_SPRING}")
    lines["spring"] = (f"{len(springs)}  # links of {name}: i j stiffness rest_length(cm) force_fcn [eta]; "
                       f"force_fcn {LINEAR_SPRING}: T = stiffness (L - R), stiffness in dyn/cm; "
                       f"{exponential_force_function}: T = stiffness (exp(eta (L/R - 1)) - 1) for L > R, "
                       "stiffness in dyn", springs)
    lines["target"] = (f"{len(body.target_point)}  # targets of {name}: i stiffness (dyn/cm)",
                       [f"{i} {k:.17g}" for i, k in zip(np.asarray(body.target_point),
                                                        np.asarray(body.target_stiffness_dyn_cm))])
    lines["beam"] = (f"{len(beams)}  # beams of {name}: previous centre next rigidity (dyn/cm) curvature (cm)",
                     [f"{a} {b} {c} {k:.17g} " + " ".join(f"{v:.17g}" for v in curve) for (a, b, c), k, curve in
                      zip(beams, np.asarray(getattr(body, "beam_rigidity_dyn_cm", [])),
                          np.asarray(getattr(body, "beam_curvature_cm", np.zeros((0, 3)))))])
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for kind, (first, rows) in lines.items():
        path = directory / f"{name}.{kind}"
        if rows:
            path.write_text("\n".join([first, *rows]) + "\n")
            paths[kind] = path
        else:
            path.unlink(missing_ok=True)  # one from an earlier structure would be read with these
    return paths
