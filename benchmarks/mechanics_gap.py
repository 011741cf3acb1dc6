"""The leaflet mechanics at diastole against the paper's, from committed runs: load, stretch
distributions, layers and thickness, the law's sensitivity, the averaging, resolution.

    python benchmarks/mechanics_gap.py [--out DIR] [--no-384]

Reads the coarse solid-cell scene's first-curve run (the only coarse run with leaflet positions,
structure.h5), the time series and summaries of the other committed runs, and builds the N = 384
valve (about 2 minutes on 2 loaded cores; --no-384 skips it). Writes DIR/mechanics_gap.json and
DIR/mechanics_gap.txt (the printed tables). CGS throughout; pressures in mmHg where named so.
The runs' time series, structure and model are not in the tree any more: restore them from the
commit benchmarks/results/README.md names before running this.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import h5py
import numpy as np

from zfwarp.analysis.mechanics import leaflet_mechanics
from zfwarp.analysis.paper import PAPER_VALUES
from zfwarp.output.snapshots import read_snapshots
from zfwarp.structure.model import leaflet_layer_grid, load_h5

RESULTS = Path(__file__).resolve().parent / "results"
POINTWISE_RUN = RESULTS / "coarse_mask_two_cycles_first_curve-h100-2026-12-13" / "coarse_mask_two_cycles"
RUNS = {  # label: run directory with summary.json and timeseries.h5
    "coarse, first curve (positions stored)": POINTWISE_RUN,
    "coarse, first curve, authors' start-up": RESULTS / "coarse_mask_two_cycles_held_startup-h100-2026-12-13"
                                              / "coarse_mask_two_cycles",
    "coarse, second-cycle curve (docs table)": RESULTS / "coarse_mask_two_cycles_second_cycle_curve-h100-2026-12-14",
    "default scene, first curve (docs table)": RESULTS / "default_scene_calibrated_two_cycles-cpu-2026-12-13",
}
DESIGN_MMHG = 0.925          # the scenes' [valve] pressure_mmhg (paper: 0.92)
# the paper's design (built-valve) mean tangent moduli, its Methods
PAPER_DESIGN = {"modulus_circ_mean": 2.83e6, "modulus_radial_mean": 1.16e5}
ETA = {"circ": 57.456509400487398, "radial": 22.397200094241359}
DESIGN_STRETCH = {"circ": 1.15, "radial": 1.54}
KEYS = [f"{q}_{d}_mean" for q in ("stretch", "stress", "modulus") for d in ("circ", "radial")]

lines: list[str] = []


def say(text: str = "") -> None:
    print(text)
    lines.append(text)


def table(header: list[str], rows: list[list]) -> None:
    cells = [[c if isinstance(c, str) else f"{c:.4g}" for c in row] for row in rows]
    widths = [max(len(r[i]) for r in [header] + cells) for i in range(len(header))]
    for row in [header, ["-" * w for w in widths]] + cells:
        say("  ".join(c.ljust(w) for c, w in zip(row, widths)))
    say()


# --- 1. the load on the closed valve -------------------------------------------------------------------

def load_on_closed_valve() -> dict:
    say("1. Transvalvular load P_Ao - P_V (mmHg) in the reported cycle, against the design load "
        f"{DESIGN_MMHG} mmHg")
    out, rows = {}, []
    for label, run in RUNS.items():
        summary = json.loads((run / "summary.json").read_text())
        with h5py.File(run / "timeseries.h5", "r") as f:
            t, p_ao, p_v = (f[k][...] for k in ("t_s", "p_ao_mmhg", "p_v_mmhg"))
        load = p_ao - p_v
        c0, c1, closed_from = summary["cycle_start_s"], summary["cycle_end_s"], summary["closure_s"]
        at_diastole = float(np.interp(summary["diastole_s"], t, load))
        closed = (t >= closed_from) & (t <= c1)
        # the design pressure is the paper's mean gradient while P_Ao > P_V (its Methods): the same here
        cycle = (t >= c0) & (t <= c1)
        positive = cycle & (load > 0)
        row = {"diastole_s": summary["diastole_s"], "at_diastole_mmhg": at_diastole,
               "closed_phase_s": [closed_from, c1], "closed_phase_mean_mmhg": float(np.trapezoid(
                   load[closed], t[closed]) / (t[closed][-1] - t[closed][0])),
               "closed_phase_min_max_mmhg": [float(load[closed].min()), float(load[closed].max())],
               "mean_while_p_ao_above_p_v_mmhg": float(np.trapezoid(np.where(positive, load, 0.0)[cycle], t[cycle])
                                                       / np.trapezoid(positive[cycle].astype(float), t[cycle])),
               "stress_circ_point_mean": summary.get("stress_circ_mean"),
               "stress_radial_point_mean": summary.get("stress_radial_mean")}
        out[label] = row
        rows.append([label, row["at_diastole_mmhg"], row["at_diastole_mmhg"] / DESIGN_MMHG,
                     row["closed_phase_mean_mmhg"], f"{row['closed_phase_min_max_mmhg'][0]:.3f}.."
                     f"{row['closed_phase_min_max_mmhg'][1]:.3f}", row["mean_while_p_ao_above_p_v_mmhg"]])
    table(["run", "at diastole", "/ design", "closed-phase mean", "closed min..max", "mean while P_Ao>P_V"], rows)
    return out


# --- positions ---------------------------------------------------------------------------------------------

def positions_at(model, snapshot_index: int) -> tuple[np.ndarray, float]:
    saved = read_snapshots(POINTWISE_RUN / "structure.h5", ("point_index", "positions_cm"))
    x = np.array(model.points_cm, dtype=float)
    x[saved["point_index"]] = saved["positions_cm"][snapshot_index]
    return x, float(saved["t_s"][snapshot_index])


def loaded_positions(model) -> np.ndarray:
    """The model's open positions with layer 0's grid points at the construction's loaded configuration."""
    x = np.array(model.points_cm, dtype=float)
    grid = leaflet_layer_grid(model, 0)
    x[grid[model.loaded_jk[:, 0], model.loaded_jk[:, 1]]] = model.loaded_points_cm
    return x


