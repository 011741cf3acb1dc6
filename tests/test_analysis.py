"""zfwarp.analysis: cycle metrics of waveforms with closed-form integrals, leaflet mechanics of a
hand-built sheet and of a small valve against the builder's own estimator."""

import math

import numpy as np
import pytest

from zfwarp.analysis.cycle import AnalysisError, cycle_metrics
from zfwarp.analysis.mechanics import leaflet_mechanics, mechanics_means
from zfwarp.analysis.paper import PAPER_VALUES, comparison, comparison_table
from zfwarp.structure.model import DIRECTION_CIRC, DIRECTION_RADIAL, KIND_LEAFLET, LAW_EXPONENTIAL, StructureModel
from zfwarp.valve.build import build_valve
from zfwarp.valve.config import ValveConfig

T = 0.32
# one cycle (tau = t - cycle start): P_V - P_Ao turns positive at S and negative at E; the valve flow is a
# forward sine lobe on [A, B], the closing lobe on [B, C] (closure at C), then a small positive and a
# larger negative lobe (net leak) to the cycle's end
S, A, E, B, C, D = 0.010, 0.020, 0.110, 0.150, 0.170, 0.220
Q0, Q1, Q2, Q3 = 5.0e-3, 0.6e-3, 0.02e-3, 0.05e-3           # ml/s
G, DN = 0.6, 0.9                                            # mmHg: gradient lobe, closing load
P0, P1 = 1.1, 0.8                                           # mmHg: aortic mean and amplitude
R, RHO, MU = 181.5e-4, 1.0, 0.04


def lobe(tau, start, end, height):
    inside = (tau >= start) & (tau <= end)
    return np.where(inside, height * np.sin(np.pi * (tau - start) / (end - start)), 0.0)


def waveforms(t, first_cycle_scale=1.5):
    tau = np.mod(t, T)
    scale = np.where(t < T, first_cycle_scale, 1.0)          # cycle 0 differs, so picking a cycle shows
    q = scale * (lobe(tau, A, B, Q0) - lobe(tau, B, C, Q1) + lobe(tau, C, D, Q2) - lobe(tau, D, T, Q3))
    closing_load = lobe(tau, E, T + S, DN) + lobe(tau + T, E, T + S, DN)   # wraps into the next cycle
    dp = lobe(tau, S, E, G) - closing_load
    p_ao = P0 + P1 * np.cos(2 * np.pi * tau / T)
    return {"t_s": t, "p_v_mmhg": p_ao + dp, "p_ao_mmhg": p_ao, "q_valve_ml_s": q}


def exact():
    """The metrics of the second cycle in closed form (CGS; volumes ml, flows ml/s)."""
    forward = 2 * Q0 * (B - A) / np.pi
    closing = 2 * Q1 * (C - B) / np.pi
    leak = 2 * Q3 * (T - D) / np.pi - 2 * Q2 * (D - C) / np.pi
    width = T + S - E
    dp_integral = 2 * G * (E - S) / np.pi - DN * width / np.pi * (1 - np.cos(np.pi * (B - E) / width))
    return {"stroke_volume_nl": (forward - closing - leak) * 1e6, "forward_volume_nl": forward * 1e6,
            "closing_volume_nl": closing * 1e6, "regurgitant_volume_nl": leak * 1e6,
            "q_max_ul_s": Q0 * 1e3, "q_mean_ul_s": forward / (B - S) * 1e3,
            "p_ao_min_mmhg": P0 - P1, "p_ao_max_mmhg": P0 + P1, "p_ao_mean_mmhg": P0,
            "gradient_peak_mmhg": G, "gradient_mean_mmhg": dp_integral / (B - S),
            "systole_start_s": T + S, "systole_end_s": T + B, "peak_systole_s": T + (A + B) / 2,
            "closure_s": T + C, "diastole_s": 2 * T}


def metrics(t, **kw):
    return cycle_metrics(waveforms(t, **kw), T, R, RHO, MU)


