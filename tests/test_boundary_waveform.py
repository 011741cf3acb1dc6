"""The inlet waveform pipeline against exact answers (docs/boundary.md lists tolerances and errors)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from zfwarp.boundary.config import InletConfig
from zfwarp.boundary.reconstruction import SHIPPED, TARGETS, csv_text, evaluate, ventricular_shape_mmhg
from zfwarp.boundary.waveform import (
    cosine_bump,
    cosine_bump_transform,
    load_waveform,
    piecewise_linear_fourier,
    read_coefficient_file,
    waveform_from_trace,
)
from zfwarp.config.errors import ConfigError
from zfwarp.config.parse import input_path, parse_section
from zfwarp.config.units import DYN_CM2_PER_MMHG

T = 0.32


def _write_csv(path, t, p, header=True):
    lines = ["# a test trace", "t_s,p_mmhg"] if header else []
    lines += [f"{float(a)!r},{float(b)!r}" for a, b in zip(t, p)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("radius", [0.025, 0.01])
def test_bump_transform_against_quadrature(radius):
    assert quad(lambda s: float(cosine_bump(s, radius)), -radius, radius, epsabs=1e-14)[0] == pytest.approx(1.0,
                                                                                                       abs=1e-12)
    omegas = np.concatenate([[0.0, 1.0], 2 * np.pi * np.arange(1, 601) / T, [np.pi / radius, np.pi / radius * (1 + 1e-9)]])
    worst = 0.0
    for w in omegas[::7].tolist() + omegas[-2:].tolist():
        exact = quad(lambda s: float(cosine_bump(s, radius)), -radius, radius, weight="cos", wvar=w,
                     epsabs=1e-15, epsrel=1e-12, limit=400)[0] if w > 0 else 1.0
        worst = max(worst, abs(float(cosine_bump_transform(w, radius)) - exact))
    assert worst <= 1e-12
    assert float(cosine_bump_transform(np.pi / radius, radius)) == pytest.approx(0.5, abs=1e-15)


def test_pure_cosine_csv_gives_exact_coefficients(tmp_path):
    # p = 1 + 0.5 cos(2 pi 3 t/T) + 0.2 sin(2 pi 5 t/T) sampled at M = 64 uniform points per period.
    # The piecewise-linear interpolant of samples has exactly the coefficients
    #   a_n = D_n sinc^2(pi n / M),  D_n = the DFT amplitude (aliases at n = k mod M),
    # so the pipeline must return those to rounding; and for n = k they approach the cosine's own
    # coefficient as 1 - (pi k / M)^2 / 3.
    m = 64
    t = np.linspace(0.0, T, m + 1)
    p = 1.0 + 0.5 * np.cos(2 * np.pi * 3 * t / T) + 0.2 * np.sin(2 * np.pi * 5 * t / T)
    path = _write_csv(tmp_path / "cos.csv", t, p)
    wave = load_waveform(path, smoothing_radius_s=0.0, n_terms=600)
    n = np.arange(1, 601)
    sinc2 = np.sinc(n / m) ** 2
    a_exact = np.where((n % m == 3) | (n % m == m - 3), 0.5, 0.0) * sinc2
    b_exact = (np.where(n % m == 5, 0.2, 0.0) - np.where(n % m == m - 5, 0.2, 0.0)) * sinc2
    assert wave.a0_mmhg == pytest.approx(1.0, abs=1e-15)
    assert np.max(np.abs(wave.a_mmhg - a_exact)) <= 1e-14
    assert np.max(np.abs(wave.b_mmhg - b_exact)) <= 1e-14
    assert abs(wave.a_mmhg[2] - 0.5) <= 0.5 * (np.pi * 3 / m) ** 2 / 3
    # smoothed: each coefficient times B(2 pi n / T), computed independently here from the closed form
    # sin(x)/x pi^2/(pi^2 - x^2) at x = 2 pi n r / T
    r = 0.025
    smooth = load_waveform(path, smoothing_radius_s=r, n_terms=600)
    x = 2 * np.pi * n * r / T
    with np.errstate(divide="ignore", invalid="ignore"):
        b_of_x = np.where(np.abs(x - np.pi) < 1e-9, 0.5, np.sin(x) / x * np.pi ** 2 / (np.pi ** 2 - x ** 2))
    assert np.max(np.abs(smooth.a_mmhg - a_exact * b_of_x)) <= 1e-14
    assert np.max(np.abs(smooth.b_mmhg - b_exact * b_of_x)) <= 1e-14


def test_nonuniform_trace_coefficients_against_quadrature():
    # an irregular piecewise-linear trace with a jump in the periodic extension (p[-1] != p[0])
    rng = np.random.default_rng(1)
    t = np.sort(np.concatenate([[0.0, T], rng.uniform(0, T, 30)]))
    p = rng.uniform(0.0, 3.0, len(t))
    a0, a, b = piecewise_linear_fourier(t, p, T, 40)
    f = lambda s: np.interp(s, t, p)  # noqa: E731
    pts = t[1:-1].tolist()
    assert a0 == pytest.approx(quad(f, 0, T, points=pts, limit=200)[0] / T, abs=1e-12)
    for k in (1, 7, 40):
        w = 2 * np.pi * k / T
        ak = 2 / T * quad(lambda s: f(s) * math.cos(w * s), 0, T, points=pts, limit=400, epsabs=1e-13)[0]
        bk = 2 / T * quad(lambda s: f(s) * math.sin(w * s), 0, T, points=pts, limit=400, epsabs=1e-13)[0]
        assert a[k - 1] == pytest.approx(ak, abs=1e-11)
        assert b[k - 1] == pytest.approx(bk, abs=1e-11)


def test_smoothing_preserves_the_mean_and_series_matches_the_convolution():
    t = np.linspace(0, T, 641)
    p = ventricular_shape_mmhg(t, SHIPPED)
    wave = waveform_from_trace(t, p)
    raw_mean = np.trapezoid(p, t) / T  # exact for a piecewise-linear trace
    assert wave.a0_mmhg == pytest.approx(raw_mean, rel=1e-14)
    assert wave.stats_mmhg(1 << 14)["mean"] == pytest.approx(raw_mean, rel=1e-12)
    # the smoothed value at a time equals the direct periodic convolution (quadrature) to the
    # truncation of the raw series (coefficients ~ n^-2 smoothed by B ~ n^-3: tail below 1e-6 mmHg)
    r = 0.025
    raw = lambda s: np.interp(np.mod(s, T), t, p)  # noqa: E731
    for tc in (0.01, 0.08, 0.15, 0.31):
        kinks = [tc - tj for tj in np.concatenate([t - T, t, t + T]) if abs(tc - tj) < r]
        conv = quad(lambda s: raw(tc - s) * float(cosine_bump(s, r)), -r, r, points=kinks, limit=1000,
                    epsabs=1e-11)[0]
        assert wave.pressure_exact_dyn_cm2(tc) / DYN_CM2_PER_MMHG == pytest.approx(conv, abs=1e-6)


def test_coefficient_file_round_trip_and_convention(tmp_path):
    # a0 is the mean, not halved: p(t) = a0 + sum a_n cos + b_n sin (the authors' convention)
    path = tmp_path / "coeffs.txt"
    path.write_text("2\n0.32\n1.5\n0.25 0.0\n0.0 -0.125\n")
    period, a0, a, b = read_coefficient_file(path)
    assert (period, a0, list(a), list(b)) == (0.32, 1.5, [0.25, 0.0], [0.0, -0.125])
    wave = load_waveform(path, n_terms=600)
    t = np.linspace(0, T, 17)
    exact = 1.5 + 0.25 * np.cos(2 * np.pi * t / T) - 0.125 * np.sin(4 * np.pi * t / T)
    assert np.max(np.abs(wave.pressure_exact_dyn_cm2(t) / DYN_CM2_PER_MMHG - exact)) <= 1e-14
    assert wave.stats_mmhg()["mean"] == pytest.approx(1.5, abs=1e-14)
    # write -> read is exact (%.16e)
    full = load_waveform("configs/ventricular_pressure_reconstruction.csv")
    out = full.write(tmp_path / "full.txt")
    back = load_waveform(out)
    assert back.n_terms == 600 and back.period_s == full.period_s
    assert np.array_equal(back.a_mmhg, full.a_mmhg) and np.array_equal(back.b_mmhg, full.b_mmhg)
    assert back.a0_mmhg == full.a0_mmhg


def test_table_evaluation_within_its_bound():
    wave = load_waveform("configs/ventricular_pressure_reconstruction.csv")
    t = np.random.default_rng(2).uniform(-T, 3 * T, 2000)
    err = np.max(np.abs(wave.pressure_dyn_cm2(t) - wave.pressure_exact_dyn_cm2(t)))
    bound = wave.table_error_bound_dyn_cm2()
    assert err <= bound
    assert bound < 1e-4  # dyn/cm^2, i.e. < 1e-7 mmHg
    for x in t[:50]:
        assert wave.pressure_dyn_cm2(float(x)) == pytest.approx(float(wave.pressure_dyn_cm2(np.array([x]))[0]),
                                                                abs=1e-9)
    # periodic with the cycle
    assert wave.pressure_dyn_cm2(0.05) == pytest.approx(wave.pressure_dyn_cm2(0.05 + 2 * T), abs=1e-9)


def test_time_scaling_to_the_cycle(tmp_path):
    # a trace of period 0.323651 s runs at the simulated cycle 0.32 s with the same coefficients
    tl = np.linspace(0, 0.323651, 101)
    path = _write_csv(tmp_path / "long.csv", tl, 1.0 + np.cos(2 * np.pi * tl / 0.323651))
    wave = load_waveform(path, cycle_s=0.32, smoothing_radius_s=0.0)
    assert wave.period_s == 0.32
    native = load_waveform(path, cycle_s=0.323651, smoothing_radius_s=0.0)
    ts = np.linspace(0, 0.32, 9)
    assert np.max(np.abs(wave.pressure_exact_dyn_cm2(ts) - native.pressure_exact_dyn_cm2(ts * 0.323651 / 0.32))) <= 1e-9
    # the middle of the simulated cycle is the middle of the trace: 1 + cos(pi) = 0 (to the series'
    # truncation at a kink of the piecewise-linear trace, < 1e-4 mmHg)
    assert wave.pressure_exact_dyn_cm2(0.16) / DYN_CM2_PER_MMHG == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("content, line, what", [
    ("t_s,p_mmhg\n0.0,1.0\n0.1,abc\n0.32,1.0\n", 3, "expected two numbers"),
    ("0.0,1.0\n0.1,2.0,3.0\n0.32,1.0\n", 2, "got 3 fields"),
    ("# c\n0.0,1.0\n0.2,2.0\n0.1,1.0\n0.32,1.0\n", 4, "strictly increasing"),
    ("t_s,p_mmhg\n0.0,1.0\n", 2, "expected at least 2"),
    ("0.0,1.0\n0.1,nan\n0.32,1.0\n", 2, "finite"),
])
def test_bad_csv_names_file_and_line(tmp_path, content, line, what):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ConfigError, match=rf"bad\.csv:{line}: .*{what}") as err:
        load_waveform(path)
    assert "\n" not in str(err.value)


def test_bad_inputs_other(tmp_path):
    with pytest.raises(ConfigError, match="nope.csv: no such waveform file"):
        load_waveform(tmp_path / "nope.csv")
    short = _write_csv(tmp_path / "short.csv", [0.0, 0.1, 0.2], [1.0, 2.0, 1.0])
    with pytest.raises(ConfigError, match=r"short\.csv: times span .* expected at least one period of 0.32"):
        load_waveform(short, source_period_s=0.32)
    bad = tmp_path / "c.txt"
    bad.write_text("3\n0.32\n1.0\n0.1 0.2\n0.3\n0.1 0.1\n")
    with pytest.raises(ConfigError, match=r"c\.txt:5: '0.3': expected 'a_2 b_2'"):
        load_waveform(bad)
    bad.write_text("3\n0.32\n1.0\n0.1 0.2\n")
    with pytest.raises(ConfigError, match=r"c\.txt:5: file ends early"):
        load_waveform(bad)
    bad.write_text("2.5\n0.32\n1.0\n")
    with pytest.raises(ConfigError, match=r"c\.txt:1: .*integer"):
        load_waveform(bad)


def test_inlet_config_and_the_shipped_reconstruction():
    cfg = parse_section(InletConfig, {}, "scene.toml", "inlet")
    wave = cfg.build()
    assert wave.n_terms == 600 and wave.period_s == 0.32
    text = input_path(cfg.waveform_file, None).read_text()  # a shipped waveform, by its name
    assert text.startswith("# RECONSTRUCTION, NOT MEASURED DATA.\n# CALIBRATED against the FSI")
    # the default curve is the reconstruction's formula with the two calibrated values of its header
    import dataclasses
    import re

    p_sys, t_relax = re.search(r"moved: p_sys_mmhg = ([\d.]+), t_relax_s = ([\d.]+)", text).groups()
    calibrated = dataclasses.replace(SHIPPED, p_sys_mmhg=float(p_sys), t_relax_s=float(t_relax))
    assert calibrated.p_sys_mmhg == pytest.approx(2.33446, abs=1e-4)  # the values docs/boundary.md gives
    assert calibrated.t_relax_s == pytest.approx(0.195517, abs=1e-4)

    def rows(csv):
        return np.array([[float(v) for v in line.split(",")] for line in csv.splitlines()
                         if line and not line.startswith(("#", "t_s"))])

    shipped, expected = rows(text), rows(csv_text(calibrated, evaluate(calibrated)))
    assert shipped.shape == expected.shape
    np.testing.assert_allclose(shipped, expected, rtol=0, atol=2e-6)  # 6 decimals in the file
    # the shipped file is what the generator writes (reproducible), and meets its calibration targets
    e = evaluate(SHIPPED)
    assert e["stroke_volume_nl"] == pytest.approx(TARGETS["stroke_volume_nl"], rel=1e-3)
    assert e["closing_load_mmhg"] == pytest.approx(TARGETS["closing_load_mmhg"], abs=1e-3)
    assert e["ventricular_max_mmhg"] == pytest.approx(2.70, abs=1e-3)
    assert 0.35 <= e["ejection_fraction_of_cycle"] <= 0.40
    with pytest.raises(ConfigError, match=r"scene.toml \[inlet\] fourier_terms = 0"):
        parse_section(InletConfig, {"fourier_terms": 0}, "scene.toml", "inlet")
