"""``zfwarp build-valve``: build the valve and its test chamber from a scene (design-based elasticity).

    zfwarp build-valve [--scene NAME|FILE] [--out DIR] [--overwrite]

Design-based elasticity (docs/valve.md): the loaded valve, its derived material law, the open
p = 0 configuration, layers and the tube. Writes DIR/model.h5 (the structure the FSI reads),
DIR/leaflets_loaded.vtp, DIR/leaflets_open.vtp, DIR/tube.vtp, DIR/leaflets_loaded.png,
DIR/leaflets_open.png and DIR/model_summary.json. Everything is written into a temporary
directory first and moved into place only when the whole build has succeeded.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError, OutputError
from zfwarp.config.parse import as_dict
from zfwarp.config.scene import load_scene
from zfwarp.output import error_reason, make_directory, output_error, write_json

DEFAULT_SCENE = "zebrafish"


def _parse(argv):
    parser = command_parser("zfwarp build-valve", __doc__, "zfwarp build-valve --scene zebrafish --out valve384")
    parser.add_argument("--scene", "--config", dest="scene", default=DEFAULT_SCENE,
                        help="a scene file with a [valve] block, or a shipped scene's name (default zebrafish)")
    parser.add_argument("--out", type=Path, help="output directory (default: a new runs/valve-<scene>-<date>-<time>)")
    parser.add_argument("--overwrite", action="store_true", help="replace the results in an existing --out")
    parser.add_argument("--no-pictures", action="store_true", help="skip the PNG pictures")
    return parser.parse_args(argv)


def _check_out(path: Path, overwrite: bool) -> None:
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise ConfigError(f"--out {path}: already holds results (pass --overwrite to replace them)")


def write_outputs(built, directory: Path, pictures: bool) -> dict:
    """All files of a build into ``directory``; returns the time each writer took. Without pyvista
    (a GPU machine may lack it) the VTK files are left out: the model file is what a run reads."""
    from zfwarp.structure.leaflets import KIND_TUBE
    from zfwarp.structure.model import save_h5, write_vtp
    times = {}
    start = time.perf_counter()
    model, mesh = built.model, built.mesh
    save_h5(model, directory / "model.h5")
    times["write_h5_s"] = round(time.perf_counter() - start, 3)
    if importlib.util.find_spec("pyvista") is None:
        built.summary["skipped"] = "the VTK files and pictures: pyvista is not installed"
        return times

    start = time.perf_counter()
    grid_links = built.law.links[built.law.has_law]
    est = built.estimate
    per_point = {"stress_circ": est.stress_circ.ravel(), "stress_radial": est.stress_radial.ravel(),
                 "tangent_modulus_circ": est.modulus_circ.ravel(), "tangent_modulus_radial": est.modulus_radial.ravel(),
                 "j": mesh.jk[:, 0], "k": mesh.jk[:, 1], "fixed": mesh.fixed.astype(np.uint8)}
    cells = {"direction": built.law.direction[built.law.has_law],
             "rest_length_cm": built.law.rest[built.law.has_law], "kappa_dyn": built.law.kappa[built.law.has_law]}
    write_vtp(directory / "leaflets_loaded.vtp", built.x_loaded, grid_links, per_point, cells)
    write_vtp(directory / "leaflets_open.vtp", built.x_open, grid_links,
              {k: per_point[k] for k in ("j", "k", "fixed")}, cells)
    tube = model.point_kind == KIND_TUBE
    if tube.any():
        first = int(np.flatnonzero(tube)[0])
        ends = model.link_ends[(model.link_ends[:, 0] >= first)] - first
        write_vtp(directory / "tube.vtp", model.points_cm[tube], ends)
    times["write_vtp_s"] = round(time.perf_counter() - start, 3)

    if pictures:
        from zfwarp.output.pictures import render_leaflets
        start = time.perf_counter()
        grid = lambda x: x.reshape(mesh.n, mesh.k_max, 3)
        render_leaflets(directory / "leaflets_loaded.png", grid(built.x_loaded),
                        f"loaded (closed) valve, p = {built.summary['pressure_mmhg']:.3g} mmHg",
                        est.modulus_circ, "circ. tangent modulus (dyn/cm^2)")
        render_leaflets(directory / "leaflets_open.png", grid(built.x_open), "open valve, p = 0 (FSI start)")
        times["pictures_s"] = round(time.perf_counter() - start, 3)
    return times


def report(summary: dict) -> str:
    """The summary's numbers beside the paper's and the authors' code's."""
    paper, authors = summary["reference_paper"], summary["reference_authors_code"]
    n = summary["n_circumferential"]
    rows = [("free_edge_length_um", "free edge length (um)"), ("leaflet_height_um", "leaflet height (um)"),
            ("mean_tangent_modulus_circ", "mean tangent modulus circ. (dyn/cm^2)"),
            ("mean_tangent_modulus_radial", "mean tangent modulus radial (dyn/cm^2)"),
            ("mean_stress_circ", "mean stress circ. (dyn/cm^2)"), ("mean_stress_radial", "mean stress radial (dyn/cm^2)")]
    fmt = lambda v: "-" if v is None else f"{v:.4g}"
    lines = [f"{'quantity':40s} {'zfwarp':>11s} {'authors N=' + str(n):>14s} {'paper':>11s}"]
    for key, label in rows:
        lines.append(f"{label:40s} {fmt(summary[key]):>11s} {fmt(authors.get(key)):>14s} {fmt(paper.get(key)):>11s}")
    lines.append("(the paper's moduli are not reproduced by the authors' own code; see docs/valve.md)")
    for stage in ("loaded", "open"):
        lines.append(f"{stage} solve: ||F||_2 = {summary['residual_' + stage]:.2e} dyn after "
                     f"{summary['newton_iterations_' + stage]} Newton iterations")
    lines.append(f"open valve with its free edge let go (the FSI start): ||F||_2 = "
                 f"{summary['residual_open_free_edge']:.2e} dyn, not an equilibrium (docs/valve.md)")
    lines.append(f"points {summary['n_points']}, links {summary['n_links']}, targets {summary['n_targets']}")
    lines.append("stage times (s): " + ", ".join(f"{k} {v:.2f}" for k, v in summary["stage_times_s"].items())
                 + f"; construction {summary['build_time_s']:.1f} s, with output {summary['total_time_s']:.1f} s")
    return "\n".join(lines)


def _check_space(model, directory: Path, out: Path) -> None:
    """Refuse to start writing when the disk cannot hold the outputs: VTK's writer aborts the whole
    process on a full disk instead of raising. The raw bytes of the model's arrays bound what all
    files take (the HDF5 is compressed, the VTK files hold a part of them), plus the pictures."""
    need = sum(np.asarray(getattr(model, f.name)).nbytes for f in dataclasses.fields(model) if f.name != "metadata")
    need += 1 << 20
    free = shutil.disk_usage(directory).free
    if free < need:
        raise OutputError(f"{out}: cannot write (about {need / 1e6:.1f} MB needed, {free / 1e6:.1f} MB free); "
                          "the disk is full: free space, then run again")


def main(argv=None) -> int:
    args = _parse(argv)
    scene = load_scene(args.scene)
    scene.require("valve", command="zfwarp.build_valve")
    out = args.out or Path("runs") / f"valve-{scene.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    _check_out(out, args.overwrite)
    make_directory(out.parent, f"--out {out}")
    try:  # before the build, so that an unwritable --out is found at once
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the directory ({error_reason(err)})") from None

    try:
        from zfwarp.valve.build import build_valve
        built = build_valve(scene.valve, scene.tube, scene_hash=scene.hash)
        built.summary.update({"scene": scene.name, "scene_file": scene.source, "scene_hash": scene.hash,
                              "pressure_mmhg": scene.valve.pressure_mmhg, "valve": as_dict(scene.valve),
                              "tube": as_dict(scene.tube) if scene.tube else None})
        _check_space(built.model, staging, out)
        try:
            built.summary["stage_times_s"].update(write_outputs(built, staging, not args.no_pictures))
            built.summary["total_time_s"] = round(sum(built.summary["stage_times_s"].values()), 3)
            write_json(staging / "model_summary.json", built.summary)
            _check_out(out, args.overwrite)
            if out.exists():
                shutil.rmtree(out)
            staging.rename(out)
        except OSError as err:
            raise output_error(out / Path(err.filename).name if err.filename else out, err) from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    print(report(built.summary))
    if "skipped" in built.summary:
        print(f"skipped {built.summary['skipped']}")
    print(f"wrote {out}/")
    return 0

if __name__ == "__main__":
    run(main, "zfwarp build-valve")
