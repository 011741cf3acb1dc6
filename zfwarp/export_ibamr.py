"""``zfwarp export-ibamr SOURCE``: a structure as IBAMR's .vertex, .spring and .target files.

    zfwarp export-ibamr runs/zebrafish_small-20261220-101500     # a run directory (its model.h5)
    zfwarp export-ibamr model.h5 --out ibamr --name valve        # a structure model file
    zfwarp export-ibamr zebrafish_small                          # a scene: its structure is built first

Writes OUT/NAME.vertex, NAME.spring, NAME.target and NAME.beam, each where the structure has
entries for it (default OUT: ibamr, NAME: structure); the formats and the spring functions are in
docs/structures.md; ``zfwarp import-ibamr`` reads them back. Existing files are replaced only with
--overwrite. Exit codes: 0 done, 2 bad input.
"""

from __future__ import annotations

from pathlib import Path

from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.config.scene import load_scene
from zfwarp.output.export import structure_model_of
from zfwarp.output.ibamr import write_ibamr
from zfwarp.structure.model import load_h5
from zfwarp.timestepping import scene_structure


def _structure(source: str):
    path = Path(source)
    if path.is_dir():
        return structure_model_of(path)
    if path.suffix == ".h5":
        if not path.is_file():
            raise ConfigError(f"{path}: no such structure model file")
        return load_h5(path)
    structure, _ = scene_structure(load_scene(source))
    if structure is None:
        raise ConfigError(f"{source}: the scene has no [ib] structure to export")
    return structure


def main(argv=None) -> int:
    parser = command_parser("zfwarp export-ibamr", __doc__, "zfwarp export-ibamr zebrafish_small --out ibamr")
    parser.add_argument("source", help="a run directory, a structure model (.h5), or a scene (file or shipped name)")
    parser.add_argument("--out", type=Path, default=Path("ibamr"), help="output directory (default ibamr)")
    parser.add_argument("--name", default="structure", help="the files' base name (default structure)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing files")
    args = parser.parse_args(argv)
    existing = [p for p in (args.out / f"{args.name}.{k}" for k in ("vertex", "spring", "target", "beam"))
                if p.exists()]
    if existing and not args.overwrite:
        raise ConfigError(f"{existing[0]}: exists (pass --overwrite to replace it)")
    paths = write_ibamr(_structure(args.source), args.out, args.name)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    run(main, "zfwarp export-ibamr")
