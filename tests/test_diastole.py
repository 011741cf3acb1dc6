"""zfwarp.analysis.diastole: the closure's verdict and the diastolic reading rule on constructed cycles
whose closure, closed phase, leak and load are known in closed form, and the closed phase's mechanics of
a sheet stretched by a known factor at each snapshot."""

import math

import numpy as np
import pytest
from test_analysis import B, C, DN, E, MU, Q0, Q2, Q3, RHO, A, D, R, S, T, exact, sheet, waveforms

from zfwarp.analysis.cycle import cycle_metrics
from zfwarp.analysis.diastole import (
    RULE_END_OF_DIASTOLE,
    RULE_NO_CLOSURE,
    RULE_NO_SNAPSHOT,
    SEALED_LEAK_FRACTION,
    closed_phase_csv,
    closed_phase_mechanics,
    closure_lines,
    judge_closure,
    reading_instant,
    reading_lines,
)

DT = T / 3200.3                      # samples miss every event: events are found to within one


def cycle(series=None, **kw):
    t = np.arange(1, 6401) * DT
    return cycle_metrics(series if series is not None else waveforms(t, **kw), T, R, RHO, MU)


def leaky(height):
    """The test series with the last negative lobe scaled so that the closed phase leaks ``height`` ml/s."""
    t = np.arange(1, 6401) * DT
    series = waveforms(t)
    tau = np.mod(t, T)
    extra = np.where((tau >= D) & (tau <= T), (height - Q3) * np.sin(np.pi * (tau - D) / (T - D)), 0.0)
    return {**series, "q_valve_ml_s": series["q_valve_ml_s"] - extra}


def test_the_closed_phase_ends_at_the_cycles_end_and_its_peak_load_is_the_lobes():
    got = cycle()
    # the closing load DN sin(pi (tau - E) / (T + S - E)) runs into the next cycle: no reopening in it
    assert got["closed_phase_end_s"] == 2 * T and got["diastole_s"] == 2 * T
    assert got["peak_load_s"] == pytest.approx(T + 0.5 * (E + T + S), abs=DT)


def test_a_systole_that_starts_before_the_cycle_ends_ends_the_closed_phase():
    shift = S + 0.005                     # systole starts 5 ms before each cycle
    t = np.arange(1, 6401) * DT
    got = cycle_metrics({**waveforms(t + shift), "t_s": t}, T, R, RHO, MU)
    assert got["closed_phase_end_s"] == pytest.approx(2 * T - 0.005, abs=DT)
    assert got["diastole_s"] == got["closed_phase_end_s"]


def test_a_sealed_valve_its_leak_and_mean_flow():
    metrics = cycle()
    got = judge_closure(metrics)
    want = exact()
    leak_nl = want["regurgitant_volume_nl"]
    # closed from C to the cycle's end, and from the cycle's start to its systole at S
    assert got["closed_phase_s"] == pytest.approx(T - C + S, abs=DT)
    assert got["leak_volume_nl"] == pytest.approx(leak_nl, rel=1e-5)
    assert got["leak_mean_flow_nl_s"] == pytest.approx(leak_nl / (T - C + S), rel=2e-3)
    assert got["leak_fraction_of_forward"] == pytest.approx(leak_nl / want["forward_volume_nl"], rel=1e-5)
    assert got["closing_volume_nl"] == pytest.approx(want["closing_volume_nl"], rel=1e-5)
    assert got["closure_s"] == pytest.approx(T + C, abs=DT)
    assert 0 < got["leak_fraction_of_forward"] < SEALED_LEAK_FRACTION and got["verdict"] == "sealed"
    assert "not the paper's" in got["threshold"] and "2%" in got["threshold"]
    assert closure_lines(got)[0].endswith(": sealed")


def test_the_verdict_turns_at_the_threshold():
    forward = 2 * Q0 * (B - A) / np.pi
    # the closed phase's leak 2 (h (T - D) - Q2 (D - C)) / pi as a fraction of the forward volume
    at_threshold = (SEALED_LEAK_FRACTION * forward * np.pi / 2 + Q2 * (D - C)) / (T - D)
    below, above = (judge_closure(cycle(leaky(at_threshold * f))) for f in (0.99, 1.01))
    assert below["verdict"] == "sealed" and above["verdict"] == "leaks"
    assert below["leak_fraction_of_forward"] == pytest.approx(0.99 * SEALED_LEAK_FRACTION, rel=0.02)