def test_second_cycle_metrics_match_the_closed_form():
    dt = T / 3200.3
    t = np.arange(1, 6401) * dt                # samples miss every event instant: they are interpolated
    got = metrics(t)
    assert got["cycle"] == 2 and got["cycle_start_s"] == T and got["cycle_end_s"] == 2 * T
    # the sampling sets the tolerances: an event between samples where the waveform has a kink is
    # found to within a sample (times, and the means over the systolic window, to dt / window);
    # volumes and extrema to the trapezoid rule's O(dt^2)
    for key, value in exact().items():
        if key in ("systole_start_s", "systole_end_s", "peak_systole_s", "closure_s", "diastole_s"):
            assert got[key] == pytest.approx(value, abs=dt), key
        elif key in ("q_mean_ul_s", "gradient_mean_mmhg"):
            assert got[key] == pytest.approx(value, rel=dt / (B - S)), key
        else:
            assert got[key] == pytest.approx(value, rel=1e-5), key
    # Re = rho (Q / pi r^2) r / mu
    assert got["re_max"] == pytest.approx(RHO * Q0 / (np.pi * R * MU), rel=1e-5)
    assert got["re_mean"] / got["re_max"] == pytest.approx(got["q_mean_ul_s"] / got["q_max_ul_s"], rel=1e-12)


def test_systole_may_start_before_the_cycle_does():
    dt, shift = T / 3200.3, S + 0.005                      # systole starts 5 ms before each cycle
    t = np.arange(1, 6401) * dt
    got = cycle_metrics({**waveforms(t + shift), "t_s": t}, T, R, RHO, MU)
    want = exact()
    assert got["systole_start_s"] == pytest.approx(T - 0.005, abs=dt)
    assert got["closure_s"] == pytest.approx(want["closure_s"] - shift, abs=dt)
    assert got["diastole_s"] == pytest.approx(2 * T - 0.005, abs=dt)      # the next systole starts then
    for key in ("stroke_volume_nl", "forward_volume_nl", "closing_volume_nl", "regurgitant_volume_nl"):
        assert got[key] == pytest.approx(want[key], rel=1e-5), key
    assert got["gradient_mean_mmhg"] == pytest.approx(want["gradient_mean_mmhg"], rel=dt / (B - S))


def test_a_series_that_starts_in_systole_starts_its_systole_there():
    """A run's first cycle: the outlet starts at P_V, so P_V - P_Ao is positive from the first sample."""
    dt, shift = T / 3200.3, S + 0.002                      # the series begins 2 ms into systole
    t = np.arange(0, 3202) * dt
    got = cycle_metrics({**waveforms(t + T + shift), "t_s": t}, T, R, RHO, MU, cycle=1)
    assert got["systole_start_s"] == pytest.approx(0.0, abs=1e-12)
    assert got["forward_volume_nl"] == pytest.approx(exact()["forward_volume_nl"], rel=1e-5)


def test_the_papers_flows_give_the_papers_reynolds_numbers():
    # the paper's Re_max, Re_mean (2.30, 1.25) follow from its Q_max, Q_mean (5.25, 2.85 ul/s) and r
    got = metrics(np.arange(1, 6401) * T / 3200.3)
    scale_max = PAPER_VALUES["q_max_ul_s"] / got["q_max_ul_s"]
    scale_mean = PAPER_VALUES["q_mean_ul_s"] / got["q_mean_ul_s"]
    assert round(got["re_max"] * scale_max, 2) == PAPER_VALUES["re_max"]
    assert round(got["re_mean"] * scale_mean, 2) == PAPER_VALUES["re_mean"]


def test_cycle_selection_and_partial_cycles():
    t = np.arange(1, 6401) * T / 3200.3
    first = cycle_metrics(waveforms(t), T, R, RHO, MU, cycle=1)
    assert first["stroke_volume_nl"] == pytest.approx(1.5 * exact()["stroke_volume_nl"], rel=1e-5)
    assert first["systole_start_s"] == pytest.approx(S, abs=T / 3200.3)
    assert cycle_metrics(waveforms(t), T, R, RHO, MU, cycle=-2)["cycle"] == 1
    with pytest.raises(AnalysisError, match="cycles 1 to 2"):
        cycle_metrics(waveforms(t), T, R, RHO, MU, cycle=3)
    with pytest.raises(AnalysisError, match="cycles count from 1"):
        cycle_metrics(waveforms(t), T, R, RHO, MU, cycle=0)
    with pytest.raises(AnalysisError, match="no complete cycle"):
        metrics(t[t < 0.9 * T])


def test_no_forward_flow_and_no_closure_are_errors():
    t = np.arange(1, 3300) * T / 3200.3
    series = waveforms(t)
    with pytest.raises(AnalysisError, match="no forward flow"):
        cycle_metrics({**series, "q_valve_ml_s": -np.abs(series["q_valve_ml_s"])}, T, R, RHO, MU)
    with pytest.raises(AnalysisError, match="does not turn negative"):
        cycle_metrics({**series, "q_valve_ml_s": np.abs(series["q_valve_ml_s"])}, T, R, RHO, MU)


