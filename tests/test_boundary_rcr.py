"""The RCR outlet against exact answers (docs/boundary.md lists each tolerance and measured error)."""

import cmath
import math

import numpy as np
import pytest

from zfwarp.boundary.config import OutletConfig
from zfwarp.boundary.rcr import (
    PAPER_INPUTS,
    RCROutlet,
    RCRParameters,
    derive_rcr_parameters,
    format_comparison,
    paper_comparison,
)
from zfwarp.config.errors import ConfigError
from zfwarp.config.parse import parse_section
from zfwarp.config.units import mmhg_to_dyn_cm2

PARAMS = derive_rcr_parameters(**PAPER_INPUTS)


def test_derived_values_match_the_authors_script():
    # the authors' script: R_p = 1.3769e5, R_d = 2.1190e6 dyn s/cm^5, C = 1.0029e-7 cm^5/dyn, to 0.1 %.
    assert PARAMS.r_p_dyn_s_cm5 == pytest.approx(1.3769e5, rel=1e-3)
    assert PARAMS.r_d_dyn_s_cm5 == pytest.approx(2.1190e6, rel=1e-3)
    assert PARAMS.c_cm5_dyn == pytest.approx(1.0029e-7, rel=1e-3)
    # the ratio and the total are reproduced exactly
    assert PARAMS.r_p_dyn_s_cm5 / PARAMS.r_d_dyn_s_cm5 == pytest.approx(77 / 1185, rel=1e-14)
    assert (PARAMS.r_p_dyn_s_cm5 + PARAMS.r_d_dyn_s_cm5) * 8.2187e-4 == pytest.approx(
        mmhg_to_dyn_cm2(1.3912), rel=1e-14)
    # the decay over tau from P_max reaches P_min: exp(-tau / (R_d C)) = P_min / P_max
    tau = 0.6 * 0.323651
    assert math.exp(-tau / PARAMS.tau_s) == pytest.approx(0.8349 / 2.0820, rel=1e-13)


def test_paper_printed_rp_is_reported_as_inconsistent():
    cmp = paper_comparison()
    assert cmp["rows"]["r_p_dyn_s_cm5"]["paper_printed"] == 1.3e4
    assert abs(cmp["rows"]["r_p_dyn_s_cm5"]["rel_diff_script"]) < 1e-3
    assert "inconsistent" in cmp["note"]
    text = format_comparison()
    assert "1.3e+04" in text and "1.377e+05" in text


def _run_constant(params, dt, n, q0, p0):
    outlet = RCROutlet(params, p_wk_initial_dyn_cm2=p0)
    p = np.empty(n + 1)
    p[0] = p0
    for k in range(1, n + 1):
        outlet.advance(dt, q0)
        p[k] = outlet.p_wk_dyn_cm2
    return outlet, p


def test_constant_inflow_exact_discrete_and_continuous():
    q0 = 8.0e-4
    p0 = mmhg_to_dyn_cm2(1.2575)
    tau = PARAMS.tau_s
    dt = tau / 400.0
    n = 2000  # 5 tau
    outlet, p = _run_constant(PARAMS, dt, n, q0, p0)
    p_inf = PARAMS.r_d_dyn_s_cm5 * q0
    k = np.arange(n + 1)
    x = dt / tau
    # the backward-Euler closed form: P_n = P_inf + (P_0 - P_inf) (1 + dt/tau)^-n
    discrete = p_inf + (p0 - p_inf) * (1.0 + x) ** (-k)
    assert np.max(np.abs(p - discrete)) <= 1e-11 * p_inf
    # against the continuous exponential: 0 <= r^n - exp(-t/tau) <= exp(-t/tau) (exp(n x^2 / 2) - 1),
    # since -x <= -ln(1+x) <= -x + x^2/2; the error is O(dt): at most about dt / (2 e tau) (P_inf - P_0)
    t = k * dt
    cont = p_inf + (p0 - p_inf) * np.exp(-t / tau)
    err = (p - cont) / (p0 - p_inf)
    bound = np.exp(-t / tau) * np.expm1(k * x * x / 2.0)
    assert np.all(err >= -1e-12) and np.all(err <= bound + 1e-12)
    assert np.max(err) == pytest.approx(x / (2.0 * math.e), rel=0.01)
    # halving dt halves the error (first order)
    _, p_half = _run_constant(PARAMS, dt / 2, 2 * n, q0, p0)
    cont_half = p_inf + (p0 - p_inf) * np.exp(-np.arange(2 * n + 1) * dt / 2 / tau)
    ratio = np.max(np.abs(p - cont)) / np.max(np.abs(p_half - cont_half))
    assert ratio == pytest.approx(2.0, rel=0.01)
    # P_Ao = P_wk + R_p Q
    assert outlet.p_ao_dyn_cm2 == pytest.approx(p[-1] + PARAMS.r_p_dyn_s_cm5 * q0, rel=1e-15)


