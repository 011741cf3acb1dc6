"""``python -m zfwarp.report RUN_DIR``: the paper's metrics of a valve run, from its files.

Reads RUN_DIR/timeseries.h5, structure.h5 and the structure model (model.h5, or the model_file
summary.json names), computes the cycle metrics of the last complete cycle (``--cycle`` picks
another), the closure's verdict and the leaflet mechanics at peak systole and at the end of diastole
(with each mean's band over the closed phase: RUN_DIR/mechanics_closed_phase.csv and
RUN_DIR/pictures/mechanics_against_load.png), adds them to summary.json and prints them beside the
paper's values. ``simulate`` calls the same function
(``zfwarp.output.report.valve_report``) at the end of a run; a run made elsewhere (a GPU machine) is
reported here.
"""

from __future__ import annotations

import json
from pathlib import Path

from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.output.report import valve_report


def main(argv=None) -> int:
    parser = command_parser("zfwarp report", __doc__, "zfwarp report runs/small")
    parser.add_argument("run_dir", type=Path, help="a run directory of python -m zfwarp.simulate")
    parser.add_argument("--cycle", type=int, default=-1, help="cycle to report, counted from 1 as the paper; negative counts back (default -1: the last complete)")
    args = parser.parse_args(argv)
    if args.cycle == 0:
        raise ConfigError("--cycle 0: cycles count from 1, as the paper's (2 is its second); negative ones count "
                          "back from the last complete")
    from zfwarp.output import write_json

    report, comparison = valve_report(args.run_dir, cycle=args.cycle)
    summary_path = args.run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    summary.pop("metrics_error", None)
    summary.update(report)
    write_json(summary_path, summary)
    if "mechanics_closed_phase" in report:
        from zfwarp.output.pictures import MECHANICS_LOAD_PNG, mechanics_load_png
        picture = args.run_dir / "pictures" / MECHANICS_LOAD_PNG
        picture.parent.mkdir(exist_ok=True)
        mechanics_load_png(picture, report["mechanics_closed_phase"], report["mechanics_diastole"],
                           str(summary.get("scene", args.run_dir.name)))
        print(f"wrote {picture}")
    print(comparison or report["metrics_error"])
    print(f"wrote {summary_path}")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp report")
