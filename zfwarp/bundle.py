"""``zfwarp bundle``: carry a run to another machine and go on there.

    zfwarp bundle pack RUN_DIR BUNDLE_DIR [--piece-mb 16]     # manifest.json and pieces of at most 16 MB
    zfwarp bundle unpack BUNDLE_DIR RUN_DIR [--overwrite]     # checks every piece, then writes the run
    zfwarp simulate --scene SCENE --out RUN_DIR --resume      # goes on from the packed checkpoint

For runs longer than a job: ``zfwarp simulate ... --wall-time-limit S`` stops with a checkpoint
(exit 75), ``bundle pack`` makes the pieces a job can carry, and the next job unpacks and resumes.
Exit codes: 0 done, 2 bad input (a missing, cut-short or foreign piece: nothing is written).
"""

from __future__ import annotations

from pathlib import Path

from zfwarp.cli import command_parser, run
from zfwarp.output.bundle import pack_run, unpack_run


def main(argv=None) -> int:
    parser = command_parser("zfwarp bundle", __doc__, "zfwarp bundle pack runs/fine bundle --piece-mb 16")
    verbs = parser.add_subparsers(dest="verb", required=True)
    pack = verbs.add_parser("pack", help="pack a run directory into pieces and a manifest")
    pack.add_argument("run_dir", type=Path)
    pack.add_argument("bundle_dir", type=Path)
    pack.add_argument("--piece-mb", type=float, default=16.0, help="largest piece, in MB of 10^6 bytes (default 16)")
    unpack = verbs.add_parser("unpack", help="check a bundle's pieces and write its run directory")
    unpack.add_argument("bundle_dir", type=Path)
    unpack.add_argument("run_dir", type=Path)
    unpack.add_argument("--overwrite", action="store_true", help="replace files already in RUN_DIR")
    args = parser.parse_args(argv)
    if args.verb == "pack":
        manifest = pack_run(args.run_dir, args.bundle_dir, int(args.piece_mb * 1e6))
        size = sum(p["bytes"] for p in manifest["pieces"])
        print(f"packed {len(manifest['files'])} files ({manifest['checkpoint']} the newest checkpoint) into "
              f"{len(manifest['pieces'])} pieces, {size / 1e6:.1f} MB, in {args.bundle_dir}/")
    else:
        manifest = unpack_run(args.bundle_dir, args.run_dir, args.overwrite)
        print(f"unpacked {len(manifest['files'])} files into {args.run_dir}/: continue with "
              f"zfwarp simulate --out {args.run_dir} --resume")
    return 0


if __name__ == "__main__":
    run(main, "zfwarp bundle")