def test_a_valve_that_never_seals_counts_all_backflow_as_regurgitant():
    t = np.arange(1, 6401) * T / 3200.3
    series = waveforms(t)
    tau = np.mod(t, T)
    leaky = np.where(tau > B, -np.abs(series["q_valve_ml_s"]) - 1e-4, series["q_valve_ml_s"])
    got = cycle_metrics({**series, "q_valve_ml_s": leaky}, T, R, RHO, MU)
    assert got["closure_s"] is None and got["closing_volume_nl"] is None
    assert got["regurgitant_volume_nl"] == pytest.approx(got["forward_volume_nl"] - got["stroke_volume_nl"], rel=1e-12)
    backward = 2 * Q1 * (C - B) / np.pi + 2 * (Q2 * (D - C) + Q3 * (T - D)) / np.pi + 1e-4 * (T - B)
    assert got["regurgitant_volume_nl"] == pytest.approx(backward * 1e6, rel=1e-4)


def test_comparison_table_lists_every_paper_value_with_its_basis():
    rows = comparison({"stroke_volume_nl": 266.0 * 1.1, "q_max_ul_s": None, "re_max": 2.3, "re_mean": 1.0},
                      ("stroke_volume_nl", "q_max_ul_s"))
    lines = comparison_table(rows).splitlines()
    assert len(lines) == 1 + len(PAPER_VALUES)
    line = {row.split()[0]: row.split() for row in lines[1:]}
    assert line["stroke_volume_nl"][3:] == ["+10.0%", "calibrated"]
    assert line["q_max_ul_s"][1] == "-" and line["q_max_ul_s"][-1] == "calibrated"
    # a Reynolds number follows from its flow: calibrated with Q_max, predicted with Q_mean
    assert line["re_max"][-1] == "calibrated" and line["re_mean"][-1] == "predicted"
    assert rows["re_mean"]["relative_difference"] == pytest.approx(1.0 / 1.25 - 1.0, rel=1e-12)
    assert all(row[-1] == "predicted" for key, row in line.items() if "stress" in key or "stretch" in key)
    assert {r["basis"] for r in comparison({}, None).values()} == {"undeclared"}


# --- mechanics ---------------------------------------------------------------------------------------

def sheet(n=8, kk=4, stretch=(1.2, 1.5), spacing=(2e-4, 1e-4), kappa=(3e-3, 1e-3), eta=(10.0, 4.0), layers=1):
    """A cylinder of fibres (j around, k along z): every circumferential link a chord of length
    spacing[0], every radial link spacing[1] long, each at its stretch; one leaflet layer as a model."""
    j, k = np.meshgrid(np.arange(n), np.arange(kk), indexing="ij")
    jk = np.stack([j.ravel(), k.ravel()], axis=1)
    radius = spacing[0] / (2 * np.sin(np.pi / n))
    theta = 2 * np.pi * jk[:, 0] / n
    points = np.stack([radius * np.cos(theta), radius * np.sin(theta), jk[:, 1] * spacing[1]], axis=1)
    idx = lambda jj, kk_: (jj % n) * kk + kk_
    circ = np.stack([idx(jk[:, 0], jk[:, 1]), idx(jk[:, 0] + 1, jk[:, 1])], axis=1)
    low = jk[jk[:, 1] < kk - 1]
    radial = np.stack([idx(low[:, 0], low[:, 1]), idx(low[:, 0], low[:, 1] + 1)], axis=1)
    ends = np.concatenate([circ, radial])
    direction = np.repeat([DIRECTION_CIRC, DIRECTION_RADIAL], [len(circ), len(radial)])
    m = len(ends)
    return StructureModel(
        points_cm=points, point_layer=np.zeros(n * kk, int), point_jk=jk, point_kind=np.full(n * kk, KIND_LEAFLET),
        point_fixed=np.zeros(n * kk, bool), link_ends=ends, link_law=np.full(m, LAW_EXPONENTIAL),
        link_rest_length_cm=np.where(direction == 0, spacing[0] / stretch[0], spacing[1] / stretch[1]),
        link_kappa_dyn=np.where(direction == 0, kappa[0], kappa[1]), link_eta=np.where(direction == 0, *eta),
        link_direction=direction, target_point=np.zeros(0, int), target_stiffness_dyn_cm=np.zeros(0),
        target_position_cm=np.zeros((0, 3)), loaded_points_cm=points, loaded_jk=jk,
        metadata={"n_layers": layers})


