"""``python -m zfwarp.verify``: run the verification problems and print (and save) their table.

    python -m zfwarp.verify [--device cpu|cuda] [--precision float64,float32] [--only NAME,...]
                            [--quick] [--json FILE]

Each row is one check: its error against the exact answer, its tolerance and the error it gave
when the tolerance was set (zfwarp/verification/registry.py). A problem solved at several
resolutions also has a row per fitted order: the least-squares slope of log error against log h,
which must lie in a band about the expected order. ``--json`` writes the rows and, for each
problem, its checks and fitted orders (resolutions, errors, tolerances, fitted and expected order).

Exit code 0 when every row passed, 1 when one failed, 2 for bad arguments.
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

from zfwarp import __version__
from zfwarp.cli import command_parser, run
from zfwarp.config.errors import ConfigError
from zfwarp.output import prepare_output_file, write_json


def _parse(argv):
    parser = command_parser("zfwarp verify", __doc__, "zfwarp verify --device cpu --quick")
    parser.add_argument("--device", default="auto",
                        help="auto (CUDA where present, else the CPU), cpu, cuda or cuda:N")
    parser.add_argument("--precision", default="float64,float32", help="comma-separated list (default both)")
    parser.add_argument("--only", default="", help="comma-separated problem names (default all)")
    parser.add_argument("--quick", action="store_true",
                        help="the smallest sizes, three a fitted order (what the tests run)")
    parser.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    return parser.parse_args(argv)


def format_table(rows) -> str:
    head = f"{'problem':<20} {'device':<8} {'precision':<9} {'check':<32} {'error':>10} {'tolerance':>9} " \
           f"{'measured':>9} {'order':>6}  result"
    lines = [head, "-" * len(head)]
    for r in rows:
        order = "" if r.order is None else f"{r.order:.3f}"
        measured = "" if r.measured is None else f"{r.measured:.2e}"
        lines.append(f"{r.name:<20} {r.device:<8} {r.precision:<9} {r.resolution:<32} {r.error:>10.3e} "
                     f"{r.tolerance:>9.2e} {measured:>9} {order:>6}  {'pass' if r.passed else 'FAIL'}  {r.note}")
    return "\n".join(lines)


def by_problem(rows) -> dict:
    """Each problem's checks (error beside tolerance and the error measured when it was set) and its
    fitted orders (resolutions, errors, tolerances, fitted and expected order)."""
    report = {}
    for r in rows:
        entry = report.setdefault(r.name, {"checks": [], "studies": []})
        entry["checks"].append({"precision": r.precision, "check": r.resolution, "error": r.error,
                                "tolerance": r.tolerance, "measured": r.measured, "order": r.order,
                                "passed": r.passed})
        if r.study is not None:
            entry["studies"].append({"precision": r.precision, **r.study, "passed": r.passed})
    return report


def main(argv=None) -> int:
    args = _parse(argv)
    prepare_output_file(args.json, "--json", args.overwrite)
    from zfwarp.config.device import device_description, resolve_device
    from zfwarp.verification.registry import problems

    device = resolve_device(args.device)
    available = problems()
    names = [n for n in args.only.split(",") if n] or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ConfigError(f"--only {unknown[0]}: no such problem (expected one of: {', '.join(available)})")
    precisions = [p for p in args.precision.split(",") if p]
    for p in precisions:
        if p not in ("float32", "float64"):
            raise ConfigError(f"--precision {p}: expected float32 or float64")
    rows = []
    started = time.perf_counter()
    for name in names:
        for precision in (["float64"] if name == "cpu_gpu_agreement" else precisions):
            t0 = time.perf_counter()
            new_rows = available[name](device, precision, args.quick)
            if not new_rows:
                print(f"{name}: skipped (needs a CUDA device)", file=sys.stderr)
            rows += new_rows
            print(f"  {name} [{precision}] {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    print(format_table(rows))
    failed = [r for r in rows if not r.passed]
    print(f"{len(rows) - len(failed)} passed, {len(failed)} failed "
          f"({device_description(device)}, {time.perf_counter() - started:.0f} s)")
    if args.json:
        report = {"zfwarp": __version__, "device": device_description(device), "host": platform.node(),
                  "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "quick": args.quick,
                  "problems": by_problem(rows), "rows": [r.as_json() for r in rows]}
        write_json(args.json, report)
    return 1 if failed else 0


if __name__ == "__main__":
    run(main, "zfwarp verify")
