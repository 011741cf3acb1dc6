"""Two runs' time series over the same first window from rest: Q_max, forward volume, closing
backflow, peak gradient, P_Ao max, the largest speed, and the relative L2 difference of Q(t).

    python benchmarks/compare_first_window.py A/timeseries.h5 B/timeseries.h5 [--end-s 0.15] [--forward-end-s 0.12]

For example the coarse scene with the tube as solid cells against the IB tube (docs/studies.md).
B is the reference of the L2 difference.
"""

import argparse

import h5py
import numpy as np

COLUMNS = ("t_s", "p_v_mmhg", "p_ao_mmhg", "q_valve_ml_s", "max_speed_cm_s")


def load(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][...] for k in COLUMNS}


def window(series, end_s: float, forward_end_s: float) -> dict:
    """The metrics of t <= end_s; the forward volume and the peak gradient over t <= forward_end_s."""
    t, q = series["t_s"], series["q_valve_ml_s"] * 1e3  # ul/s
    inside, forward = t <= end_s, t <= forward_end_s
    return {"q_max_ul_s": float(q[inside].max()), "q_max_at_ms": float(t[inside][q[inside].argmax()] * 1e3),
            "forward_volume_nl": float(np.trapezoid(np.clip(q[forward], 0, None), t[forward]) * 1e3),
            "closing_backflow_nl": float(-np.trapezoid(np.clip(q[inside], None, 0), t[inside]) * 1e3),
            "gradient_peak_mmhg": float((series["p_v_mmhg"] - series["p_ao_mmhg"])[forward].max()),
            "p_ao_max_mmhg": float(series["p_ao_mmhg"][inside].max()),
            "max_speed_cm_s": float(series["max_speed_cm_s"][inside].max())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--end-s", type=float, default=0.15)
    parser.add_argument("--forward-end-s", type=float, default=0.12)
    args = parser.parse_args(argv)
    a, b = load(args.a), load(args.b)
    ma, mb = (window(s, args.end_s, args.forward_end_s) for s in (a, b))
    for key in ma:
        print(f"{key:22s} {ma[key]:10.4g} {mb[key]:10.4g}  {ma[key] / mb[key] - 1:+.1%}")
    t = b["t_s"][b["t_s"] <= args.end_s]
    qa, qb = np.interp(t, a["t_s"], a["q_valve_ml_s"]), np.interp(t, b["t_s"], b["q_valve_ml_s"])
    print(f"relative L2 of Q(t) over t <= {args.end_s:g} s: {np.linalg.norm(qa - qb) / np.linalg.norm(qb):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
