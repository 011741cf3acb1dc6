"""The command line: ``zfwarp <command> [options]`` (or ``python -m zfwarp.<module>``), every command
through ``run``, which turns a ZfwarpError into one line and its exit code.

Exit codes: 0 done; 1 a failed solve or check (and any other file-system error); 2 bad input (scene
file, command-line value, input file); 3 an unstable run; 4 results could not be written (disk
full, no permission); 75 a run stopped at its wall-time limit after writing a checkpoint; 130 / 143
stopped by SIGINT (Ctrl-C) / SIGTERM after writing a checkpoint.
"""

import argparse
import importlib
import re
import sys

from zfwarp import __version__
from zfwarp.config.errors import ZfwarpError

# command -> (module, one line on what it does)
COMMANDS = {
    "simulate": ("zfwarp.simulate", "run a scene (default: the small valve scene) and report the paper's metrics"),
    "report": ("zfwarp.report", "the paper's metrics and leaflet mechanics of a run directory"),
    "pictures": ("zfwarp.pictures", "the VTK series and the paper's figures of a run directory"),
    "build-valve": ("zfwarp.build_valve", "build the valve and its test chamber by design-based elasticity"),
    "verify": ("zfwarp.verify", "the solvers against exact solutions: error, tolerance, observed order"),
    "bench": ("zfwarp.bench", "kernel and step timings (ms, bytes moved, bandwidth)"),
    "sweep": ("zfwarp.sweep", "many scenes as Dask tasks: a table, charts, waveforms"),
    "study": ("zfwarp.study", "accuracy against wall time of a scene's variants, or the largest stable dt"),
    "calibrate": ("zfwarp.calibrate", "the construction parameters that give the paper's free edge and height"),
    "export-ibamr": ("zfwarp.export_ibamr", "a structure as IBAMR's .vertex, .spring and .target files"),
    "bundle": ("zfwarp.bundle", "carry a run to another machine: pieces with a manifest of hashes, and back"),
    "surrogate": ("zfwarp.boundary.surrogate", "calibrate the ventricular pressure against a run's time series"),
}

EXIT_CODES = ("exit codes: 0 done, 1 a failed solve or check, 2 bad input, 3 unstable, 4 results not written, "
              "75 stopped at the wall-time limit, 130/143 stopped by Ctrl-C/SIGTERM")

USAGE = "\n".join(["usage: zfwarp <command> [options]   (zfwarp <command> --help for its options)", "",
                   "commands:", *(f"  {name:<12} {what}" for name, (_, what) in COMMANDS.items()), "",
                   "example: zfwarp simulate --scene zebrafish_small --device auto", EXIT_CODES])


def command_parser(prog: str, doc: str, example: str) -> argparse.ArgumentParser:
    """A command's parser: its docstring's first line as the description (without the leading
    ``command``: and backticks), an example and the exit codes after the options."""
    first = re.sub(r"^``[^`]*``:\s*", "", doc.strip().splitlines()[0]).replace("``", "").replace("`", "")
    return argparse.ArgumentParser(prog=prog, description=first[:1].upper() + first[1:],
                                   epilog=f"example:\n  {example}\n\n{EXIT_CODES}",
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def run(main, prog: str, argv=None) -> None:
    """Call ``main(argv)`` and exit; a ZfwarpError becomes one line on stderr and its exit code."""
    try:
        code = main(argv)
    except ZfwarpError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        sys.exit(err.exit_code)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        sys.exit(130)
    except OSError as err:  # a file problem no command foresaw: still one line, naming the file
        from zfwarp.output import error_reason

        where = f"{err.filename}: " if err.filename else ""
        print(f"{prog}: error: {where}{error_reason(err)}", file=sys.stderr)
        sys.exit(1)
    sys.exit(code or 0)


def main(argv=None) -> None:
    """``zfwarp``: dispatch to a command's ``main``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        sys.exit(0 if argv else 2)
    if argv[0] == "--version":
        print(f"zfwarp {__version__}")
        sys.exit(0)
    if argv[0] not in COMMANDS:
        print(f"zfwarp: error: unknown command {argv[0]!r}; expected one of {', '.join(COMMANDS)}", file=sys.stderr)
        sys.exit(2)
    module = importlib.import_module(COMMANDS[argv[0]][0])
    run(module.main, f"zfwarp {argv[0]}", argv[1:])


if __name__ == "__main__":
    main()