def test_a_valve_that_never_closes_is_no_closure_and_read_at_peak_load():
    t = np.arange(1, 6401) * DT
    series = waveforms(t)
    never = np.where(np.mod(t, T) > B, -np.abs(series["q_valve_ml_s"]) - 1e-4, series["q_valve_ml_s"])
    metrics = cycle({**series, "q_valve_ml_s": never})
    got = judge_closure(metrics)
    assert got["verdict"] == "no closure" and got["closure_s"] is None and got["closing_volume_nl"] is None
    assert got["closed_phase_s"] == pytest.approx(T - B + S, abs=DT)       # from the flow's reversal
    assert metrics["diastole_s"] is None
    snaps = T + np.arange(0, 321) * 1e-3
    reading = reading_instant(metrics, snaps)
    assert reading["rule"] == RULE_NO_CLOSURE and "diastole" not in reading["rule"]
    assert reading["t_s"] == pytest.approx(T + 0.22, abs=1e-12)         # the load's peak, (E + T + S) / 2
    assert closure_lines(got)[0].startswith("no closure")


def test_the_reading_is_the_last_snapshot_of_the_closed_phase():
    metrics = cycle()
    # every 7 ms from 1 ms into the cycle, and one a few ulps past its end (a step's time): that one
    snaps = np.r_[T + 0.001 + np.arange(0, 45) * 0.007, 2 * T + 1e-12, 2 * T + 0.004]
    got = reading_instant(metrics, snaps)
    assert got == {"index": 45, "t_s": 2 * T + 1e-12, "rule": RULE_END_OF_DIASTOLE}
    got = reading_instant(metrics, snaps[:45])
    assert got["index"] == 44 and got["t_s"] == pytest.approx(T + 0.001 + 44 * 0.007, rel=1e-15)
    # no snapshot between closure and the end: the nearest, and said so
    sparse = np.array([T + 0.1, 2 * T + 0.05])
    got = reading_instant(metrics, sparse)
    assert got["index"] == 1 and got["rule"] == RULE_NO_SNAPSHOT


def test_the_closed_phase_mechanics_of_a_sheet_stretched_by_a_known_factor():
    t = np.arange(1, 6501) * DT                                # past the cycle's end, so the load there is a sample's
    series = waveforms(t)
    metrics = cycle(series)
    model = sheet()
    model.metadata["thickness_um"] = 6.0
    snaps_t = T + np.arange(0, 33) * 0.01                      # 0.32 ... 0.64 s
    factor = 1.0 + 0.1 * (snaps_t - T)                         # circumferential chords grow with t
    positions = model.points_cm[None] * np.stack([factor, factor, np.ones_like(factor)], axis=1)[:, None, :]
    saved = {"t_s": snaps_t, "point_index": np.arange(model.n_points), "positions_cm": positions}
    got = closed_phase_mechanics(model, saved, series, metrics)
    table, band, reading = got["closed_phase"], got["band"], got["reading"]
    inside = (snaps_t >= metrics["closure_s"]) & (snaps_t <= 2 * T + 1e-9)
    assert table["t_s"] == pytest.approx(snaps_t[inside].tolist(), rel=1e-15)
    # the load is the closing lobe (the gradient lobe is over by then), linear between samples
    tau = snaps_t[inside] - T
    load = DN * np.sin(np.pi * (tau - E) / (T + S - E))
    assert table["load_mmhg"] == pytest.approx(load, abs=1e-5)
    assert table["stretch_circ_mean"] == pytest.approx(1.2 * factor[inside], rel=1e-12)
    assert table["stretch_radial_mean"] == pytest.approx(np.full(inside.sum(), 1.5), rel=1e-12)
    # circumferential stress kappa (e^(eta (1.2 f - 1)) - 1) / (w t), the widths unchanged
    width = np.array([0.5, 1.0, 1.0, 0.5]) * 1e-4
    stress = 3e-3 * np.expm1(10.0 * (1.2 * factor[inside] - 1.0)) * np.mean(1 / width) / 6e-4
    assert table["stress_circ_mean"] == pytest.approx(stress, rel=1e-12)
    assert band["stress_circ_mean"] == pytest.approx([stress.min(), stress.max()], rel=1e-12)
    assert band["load_mmhg"] == [min(table["load_mmhg"]), max(table["load_mmhg"])]
    assert reading["t_s"] == pytest.approx(2 * T) and reading["rule"] == RULE_END_OF_DIASTOLE
    assert reading["stress_circ_mean"] == table["stress_circ_mean"][-1]
    assert reading["load_mmhg"] == pytest.approx(table["load_mmhg"][-1], rel=1e-15)
    csv = closed_phase_csv(got).splitlines()
    assert csv[0].startswith("t_s,load_mmhg,stretch_circ_mean") and len(csv) == 1 + inside.sum()
    assert float(csv[-1].split(",")[0]) == pytest.approx(2 * T, rel=1e-8)
    lines = reading_lines(got)
    assert "0.6400 s" in lines[0] and RULE_END_OF_DIASTOLE in lines[0] and len(lines) == 2 + 6
    assert math.isclose(band["stretch_circ_mean"][1], 1.2 * factor[-1], rel_tol=1e-12)