def mechanics(model, x, layer=0):
    # split points stay at their open positions when only the grid is moved (the loaded configuration):
    # their pieces' strains overflow exp, and only the per-link outputs, unused here, read them
    with np.errstate(over="ignore", invalid="ignore"):
        return leaflet_mechanics(model, x, layer=layer)


def both_means(mech) -> dict:
    return {key: {"surface": mech[key], "point": mech[key.replace("_mean", "_point_mean")]} for key in KEYS}


# --- 2. stretch distributions --------------------------------------------------------------------------------

def stretch_distributions(fsi, loaded) -> dict:
    say("2. Per-point stretch of layer 0 over the free grid points: FSI at diastole, the construction's "
        "loaded configuration, the paper's means")
    out, rows = {}, []
    free = fsi["area_cm2"] > 0
    for d in ("circ", "radial"):
        for label, mech in (("FSI diastole", fsi), ("loaded (design)", loaded)):
            v = mech[f"stretch_{d}"][free]
            a = mech["area_cm2"][free]
            order = np.argsort(v)
            area_median = float(v[order][np.searchsorted(np.cumsum(a[order]), 0.5 * a.sum())])
            q = np.percentile(v, [5, 25, 50, 75, 95])
            out[f"{d} {label}"] = {"surface_mean": mech[f"stretch_{d}_mean"], "point_mean": float(v.mean()),
                                   "area_median": area_median, "percentiles_5_25_50_75_95": q.tolist(),
                                   "fraction_slack": float((v < 1.0).mean())}
            rows.append([d, label, mech[f"stretch_{d}_mean"], float(v.mean()), area_median, *q,
                         float((v < 1.0).mean())])
        rows.append([d, "paper (mean)", PAPER_VALUES[f"stretch_{d}_mean"], "", "", "", "", "", "", "", ""])
    table(["dir.", "configuration", "surface mean", "point mean", "area median", "p5", "p25", "p50", "p75", "p95",
           "slack frac."], rows)
    return out


