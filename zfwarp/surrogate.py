"""``zfwarp surrogate``: calibrate the ventricular pressure against an FSI run's time series.

    zfwarp surrogate RUN_DIR/timeseries.h5 [--cycle 2] [--startup integrated]
        [--out configs/ventricular_pressure_calibrated.csv]

Fits a valve law to the run's forward flow in one cycle and moves the reconstruction's systolic
peak and end of relaxation until a 0D surrogate of that valve with the authors' RCR outlet meets
their inputs (``zfwarp.boundary.surrogate``, whose docstring gives the method); writes the curve.
"""

from __future__ import annotations

from pathlib import Path

from zfwarp.analysis.paper import PAPER_VALUES
from zfwarp.boundary import reconstruction
from zfwarp.boundary.surrogate import DECLARED, calibrate, fit_valve_law, header_lines, read_series
from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError


def main(argv=None) -> int:
    parser = command_parser("zfwarp surrogate", __doc__, "zfwarp surrogate runs/default/timeseries.h5 --out curve.csv")
    parser.add_argument("timeseries", type=Path, help="an FSI run's timeseries.h5 (the cycle of --cycle is fitted)")
    parser.add_argument("--cycle-s", type=float, default=reconstruction.SHIPPED.cycle_s)
    parser.add_argument("--cycle", type=int, choices=(1, 2), default=2,
                        help="the run's cycle whose flow the valve law is fitted to and whose metrics meet the "
                             "targets (default 2, the cycle the paper reports)")
    parser.add_argument("--startup", choices=("held", "integrated"), default="held",
                        help="the run's outlet start-up: held (the authors', [outlet] hold_windkessel_in_startup = "
                             "true, the default) or integrated (false)")
    parser.add_argument("--out", type=Path, default=Path("configs/ventricular_pressure_calibrated.csv"))
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    series = read_series(args.timeseries)
    if args.out.exists() and not args.overwrite:
        raise ConfigError(f"{args.out} exists: pass --overwrite to replace it")
    end_s = float(series["t_s"][-1])
    if end_s < args.cycle * args.cycle_s * (1.0 - 1e-6):
        raise ConfigError(f"{args.timeseries}: the run ends at t = {end_s:g} s, before the end of cycle {args.cycle} "
                          f"({args.cycle * args.cycle_s:g} s): expected a run of {args.cycle} cycles, or --cycle 1")
    law = fit_valve_law(series["t_s"], series["p_v_mmhg"], series["p_ao_mmhg"], series["q_valve_ml_s"], args.cycle_s,
                        cycle=args.cycle)
    prm, numbers = calibrate(law, cycle=args.cycle, hold_during_startup=args.startup == "held")
    head = header_lines(law, str(args.timeseries), args.cycle, args.startup, prm, numbers)
    # a curve stays calibrated to what its source curve was built from, and adds what this fit targets
    targets = tuple(k for k in PAPER_VALUES if k in {*reconstruction.PAPER_TARGETS, *DECLARED})
    text = reconstruction.csv_text(prm, reconstruction.evaluate(prm), calibration_targets=targets)
    first, rest = text.split("\n", 1)
    args.out.write_text("\n".join([first, *head]) + "\n" + rest)  # it stays a reconstruction: say so first
    print(f"wrote {args.out}")
    print("\n".join(line[1:] for line in head[1:]))
    return 0


if __name__ == "__main__":
    run(main, "zfwarp surrogate")