def test_sinusoidal_inflow_periodic_state_against_the_transfer_function():
    q0, q1 = 8.2e-4, 2.0e-3
    period = 0.32
    w = 2.0 * math.pi / period
    dt = period / 3200.0  # 1e-4 s
    tau = PARAMS.tau_s
    outlet = RCROutlet(PARAMS, p_wk_initial_dyn_cm2=0.0)
    # transient decays like (1 + dt/tau)^-n: 30 tau gives < 1e-13
    n_transient = int(math.ceil(30 * tau / dt / 3200)) * 3200
    for k in range(1, n_transient + 1):
        outlet.advance(dt, q0 + q1 * math.sin(w * k * dt))
    n = 3200
    t = (n_transient + np.arange(1, n + 1)) * dt
    p_ao = np.empty(n)
    for j in range(n):
        p_ao[j] = outlet.advance(dt, q0 + q1 * math.sin(w * t[j]))
    # least-squares fit p = m + c cos(wt) + s sin(wt) (exact for a sinusoidal steady state)
    basis = np.stack([np.ones(n), np.cos(w * t), np.sin(w * t)], axis=1)
    (m, c, s), *_ = np.linalg.lstsq(basis, p_ao, rcond=None)
    z_measured = complex(s, c) / q1  # p = Im(Z q1 e^{iwt}) = q1 (Re Z sin + Im Z cos)
    r_d, r_p = PARAMS.r_d_dyn_s_cm5, PARAMS.r_p_dyn_s_cm5
    # 1) the discrete transfer function of backward Euler, exactly:
    #    Z_BE = R_p + 1 / (C (1 - exp(-i w dt)) / dt + 1 / R_d)
    z_be = r_p + 1.0 / (PARAMS.c_cm5_dyn * (1.0 - cmath.exp(-1j * w * dt)) / dt + 1.0 / r_d)
    assert abs(z_measured - z_be) <= 1e-9 * abs(z_be)
    assert m == pytest.approx((r_p + r_d) * q0, rel=1e-12)
    # 2) the continuous network Z(w) = R_p + R_d / (1 + i w R_d C); the bound derived in
    #    docs/boundary.md: with phi = (1 - exp(-i w dt)) / (i w dt), |phi - 1| <= w dt / 2, and
    #    |Z_BE - Z| <= R_d (w tau)(w dt / 2) / (|1 + i w tau| (|1 + i w tau| - w tau w dt / 2))
    z = PARAMS.impedance(w)
    den = abs(1.0 + 1j * w * tau)
    bound = r_d * (w * tau) * (w * dt / 2.0) / (den * (den - w * tau * w * dt / 2.0))
    err = abs(z_measured - z)
    assert err <= bound
    assert err >= 0.9 * bound  # the bound is tight (first order in dt), not loose
    amp_err = abs(abs(z_measured) - abs(z)) * q1
    phase_err = abs(cmath.phase(z_measured) - cmath.phase(z))
    assert amp_err <= bound * q1
    assert phase_err <= math.asin(min(1.0, bound / abs(z)))
    print(f"sinusoid: |Z_BE - Z| = {err:.4g}, bound {bound:.4g}, |Z| = {abs(z):.4g}, "
          f"amplitude error {amp_err:.4g} dyn/cm^2, phase error {phase_err:.4g} rad")