def regions(fsi, loaded) -> dict:
    say("2b. Where the grid points and the area are (layer 0, free points; N = 192: 96 columns a leaflet, "
        "K = 33 rows): share of the points, share of the area, plain means of the per-point values there")
    out, rows = {}, []
    area = fsi["area_cm2"]
    n, kk = area.shape
    j = (np.arange(n) % (n // 2))[:, None]
    from_commissure = np.minimum(j, n // 2 - j) + np.zeros((1, kk), int)
    k = np.arange(kk)[None, :] + np.zeros((n, 1), int)
    masks = {"annulus rows k <= 3": k <= 3, "free-edge rows k >= K - 4": k >= kk - 4,
             "within 6 columns of a commissure": from_commissure <= 6,
             "belly (the rest)": (k > 3) & (k < kk - 4) & (from_commissure > 6)}
    for label, mech in (("FSI diastole", fsi), ("loaded (design)", loaded)):
        free = mech["area_cm2"] > 0
        for name, mask in masks.items():
            sel = mask & free
            row = {"points": float(sel.sum() / free.sum()),
                   "area": float(mech["area_cm2"][sel].sum() / mech["area_cm2"][free].sum())}
            for key in ("stretch_circ", "stretch_radial", "stress_circ_dyn_cm2", "stress_radial_dyn_cm2"):
                row[key] = float(np.nan_to_num(mech[key])[sel].mean())
            out[f"{label}: {name}"] = row
            rows.append([label, name, row["points"], row["area"], row["stretch_circ"], row["stretch_radial"],
                         row["stress_circ_dyn_cm2"], row["stress_radial_dyn_cm2"]])
    table(["configuration", "region", "points", "area", "stretch circ", "stretch radial", "stress circ",
           "stress radial"], rows)
    return out


# --- 3. layers, thickness, and what the paper's ratios imply -------------------------------------------------

def implied_strain(modulus, stress, eta):
    """E = eta (sigma + K) holds point by point and for any linear mean (E and sigma sum the same taut links
    with kappa e^x and kappa (e^x - 1) over w t); one link with K / sigma = 1 / (e^x - 1) has
    x = eta eps = ln(1 + 1 / (E / (eta sigma) - 1)). None where E / (eta sigma) <= 1 (no finite strain)."""
    excess = modulus / (eta * stress) - 1.0
    return math.log1p(1.0 / excess) / eta if excess > 0 else None


def layers_and_ratios(model, x_fsi, fsi) -> dict:
    say("3a. Layer by layer at diastole (FSI), surface means / plain point means; layer 0 is the paper's "
        "layer 1 (aortic side)")
    out, rows = {"layers": {}}, []
    per_layer = [fsi] + [mechanics(model, x_fsi, layer) for layer in (1, 2)]
    for layer, mech in enumerate(per_layer):
        out["layers"][layer] = both_means(mech)
        rows.append([f"layer {layer}"] + [f"{mech[k]:.4g} / {mech[k.replace('_mean', '_point_mean')]:.4g}"
                                          for k in KEYS])
    whole = {k: float(np.mean([m[k] for m in per_layer])) for k in KEYS}
    out["mean_of_three_layers"] = whole
    rows.append(["3 layers' mean"] + [f"{whole[k]:.4g}" for k in KEYS])
    rows.append(["paper"] + [f"{PAPER_VALUES[k]:.4g}" for k in KEYS])
    table(["layer"] + KEYS, rows)

    t_total = float(model.metadata["thickness_um"]) * 1e-4
    say(f"3b. Thickness: a layer's fibres carry kappa / {model.metadata['n_layers']} and are divided by the "
        f"layer's share t/3 = {t_total / 3 * 1e4:.4f} um: the same as the single-layer law over t = "
        f"{t_total * 1e4:.3f} um (the builder's and the authors' post-processing, which reads the FSI positions "
        "with the single-layer law and the total thickness). Dividing the layer's own tension by t instead "
        "gives a third:")
    third = {k: fsi[k] / 3.0 for k in KEYS if not k.startswith("stretch")}
    table(["quantity", "layer tension / t (surface mean)", "paper"],
          [[k, v, PAPER_VALUES[k]] for k, v in third.items()])
    out["layer_tension_over_total_thickness"] = third

    say("3c. Strain implied by the modulus-to-stress ratio, x = eta eps = ln(1 + 1/(E/(eta sigma) - 1)); the "
        "paper's three-digit values give an interval (rounding +-0.5 in the last digit)")
    rows, out["implied"] = [], {}
    for d in ("circ", "radial"):
        e, s, eta = PAPER_VALUES[f"modulus_{d}_mean"], PAPER_VALUES[f"stress_{d}_mean"], ETA[d]
        de, ds = 0.005 * 10 ** math.floor(math.log10(e)), 0.005 * 10 ** math.floor(math.log10(s))
        central, lowest = implied_strain(e, s, eta), implied_strain(e + de, s - ds, eta)
        highest = implied_strain(e - de, s + ds, eta)
        z = {name: implied_strain(fsi[f"modulus_{d}{suffix}"], fsi[f"stress_{d}{suffix}"], eta)
             for name, suffix in (("surface", "_mean"), ("point", "_point_mean"))}
        fmt = lambda v: "unbounded (E/sigma <= eta)" if v is None else f"{1 + v:.4f}"
        out["implied"][d] = {"paper_ratio": e / s, "eta": eta, "paper_stretch_central": None if central is None
                             else 1 + central, "paper_stretch_at_least": 1 + lowest,
                             "paper_stretch_at_most": None if highest is None else 1 + highest,
                             "zfwarp_surface": 1 + z["surface"], "zfwarp_point": 1 + z["point"],
                             "paper_stated": PAPER_VALUES[f"stretch_{d}_mean"]}
        rows.append([d, f"{e / s:.3f}", f"{eta:.3f}", fmt(central), f">= {1 + lowest:.4f}", fmt(highest),
                     f"{PAPER_VALUES[f'stretch_{d}_mean']}", fmt(z["surface"]), fmt(z["point"]),
                     f"{fsi[f'stretch_{d}_mean']:.4f}"])
    table(["dir.", "paper E/sigma", "eta", "paper: implied stretch", "interval low", "interval high",
           "paper stated", "zfwarp implied (surface)", "zfwarp implied (point)", "zfwarp measured (surface)"], rows)
    return out


# --- 4. the law's sensitivity and the nonlinearity of averaging ----------------------------------------------

def sensitivity(fsi, loaded) -> dict:
    say("4a. Sensitivity: d sigma / d lambda = E (the tangent modulus), so d ln sigma / d lambda = "
        "eta e^x / (e^x - 1) ~ eta; a stretch error d lambda multiplies the stress by ~exp(eta d lambda)")
    out, rows = {}, []
    for d, fraction in (("circ", 0.032), ("radial", 0.064)):
        eta, lam = ETA[d], PAPER_VALUES[f"stretch_{d}_mean"]
        dlam = fraction * lam
        out[d] = {"stretch_error_fraction": fraction, "d_lambda": dlam, "linear_relative_stress": eta * dlam,
                  "stress_factor": math.exp(eta * dlam), "factor_1_44_as_d_lambda": math.log(1.44) / eta,
                  "factor_0_52_as_d_lambda": math.log(0.52) / eta}
        rows.append([d, eta, f"{fraction:.1%}", dlam, eta * dlam, math.exp(eta * dlam),
                     math.log(1.44) / eta, math.log(0.52) / eta])
    table(["dir.", "eta", "stretch error", "d lambda", "eta d lambda", "stress factor exp(eta d lambda)",
           "d lambda for x1.44", "d lambda for x0.52"], rows)

    say("4b. Averaging: the mean stress against the law at the mean stretch, sigma(mean) = K (exp(eta (mean "
        "lambda - 1)) - 1), K = E/eta - sigma the mean kappa/(w t) of the taut links (both as surface means); "
        "and against the design")
    rows, out["averaging"] = [], {}
    for d in ("circ", "radial"):
        eta = ETA[d]
        for label, suffix in (("surface", "_mean"), ("point", "_point_mean")):
            s, e, lam = fsi[f"stress_{d}{suffix}"], fsi[f"modulus_{d}{suffix}"], fsi[f"stretch_{d}{suffix}"]
            k_mean = e / eta - s
            at_mean = k_mean * math.expm1(eta * (lam - 1.0))
            ratio_design = e / loaded[f"modulus_{d}{suffix}"]
            out["averaging"][f"{d} {label}"] = {"stress": s, "K": k_mean, "stress_at_mean_stretch": at_mean,
                                                "mean_over_at_mean": s / at_mean,
                                                "fsi_over_design_modulus": ratio_design}
            rows.append([d, label, s, lam, at_mean, s / at_mean, ratio_design])
        paper = PAPER_VALUES[f"modulus_{d}_mean"] / PAPER_DESIGN[f"modulus_{d}_mean"]
        out["averaging"][f"{d} paper"] = {"fsi_over_design_modulus": paper}
        rows.append([d, "paper", PAPER_VALUES[f"stress_{d}_mean"], PAPER_VALUES[f"stretch_{d}_mean"], "", "",
                     paper])
    table(["dir.", "mean", "stress", "mean stretch", "law at mean stretch", "mean / law at mean",
           "FSI / design modulus"], rows)
    return out


# --- 5. resolution and the N = 384 design ---------------------------------------------------------------------

def design_384() -> dict:
    from zfwarp.valve.build import build_valve
    from zfwarp.valve.config import ValveConfig

    built = build_valve(ValveConfig(n_circumferential=384), None)
    return both_means(mechanics(built.model, loaded_positions(built.model)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=RESULTS / "leaflet_mechanics_gap-cpu-2026-12-20")
    parser.add_argument("--no-384", action="store_true", help="skip building the N = 384 valve")
    args = parser.parse_args()
    needed = [POINTWISE_RUN / "model.h5", POINTWISE_RUN / "structure.h5", *(run / "timeseries.h5" for run in RUNS.values())]
    missing = [path for path in needed if not path.is_file()]
    if missing:
        raise SystemExit(f"{missing[0].relative_to(RESULTS.parent.parent)} (and {len(missing) - 1} more) missing: "
                         "restore the runs' files from the commit benchmarks/results/README.md names")

    result = {"load": load_on_closed_valve()}
    model = load_h5(POINTWISE_RUN / "model.h5")
    x_fsi, t_fsi = positions_at(model, 1)
    summary = json.loads((POINTWISE_RUN / "summary.json").read_text())
    say(f"Point-wise run: {POINTWISE_RUN.relative_to(RESULTS.parent.parent)}, snapshot t = {t_fsi:.4f} s "
        f"(summary's diastole_s {summary['diastole_s']:.4f} s)")
    fsi, loaded = mechanics(model, x_fsi), mechanics(model, loaded_positions(model))
    result["fsi_diastole"], result["loaded_192"] = both_means(fsi), both_means(loaded)
    result["stretch"] = stretch_distributions(fsi, loaded)
    result["regions"] = regions(fsi, loaded)
    result.update(layers_and_ratios(model, x_fsi, fsi))
    result["sensitivity"] = sensitivity(fsi, loaded)

    say("5. The means two ways (surface integral / plain mean over nonzero points) against the paper")
    designs = {"design N = 192 (the run's model)": result["loaded_192"]}
    if not args.no_384:
        result["loaded_384"] = designs["design N = 384 (built here)"] = design_384()
    rows = []
    for key in KEYS:
        row = [key, PAPER_VALUES[key]]
        for name in ("surface", "point"):
            v = result["fsi_diastole"][key][name]
            row += [v, f"{v / PAPER_VALUES[key] - 1:+.1%}"]
        rows.append(row)
    table(["FSI diastole, coarse first-curve run", "paper", "surface", "vs paper", "plain", "vs paper"], rows)
    rows = []
    for label, means in designs.items():
        for key, paper in PAPER_DESIGN.items():
            s, p = means[key]["surface"], means[key]["point"]
            rows.append([label, key, paper, s, f"{s / paper - 1:+.1%}", p, f"{p / paper - 1:+.1%}"])
    table(["design (loaded) configuration", "quantity", "paper", "surface", "vs paper", "plain", "vs paper"], rows)

    say("Runs without stored positions: their plain means, and the surface means they would have if the "
        "first-curve run's ratio surface / plain held for them (an estimate, not a measurement)")
    ratio = {k: result["fsi_diastole"][k]["surface"] / result["fsi_diastole"][k]["point"] for k in KEYS}
    rows, result["scaled_estimates"] = [], {}
    # the coarse runs share N, layers and grid with the point-wise run; the default scene (N = 96, one
    # layer, 20 um) does not, so its ratio would be a guess
    for label in [label for label in RUNS if label.startswith("coarse")][1:]:
        s = json.loads((RUNS[label] / "summary.json").read_text())
        est = {k: s[k] * ratio[k] for k in KEYS}
        result["scaled_estimates"][label] = {"point": {k: s[k] for k in KEYS}, "scaled": est}
        rows.append([label] + [f"{s[k]:.4g} -> {est[k]:.4g} ({est[k] / PAPER_VALUES[k] - 1:+.0%})" for k in KEYS])
    table(["run: plain -> scaled (vs paper)"] + KEYS, rows)
    result["surface_over_point_ratio"] = ratio

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "mechanics_gap.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    (args.out / "mechanics_gap.txt").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}/mechanics_gap.json and mechanics_gap.txt")


if __name__ == "__main__":
    main()
