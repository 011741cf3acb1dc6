"""``zfwarp pictures RUN_DIR [--out DIR]``: the paper's figures as PNGs from a run directory.

Reads RUN_DIR/timeseries.h5, RUN_DIR/summary.json and the ParaView series under RUN_DIR/vtk/ (made
first from RUN_DIR/fields.h5 when the run left none, e.g. on a machine without pyvista) and
writes waveforms.png, valve_side_w.png, valve_en_face.png, valve_angled.png,
streamlines_peak_systole.png, mechanics_systole.png and mechanics_diastole.png (docs/outputs.md).
"""

from __future__ import annotations

from pathlib import Path

from zfwarp.cli import command_parser, run


def main(argv=None) -> int:
    parser = command_parser("zfwarp pictures", __doc__, "zfwarp pictures runs/small --out figures")
    parser.add_argument("run_dir", type=Path, help="a run directory of python -m zfwarp.simulate")
    parser.add_argument("--out", type=Path, help="where the PNGs go (default RUN_DIR/pictures)")
    args = parser.parse_args(argv)
    from zfwarp.output.export import export_vtk
    from zfwarp.output.pictures import make_pictures
    if not (args.run_dir / "vtk").is_dir() and (args.run_dir / "fields.h5").is_file():
        print(f"wrote {export_vtk(args.run_dir)} VTK snapshots from fields.h5 to {args.run_dir / 'vtk'}")
    report = make_pictures(args.run_dir, args.out)
    if report["metrics_error"]:
        print(f"{report['metrics_error']}; systole is not marked and the snapshots are the largest valve flow "
              "and the last one")
    for name, renderer in report["written"].items():
        fell_back = renderer == "matplotlib" and name != "waveforms"
        print(f"wrote {name}.png ({renderer}{': pyvista could not render it' if fell_back else ''})")
    for name, reason in report["skipped"].items():
        print(f"skipped {name}.png: {reason}")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp pictures")