@pytest.mark.parametrize("hold", [True, False])
def test_startup_ramp(hold):
    """The start-up's formulas (docs/boundary.md), with a linear P_V and a varying flux. Held (the
    authors'): P_wk stays at its initial value until t_on, the ramp goes to P_wk(0) and R_p Q is added
    in full; from t_on P_wk integrates by backward Euler from P_wk(0). Integrated: the ramp goes to the
    live P_Ao."""
    p_v = lambda t: mmhg_to_dyn_cm2(1.0 + 10.0 * t)  # noqa: E731  a known inlet
    q = lambda k: 1e-3 * (1.0 + math.sin(0.1 * k))  # noqa: E731
    p_wk0 = mmhg_to_dyn_cm2(1.2575)
    outlet = RCROutlet(PARAMS, p_wk_initial_dyn_cm2=p_wk0, t_on_s=0.08, equal_fraction=0.1, p_ventricle=p_v,
                       hold_during_startup=hold)
    c, r_d, r_p = PARAMS.c_cm5_dyn, PARAMS.r_d_dyn_s_cm5, PARAMS.r_p_dyn_s_cm5
    dt, p_wk, q_last, k = 1e-3, p_wk0, 0.0, 0  # p_wk, q_last: the network by hand
    while outlet.t_s < 0.1 - 1e-12:
        t, p_out = outlet.t_s, outlet.outlet_pressure_dyn_cm2()
        if t < 0.008 - 1e-12:
            assert p_out == pytest.approx(p_v(t), rel=1e-14)
        elif t < 0.08 - 1e-12:
            s = (t - 0.008) / 0.072
            proximal = r_p * q_last if hold else s * r_p * q_last  # held: R_p Q in full, as the authors add it
            assert p_out == pytest.approx((1 - s) * p_v(0.008) + s * p_wk + proximal, rel=1e-12)
            assert hold == (p_wk == p_wk0)
        else:
            assert p_out == pytest.approx(p_wk + r_p * q_last, rel=1e-14)
        outlet.advance(dt, q(k))
        if not hold or t >= 0.08 - 1e-12:
            p_wk = (c / dt * p_wk + q(k)) / (c / dt + 1.0 / r_d)
        q_last, k = q(k), k + 1
        assert outlet.p_wk_dyn_cm2 == pytest.approx(p_wk, rel=1e-14)


def test_checkpoint_round_trip():
    a = RCROutlet(PARAMS)
    for k in range(100):
        a.advance(1e-4, 1e-3 * math.sin(k))
    state = a.state_dict()
    b = RCROutlet(PARAMS)
    b.load_state_dict(dict(state))
    for k in range(10):
        assert a.advance(1e-4, 2e-3) == b.advance(1e-4, 2e-3)
    other = RCROutlet(RCRParameters(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="checkpoint"):
        other.load_state_dict(state)


def test_outlet_config_given_and_derived():
    cfg = parse_section(OutletConfig, {}, "scene.toml", "outlet")
    assert cfg.rcr_parameters().r_p_dyn_s_cm5 == pytest.approx(1.3769e5, rel=1e-3)
    given = parse_section(OutletConfig, {"parameters": "given", "r_p_dyn_s_cm5": 1.3e4, "c_cm5_dyn": 1e-7,
                                         "r_d_dyn_s_cm5": 2.1e6}, "scene.toml", "outlet")
    assert given.rcr_parameters() == RCRParameters(1.3e4, 1e-7, 2.1e6)
    outlet = given.build(0.32)
    assert outlet.t_on_s == pytest.approx(0.08)
    with pytest.raises(ConfigError, match=r"scene.toml \[outlet\].*given"):
        parse_section(OutletConfig, {"parameters": "given"}, "scene.toml", "outlet")
