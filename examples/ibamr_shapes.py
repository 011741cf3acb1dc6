"""IBAMR structure files of two shapes, and a scene that runs each as it is.

    python examples/ibamr_shapes.py OUT
    zfwarp simulate --scene OUT/ibamr_ex1.toml --device cpu
    zfwarp simulate --scene OUT/ibamr_sphere.toml --device cpu

(a) ``sphere_membrane``: the membrane of examples/sphere_membrane.toml (the sphere builder) as
    IBAMR's .vertex and .spring files; ``ibamr_sphere.toml`` is that scene with the structure read
    from them.
(b) ``ibamr_ex1``: the 3D structure of IBAMR's examples/IB/explicit/ex1 (input3d, structure
    sphere3d), as its files state it: an ellipsoidal shell of semi-axes 0.25, 0.2 and 0.15 about
    (0.5, 0.5, 0.5), 362 points (a geodesic sphere of frequency 6, scaled) and 1080 springs, each of
    stiffness 0.25 and rest length 0 (IBAMR's default spring); it relaxes toward a sphere.
    ``ibamr_ex1.toml`` runs it with that example's fluid (rho = 1, mu = 0.005, IB_4, to t = 2.4) in
    the unit box, read as cm, g and s, on a grid of 16^3 cells (IBAMR's example refines to 128^3
    and has periodic sides; zfwarp's box has walls).
"""

import sys
from pathlib import Path

import numpy as np

import zfwarp
from zfwarp.structure.builders.membrane import geodesic_sphere, triangle_edges
from zfwarp.structure.ibamr import write_ibamr
from zfwarp.structure.model import LAW_SPRING, StructureModel

HERE = Path(__file__).resolve().parent
EX1_CENTRE, EX1_SEMI_AXES, EX1_FREQUENCY, EX1_STIFFNESS = (0.5, 0.5, 0.5), (0.25, 0.2, 0.15), 6, 0.25

EX1_SCENE = """# IBAMR's examples/IB/explicit/ex1 in 3D (input3d, structure sphere3d): an ellipsoidal shell of
# zero-rest-length springs relaxing toward a sphere, its files as IBAMR reads them.
name = "ibamr_ex1"
description = "IBAMR's explicit IB example 1 in 3D: an elastic shell in the unit box"
precision = "float64"

[grid]
cells = [16, 16, 16]
h_cm = 0.0625

[fluid]
density_g_cm3 = 1.0      # IBAMR's RHO
viscosity_poise = 0.005  # IBAMR's MU

[time]
dt_s = 0.01
end_time_s = 2.4         # IBAMR's END_TIME

[pressure_solver]
rtol = 1e-10
max_iterations = 5000

[boundary.inlet]
shape = "none"

[boundary.outlet]
shape = "none"

[ib]
delta = "IB_4"           # IBAMR's DELTA_FUNCTION

[structure]
builder = "ibamr"

[structure.ibamr]
stem = "ibamr_ex1"       # its lengths and forces read as cm and dyn
"""


def ibamr_ex1_shell() -> StructureModel:
    """IBAMR ex1's 3D shell: a geodesic sphere of frequency 6 scaled to the ellipsoid, its edges
    springs of stiffness 0.25 and rest length 0."""
    unit, triangles = geodesic_sphere(EX1_FREQUENCY)
    points = np.asarray(EX1_CENTRE) + unit * np.asarray(EX1_SEMI_AXES)
    edges = triangle_edges(triangles)
    m = len(edges)
    return StructureModel(points, edges, np.full(m, LAW_SPRING), np.zeros(m), np.full(m, EX1_STIFFNESS), np.zeros(m),
                          np.zeros(0, int), np.zeros(0), np.zeros((0, 3)), arrays={"triangles": triangles})


def write_shapes(out: Path) -> dict[str, Path]:
    """Both shapes' files and scenes into ``out``; the scenes' paths."""
    out.mkdir(parents=True, exist_ok=True)
    sphere, _ = zfwarp.scene_structure(zfwarp.load_scene(HERE / "sphere_membrane.toml"))
    write_ibamr(sphere, out, "sphere_membrane")
    write_ibamr(ibamr_ex1_shell(), out, "ibamr_ex1")
    text = (HERE / "sphere_membrane.toml").read_text()
    sphere_scene = (text[:text.index("[structure]")].replace('name = "sphere_membrane"', 'name = "ibamr_sphere"')
                    + '[structure]\nbuilder = "ibamr"\n\n[structure.ibamr]\nstem = "sphere_membrane"\n')
    scenes = {"ibamr_sphere": out / "ibamr_sphere.toml", "ibamr_ex1": out / "ibamr_ex1.toml"}
    scenes["ibamr_sphere"].write_text(sphere_scene)
    scenes["ibamr_ex1"].write_text(EX1_SCENE)
    return scenes


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for name, path in write_shapes(Path(sys.argv[1])).items():
        print(f"wrote {path} and its structure's files")
