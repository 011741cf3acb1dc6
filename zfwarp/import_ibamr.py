"""``zfwarp import-ibamr STEM --out model.h5``: an IBAMR structure's files as a zfwarp structure model.

    zfwarp import-ibamr shapes/sphere3d --out sphere3d.h5
    zfwarp import-ibamr mesh/valve --out valve.h5 --length-unit-cm 0.1 --force-unit-dyn 100

Reads STEM.vertex and, where present, STEM.spring, STEM.target and STEM.beam as IBAMR's
IBStandardInitializer reads them (docs/structures.md): springs of force function 0 are IBAMR's
linear springs, those of --exponential-force-function zfwarp's exponential law. Writes the model
file a scene's [structure] builder = "file" (or [ib] model_file) reads; a scene's
[structure] builder = "ibamr" reads the files themselves. An existing --out is replaced only with
--overwrite. Exit codes: 0 done, 2 bad input (one line naming the file, the line and what was
expected).
"""

from __future__ import annotations

from pathlib import Path

from zfwarp.cli import command_parser, echo, run
from zfwarp.config.errors import ConfigError
from zfwarp.structure.ibamr import EXPONENTIAL_SPRING, Units, read_ibamr
from zfwarp.structure.model import save_h5


def main(argv=None) -> int:
    parser = command_parser("zfwarp import-ibamr", __doc__, "zfwarp import-ibamr shapes/sphere3d --out sphere3d.h5")
    parser.add_argument("stem", type=Path, help="the files' path without the extension (STEM.vertex, ...)")
    parser.add_argument("--out", type=Path, required=True, help="the structure model file to write (.h5)")
    parser.add_argument("--length-unit-cm", type=float, default=1.0,
                        help="the files' unit of length in cm (IBAMR's length_scale_factor; default 1)")
    parser.add_argument("--force-unit-dyn", type=float, default=1.0,
                        help="the files' unit of force in dyn (default 1)")
    parser.add_argument("--offset-cm", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                        help="added to every position once scaled (cm; default 0 0 0)")
    parser.add_argument("--exponential-force-function", type=int, default=EXPONENTIAL_SPRING, metavar="N",
                        help=f"the force function index of zfwarp's exponential law (default {EXPONENTIAL_SPRING})")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    for flag, value in (("--length-unit-cm", args.length_unit_cm), ("--force-unit-dyn", args.force_unit_dyn)):
        if not value > 0:
            raise ConfigError(f"{flag} {value}: expected a positive number")
    if args.exponential_force_function < 1:
        raise ConfigError(f"--exponential-force-function {args.exponential_force_function}: expected an index >= 1 "
                          "(0 is IBAMR's linear spring)")
    if args.out.exists() and not args.overwrite:
        raise ConfigError(f"--out {args.out}: exists (pass --overwrite to replace it)")
    model = read_ibamr(args.stem.parent, args.stem.name,
                       Units(args.length_unit_cm, args.force_unit_dyn, tuple(args.offset_cm)),
                       args.exponential_force_function)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_h5(model, args.out)
    echo(f"read {model.n_points} points, {model.n_links} springs, {model.n_targets} targets and {model.n_beams} "
         f"beams from {args.stem} ({model.metadata['ibamr_files']}); wrote {args.out}")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp import-ibamr")
