"""The constructed valve against the paper's and the authors' code's numbers, and against zfwarp's own.

The authors' MATLAB code, run at N = 192, gives a free edge of 571.0 um, a height of 169.3 um and
mean tangent moduli 4.52e6 / 4.02e4 dyn/cm^2; at N = 384: moduli 4.12e6 / 3.94e4 and stresses
7.16e4 / 1.76e3. The paper prints 2.83e6 / 1.16e5, which that code does not reproduce. zfwarp
meets the code at N = 192 to the digits it printed (free edge -0.02%, height +0.02%, moduli -0.02%
and -0.10%) and at N = 384 radially (modulus -0.38%, stress -0.43%); circumferentially at N = 384 it
is 7.4% and 7.6% above (4.43e6 and 7.70e4; docs/validation.md section 3). Each tolerance against
those numbers is about 3 times the measured difference or the printed number's rounding, and every
number is also held to zfwarp's own, stored when they were measured (tests/data/valve_reference.json).
"""

import json
from pathlib import Path

import pytest

from zfwarp.valve.config import ValveConfig
from zfwarp.valve.constitutive import StressEstimate, derive_law, estimate_stress, free_edge_length, leaflet_height
from zfwarp.valve.design import active, design_links, solve_loaded
from zfwarp.valve.mesh import LeafletMesh


def loaded_numbers(n):
    cfg = ValveConfig(n_circumferential=n)
    mesh = LeafletMesh.from_config(cfg)
    x, record = solve_loaded(cfg, mesh)
    links, direction, design = design_links(cfg, mesh)
    law = derive_law(cfg, links, direction, design, x, active(links, mesh.fixed))
    est = estimate_stress(mesh, law, x, cfg.thickness_um * 1e-4)
    mean = StressEstimate.mean
    return {"free_edge_um": free_edge_length(mesh, law) * 1e4, "height_um": leaflet_height(mesh, law) * 1e4,
            "modulus_circ": mean(est.modulus_circ), "modulus_radial": mean(est.modulus_radial),
            "stress_circ": mean(est.stress_circ), "stress_radial": mean(est.stress_radial),
            "residual": record.final_residual}


STORED = json.loads((Path(__file__).parent / "data" / "valve_reference.json").read_text())


def assert_stored(numbers, n):
    """The construction is deterministic host arithmetic (its final residual 1e-13): to 1e-6 of each number."""
    for key, value in STORED[str(n)].items():
        assert numbers[key] == pytest.approx(value, rel=1e-6), key


@pytest.fixture(scope="module")
def n192():
    return loaded_numbers(192)


def test_geometry_matches_the_paper_and_the_authors_code(n192):
    assert n192["residual"] < 1e-3
    assert n192["free_edge_um"] == pytest.approx(571.0, rel=5e-4)  # the paper's and the authors' code's
    assert n192["height_um"] == pytest.approx(169.3, rel=5e-4)  # authors' code (the paper: 169, +0.19%)
    assert n192["height_um"] == pytest.approx(169.0, rel=6e-3)


def test_moduli_match_the_authors_code_at_192(n192):
    assert n192["modulus_circ"] == pytest.approx(4.52e6, rel=2e-3)  # 4.52 is +-0.11% by its digits
    assert n192["modulus_radial"] == pytest.approx(4.02e4, rel=3e-3)
    assert_stored(n192, 192)


def test_moduli_and_stresses_match_the_authors_code_at_384():
    numbers = loaded_numbers(384)
    assert numbers["residual"] < 1e-3
    assert numbers["free_edge_um"] == pytest.approx(571.0, rel=5e-3)  # -0.18%
    assert numbers["height_um"] == pytest.approx(169.0, rel=1e-2)  # +0.28%
    assert numbers["modulus_radial"] == pytest.approx(3.94e4, rel=1e-2)
    assert numbers["stress_radial"] == pytest.approx(1.76e3, rel=1e-2)
    assert_stored(numbers, 384)  # the circumferential ones among them, 7.4-7.6% above the authors' code