def test_a_uniformly_stretched_sheet_has_the_stress_and_modulus_of_its_links():
    model = sheet()
    thickness = 6e-4
    got = leaflet_mechanics(model, model.points_cm, thickness_cm=thickness)
    # circumferential: tension kappa (e^(eta 0.2) - 1) over the width the row stands for, the radial
    # spacing (half of it on the first and last rows)
    width_c = np.array([0.5, 1.0, 1.0, 0.5]) * 1e-4
    tau_c, slope_c = 3e-3 * math.expm1(10.0 * 0.2), 3e-3 * 10.0 * math.exp(10.0 * 0.2)
    assert np.allclose(got["stretch_circ"], 1.2, rtol=1e-12)
    assert np.allclose(got["stress_circ_dyn_cm2"], tau_c / (width_c * thickness), rtol=1e-12)
    assert np.allclose(got["modulus_circ_dyn_cm2"], slope_c / (width_c * thickness), rtol=1e-12)
    assert got["stress_circ_mean"] == pytest.approx(tau_c / thickness * np.mean(1 / width_c), rel=1e-12)
    # radial: the width is the circumferential spacing everywhere
    tau_r, slope_r = 1e-3 * math.expm1(4.0 * 0.5), 1e-3 * 4.0 * math.exp(4.0 * 0.5)
    assert got["stretch_radial_mean"] == pytest.approx(1.5, rel=1e-12)
    assert got["stress_radial_mean"] == pytest.approx(tau_r / (2e-4 * thickness), rel=1e-12)
    assert got["modulus_radial_mean"] == pytest.approx(slope_r / (2e-4 * thickness), rel=1e-12)
    # per link: a circumferential link of the second row carries tau_c over the full width
    link = 0 * 4 + 1
    assert got["link_stress_dyn_cm2"][link] == pytest.approx(tau_c / (1e-4 * thickness), rel=1e-12)
    assert got["link_modulus_dyn_cm2"][link] == pytest.approx(slope_c / (1e-4 * thickness), rel=1e-12)
    assert np.allclose(got["link_stretch"], np.where(model.link_direction == 0, 1.2, 1.5), rtol=1e-12)


def test_a_layer_carries_its_share_of_the_thickness():
    # the same sheet as one of three layers carrying a third of the tension each: the same stress
    one = leaflet_mechanics(sheet(), sheet().points_cm, thickness_cm=6e-4)
    third = sheet(kappa=(1e-3, 1e-3 / 3), layers=3)
    three = leaflet_mechanics(third, third.points_cm, thickness_cm=6e-4)
    for key in ("stress_circ_mean", "modulus_circ_mean", "stress_radial_mean", "modulus_radial_mean"):
        assert three[key] == pytest.approx(one[key], rel=1e-12), key


def test_the_means_are_surface_integrals_over_the_free_points():
    # a cylinder of 8 columns with rows at z = 0, 1, 3, 6 um: row 0 fixed (the annulus), row 2's
    # circumferential links compressed to 0.9 (slack), the others at 1.2
    n, z_cm = 8, np.array([0.0, 1.0, 3.0, 6.0]) * 1e-4
    model = sheet(n=n, kk=4, layers=1)
    j, k = model.point_jk.T
    model.points_cm[:, 2] = z_cm[k]
    model.point_fixed[:] = k == 0
    ends = model.link_ends
    length = np.linalg.norm(model.points_cm[ends[:, 1]] - model.points_cm[ends[:, 0]], axis=1)
    circ_stretch = np.where(k[ends[:, 0]] == 2, 0.9, 1.2)
    model.link_rest_length_cm[:] = length / np.where(model.link_direction == 0, circ_stretch, 1.5)
    thickness = 6e-4
    got = leaflet_mechanics(model, model.points_cm, thickness_cm=thickness)
    # by hand: |X[j+1] - X[j-1]| = c for every point, the k differences are 3, 5 and 3 um on rows 1, 2,
    # 3 (the free edge stands in for its missing neighbour, m = 1/2), so the areas are c x (3/4, 5/4,
    # 3/2) um; the circumferential widths are 1.5, 2.5 and 1.5 um
    area_um = np.array([0.75, 1.25, 1.5])
    width_cm = np.array([1.5, 2.5, 1.5]) * 1e-4
    tau_c = 3e-3 * math.expm1(10.0 * 0.2)
    stress = np.array([tau_c, 0.0, tau_c]) / (width_cm * thickness)
    assert got["stress_circ_mean"] == pytest.approx((area_um * stress).sum() / area_um.sum(), rel=1e-12)
    assert got["stretch_circ_mean"] == pytest.approx((area_um * [1.2, 0.9, 1.2]).sum() / area_um.sum(), rel=1e-12)
    # the plain mean skips the slack row and counts the fixed row (width 0.5 um): four times the weight
    assert got["stress_circ_point_mean"] == pytest.approx(
        np.mean(np.r_[tau_c / (0.5e-4 * thickness), stress[[0, 2]]]), rel=1e-12)
    chord = 2 * (2e-4 / (2 * np.sin(np.pi / n))) * np.sin(2 * np.pi / n)
    assert got["area_cm2"][0] == pytest.approx(np.r_[0.0, area_um * 1e-4 * chord], rel=1e-12)


