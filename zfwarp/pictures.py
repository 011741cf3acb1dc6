"""``zfwarp pictures RUN_DIR [--out DIR] [--instants N] [--no-movie]``: the paper's figures as PNGs
and a movie of the cycle from a run directory.

Reads RUN_DIR/timeseries.h5, RUN_DIR/summary.json and the ParaView series under RUN_DIR/vtk/ (made
first from RUN_DIR/fields.h5 when the run left none, e.g. on a machine without pyvista) and writes
waveforms.png, flow_cycle.png, streamlines_cycle.png, mechanics.png, valve_cycle.gif (and
valve_cycle.mp4 where imageio-ffmpeg is installed) and pictures.json (docs/outputs.md).
"""

from __future__ import annotations

from pathlib import Path

from zfwarp.cli import command_parser, run


def main(argv=None) -> int:
    parser = command_parser("zfwarp pictures", __doc__, "zfwarp pictures runs/small --out figures --instants 9")
    parser.add_argument("run_dir", type=Path, help="a run directory of zfwarp simulate")
    parser.add_argument("--out", type=Path, help="where the pictures go (default RUN_DIR/pictures)")
    parser.add_argument("--instants", type=int, metavar="N",
                        help="instants of the flow and streamline figures, evenly spaced through the analysed "
                             "cycle (default 6, or every snapshot of the cycle where it holds fewer)")
    parser.add_argument("--no-movie", action="store_true", help="no movie of the cycle")
    args = parser.parse_args(argv)
    from zfwarp.output.export import export_vtk
    from zfwarp.output.pictures import make_pictures
    if not (args.run_dir / "vtk" / "fluid.pvd").is_file() and (args.run_dir / "fields.h5").is_file():
        frames = export_vtk(args.run_dir)
        if frames:
            print(f"wrote {frames} VTK snapshots from fields.h5 to {args.run_dir / 'vtk'}")
    report = make_pictures(args.run_dir, args.out, instants=args.instants, movie=not args.no_movie)
    if report["metrics_error"]:
        print(f"{report['metrics_error']}; systole is not marked, the instants span every snapshot and the "
              "mechanics snapshots are the largest valve flow and the last one")
    for name, renderer in report["written"].items():
        fell_back = renderer == "matplotlib" and name != "waveforms.png"
        print(f"wrote {name} ({renderer}{': pyvista could not render it' if fell_back else ''})")
    for name, reason in report["skipped"].items():
        print(f"skipped {name}: {reason}")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp pictures")
