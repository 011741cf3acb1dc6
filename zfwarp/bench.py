"""``python -m zfwarp.bench``: kernel microbenchmarks of the fluid step.

    python -m zfwarp.bench [--device cpu|cuda] [--cells NX,NY,NZ] [--precision float32|float64]
                           [--repeat N] [--json FILE] [--only ib] [--points N,N]

Times, after warm-up: a device-to-device copy (the measured bandwidth every other line is compared
with), one CG iteration, one full pressure solve, one fluid step and its other phases (the momentum
predictor, the Poisson right-hand side, the projection), on the paper's fine grid
(104 x 104 x 256) on CUDA and a 32 x 32 x 64 grid on the CPU by default. For each: milliseconds,
the bytes it must move at the least, the effective bandwidth (bytes / time) and its fraction of the
copy bandwidth. Then the immersed-boundary rows: forces, spreading (atomic, chunked, gather) and
interpolation for --points on a tube lattice; ``--only ib`` times the copy and those alone.

The pressure rows are timed for both preconditioners of the CG, Jacobi and multigrid (``_mg``).
``--only poisson`` times the copy and those alone, on the bench scene or, with ``--scene FILE``, on
that scene's grid, lumens, solid cells and rtol (e.g. configs/zebrafish.toml, the paper's fine scene):

    python -m zfwarp.bench --device cuda --only poisson --scene configs/zebrafish.toml
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from zfwarp import __version__
from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.output import prepare_output_file, write_json
from zfwarp.performance.timings import (
    Timer,
    bench_fluid,
    bench_ib,
    bench_pressure,
    bench_scene,
    bench_step,
    ib_fields,
    pressure_solvers,
)

PAPER_CELLS = (104, 104, 256)
CPU_CELLS = (32, 32, 64)


def _parse(argv):
    parser = command_parser("zfwarp bench", __doc__, "zfwarp bench --only step --scene zebrafish_small")
    parser.add_argument("--device", default="auto",
                        help="auto (CUDA where present, else the CPU), cpu, cuda or cuda:N")
    parser.add_argument("--cells", help="grid as NX,NY,NZ (default 104,104,256 on CUDA, 32,32,64 on the CPU)")
    parser.add_argument("--precision", default="float32", choices=("float32", "float64"))
    parser.add_argument("--repeat", type=int, default=0, help="timed repetitions (default 50 CUDA, 5 CPU)")
    parser.add_argument("--json", type=Path, help="also write the results to this JSON file")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    parser.add_argument("--only", choices=("ib", "poisson", "step"), help="ib: only the copy and the "
                        "immersed-boundary rows (no fluid solver is built); poisson: only the copy and the pressure "
                        "solver rows; step: a scene's whole FSI step and its phases (needs --scene)")
    parser.add_argument("--scene", type=Path, help="with --only poisson: the pressure system of this scene file "
                        "(its grid, lumens, solid cells, rtol) instead of the bench scene; with --only step: the "
                        "scene whose step is timed (its structure made by the scene's builder)")
    parser.add_argument("--points", help="the IB rows' point counts as N,N,... (default 100000,600000 on CUDA, "
                        "10000 on the CPU)")
    args = parser.parse_args(argv)
    if args.points:
        text = args.points
        try:
            args.points = tuple(int(n) for n in text.split(","))
        except ValueError:
            args.points = ()
        if not args.points or min(args.points) < 1000:
            raise ConfigError(f"--points {text}: expected counts >= 1000, e.g. 100000,600000")
    if args.cells:
        try:
            cells = tuple(int(c) for c in args.cells.split(","))
        except ValueError:
            cells = ()
        if len(cells) != 3 or min(cells) < 2:
            raise ConfigError(f"--cells {args.cells}: expected three integers >= 2, e.g. 104,104,256")
        args.cells = cells
    if args.repeat < 0:
        raise ConfigError(f"--repeat {args.repeat}: expected a number of repetitions >= 1 (0: the default)")
    if args.only == "step" and args.scene is None:
        raise ConfigError("--only step: expected --scene FILE, the scene whose step to time")
    if args.scene is not None and args.only not in ("poisson", "step"):
        raise ConfigError(f"--scene {args.scene}: only with --only poisson")
    prepare_output_file(args.json, "--json", args.overwrite)
    return args


def _git_commit() -> str:
    """The commit measured: $ZFWARP_COMMIT (set it where the code runs from a copy without .git),
    else git's HEAD of the package's or the current directory."""
    if os.environ.get("ZFWARP_COMMIT"):
        return os.environ["ZFWARP_COMMIT"]
    for where in (Path(__file__).parent, Path.cwd()):
        try:
            out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                 cwd=where, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            continue
        if out:
            return out
    return "unknown"


def main(argv=None) -> int:
    args = _parse(argv)
    import warp as wp

    from zfwarp.config.device import real_types, resolve_device

    device = resolve_device(args.device)
    is_cuda = wp.get_device(device).is_cuda
    cells = args.cells or (PAPER_CELLS if is_cuda else CPU_CELLS)
    if args.scene is not None:  # the copy too is timed on the scene's grid
        from zfwarp.config.scene import load_scene

        cells = tuple(load_scene(args.scene).grid.cells)
    repeat = args.repeat or (50 if is_cuda else 5)
    real, np_real = real_types(args.precision)
    word = np.dtype(np_real).itemsize
    n_cells = int(np.prod(cells))
    timer = Timer(device)
    rows = []

    def record(name: str, ms: float, bytes_moved: float | None, note: str = ""):
        gbs = None if bytes_moved is None else bytes_moved / (ms * 1e-3) / 1e9
        rows.append({"name": name, "ms": ms, "bytes": bytes_moved, "gb_s": gbs, "note": note})

    # the reference: a plain copy of a cell array, read once and written once
    src = wp.zeros(n_cells * 8, dtype=real, device=device)
    dst = wp.zeros_like(src)
    ms = timer(lambda: wp.copy(dst, src), repeat)
    record("copy", ms, 2 * src.size * word, "device-to-device copy of 8 cell arrays")
    copy_gbs = rows[-1]["gb_s"]
    ib_counts = args.points or ((100_000, 600_000) if is_cuda else (10_000,))
    if args.only == "ib":
        grid, force, velocity = ib_fields(cells, args.precision, device)
        bench_ib(rows, record, timer, grid, force, velocity, device, args.precision, repeat, ib_counts)
        return _report(args, argv, device, cells, repeat, rows, copy_gbs)
    if args.only == "poisson":
        scene = load_scene(args.scene) if args.scene else bench_scene(cells, args.precision)
        make, rhs = pressure_solvers(scene, real, device)
        for preconditioner, suffix in (("jacobi", ""), ("multigrid", "_mg")):
            bench_pressure(record, timer, make(preconditioner), rhs, repeat, suffix)
        return _report(args, argv, device, cells, repeat, rows, copy_gbs)

    if args.only == "step":
        bench_step(record, timer, load_scene(args.scene), device, repeat, n_cells)
        return _report(args, argv, device, cells, repeat, rows, copy_gbs)

    solver = bench_fluid(record, timer, bench_scene(cells, args.precision), device, repeat)
    bench_ib(rows, record, timer, solver.grid, solver.state.force, solver.state.velocity, device, args.precision,
             repeat, ib_counts)
    return _report(args, argv, device, cells, repeat, rows, copy_gbs)


def _report(args, argv, device: str, cells, repeat: int, rows: list, copy_gbs: float) -> int:
    """Print the table (and write --json); each row's bandwidth is also given as a fraction of the copy's."""
    from zfwarp.config.device import device_description

    for row in rows:
        row["fraction_of_copy"] = None if row["gb_s"] is None else row["gb_s"] / copy_gbs
    report = {"zfwarp": __version__, "commit": _git_commit(), "device": device_description(device),
              "host": platform.node(), "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "precision": args.precision,
              "cells": list(cells), "repeat": repeat,
              "command": "python -m zfwarp.bench " + " ".join(sys.argv[1:] if argv is None else argv),
              "rows": rows}
    print(f"zfwarp.bench on {report['device']}, {cells[0]}x{cells[1]}x{cells[2]} cells, {args.precision}")
    width = max(16, *(len(row["name"]) for row in rows))
    print(f"{'kernel':<{width}} {'ms':>10} {'MB moved':>10} {'GB/s':>9} {'of copy':>8}  note")
    for row in rows:
        mb = "" if row["bytes"] is None else f"{row['bytes'] / 1e6:.1f}"
        gbs = "" if row["gb_s"] is None else f"{row['gb_s']:.1f}"
        frac = "" if row["fraction_of_copy"] is None else f"{row['fraction_of_copy']:.0%}"
        print(f"{row['name']:<{width}} {row['ms']:>10.4f} {mb:>10} {gbs:>9} {frac:>8}  {row['note']}")
    if args.json:
        write_json(args.json, report)
    return 0


if __name__ == "__main__":
    run(main, "zfwarp bench")