def test_a_compressed_fibre_has_no_stress_and_slack_points_leave_the_mean():
    model = sheet(stretch=(0.9, 1.5))
    got = leaflet_mechanics(model, model.points_cm, thickness_cm=6e-4)
    assert (got["stress_circ_dyn_cm2"] == 0).all() and got["stress_circ_mean"] == 0.0
    assert got["stretch_circ_mean"] == pytest.approx(0.9, rel=1e-12)
    assert got["stress_radial_mean"] > 0.0
    with pytest.raises(AnalysisError, match="thickness"):
        leaflet_mechanics(model, model.points_cm)


@pytest.fixture(scope="module")
def small_valves():
    return {split: build_valve(ValveConfig(n_circumferential=24, split_links=split), None) for split in (False, True)}


def test_mechanics_at_the_loaded_configuration_equal_the_builders(small_valves):
    built = small_valves[False]
    model = built.model
    x = model.points_cm.copy()
    layer0 = (model.point_layer == 0) & (model.point_jk[:, 0] >= 0)
    x[layer0] = built.x_loaded[model.point_jk[layer0, 0] * built.mesh.k_max + model.point_jk[layer0, 1]]
    got = leaflet_mechanics(model, x)
    assert got["grid_points"].shape == (24, 5)
    est = built.estimate
    for key, ref in (("stress_circ_dyn_cm2", est.stress_circ), ("stress_radial_dyn_cm2", est.stress_radial),
                     ("modulus_circ_dyn_cm2", est.modulus_circ), ("modulus_radial_dyn_cm2", est.modulus_radial)):
        assert np.allclose(np.nan_to_num(got[key]), ref, rtol=1e-12, atol=0.0), key
    s = built.summary  # the builder's means are the plain (June 2024) ones
    assert got["stress_circ_point_mean"] == pytest.approx(s["mean_stress_circ"], rel=1e-12)
    assert got["modulus_circ_point_mean"] == pytest.approx(s["mean_tangent_modulus_circ"], rel=1e-12)
    assert got["stress_radial_point_mean"] == pytest.approx(s["mean_stress_radial"], rel=1e-12)
    assert got["modulus_radial_point_mean"] == pytest.approx(s["mean_tangent_modulus_radial"], rel=1e-12)
    # the law was derived there at the design stretches
    assert got["stretch_circ_mean"] == pytest.approx(1.15, rel=1e-12)
    assert got["stretch_radial_mean"] == pytest.approx(1.54, rel=1e-12)
    assert set(mechanics_means(got)) <= set(PAPER_VALUES)


def test_split_fibres_count_as_their_grid_links(small_valves):
    plain, split = (leaflet_mechanics(b.model, b.model.points_cm) for b in (small_valves[False], small_valves[True]))
    assert small_valves[True].model.n_points > small_valves[False].model.n_points
    for key in ("stretch_radial", "stress_radial_dyn_cm2", "modulus_radial_dyn_cm2", "stress_circ_dyn_cm2"):
        assert np.allclose(split[key], plain[key], rtol=1e-12, atol=0.0, equal_nan=True), key
    # every piece of a split fibre is at its fibre's strain in the built configuration
    pieces = ~np.isnan(split["link_stress_dyn_cm2"])
    assert pieces.sum() > 0 and np.isfinite(split["link_stretch"]).all()


def test_other_layers_and_a_missing_layer():
    built = build_valve(ValveConfig(n_circumferential=12, n_layers=2), None)
    m = built.model
    # layer 1 is layer 0 moved rigidly per cusp: its points see the same stretches (not the same areas
    # beside the commissures, whose j +- 1 neighbours belong to the two cusps)
    same = leaflet_mechanics(m, m.points_cm, layer=1)
    assert same["stretch_radial_point_mean"] == pytest.approx(
        leaflet_mechanics(m, m.points_cm)["stretch_radial_point_mean"], rel=1e-9)
    with pytest.raises(AnalysisError, match="layer 5"):
        leaflet_mechanics(m, m.points_cm, layer=5)
