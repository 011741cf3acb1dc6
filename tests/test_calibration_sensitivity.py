"""benchmarks/calibration_sensitivity.py's curve writer: a variant curve names the moved parameter
times the factor in its header, keeps the others and the base curve's calibration targets."""

import importlib.util
from pathlib import Path

import pytest

from zfwarp.boundary import reconstruction
from zfwarp.boundary.waveform import read_calibration_targets

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "configs/ventricular_pressure_calibrated.csv"


def load_benchmark():
    spec = importlib.util.spec_from_file_location("calibration_sensitivity",
                                                  ROOT / "benchmarks/calibration_sensitivity.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name, factor", [("p_sys_mmhg", 1.1), ("t_relax_s", 0.9)])
def test_variant_curve_header(tmp_path, name, factor):
    bench = load_benchmark()
    assert bench.moved_parameters(BASE) == ["p_sys_mmhg", "t_relax_s"]
    path = tmp_path / "curve.csv"
    path.write_text(bench.variant_curve_text(BASE, name, factor))
    base, variant = reconstruction.read_parameters(BASE), reconstruction.read_parameters(path)
    assert getattr(variant, name) == pytest.approx(getattr(base, name) * factor, rel=1e-8)
    for other in ("p_sys_mmhg", "t_relax_s", "t_peak_s", "p_dia_mmhg", "k_fall"):
        if other != name:
            assert getattr(variant, other) == getattr(base, other)
    assert read_calibration_targets(path) == read_calibration_targets(BASE)
    assert read_calibration_targets(path) is not None
