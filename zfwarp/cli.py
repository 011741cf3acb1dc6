"""The command line: ``zfwarp <command> [options]`` (or ``python -m zfwarp.<module>``), every command
through ``run``, which turns a ZfwarpError into one line and its exit code.

Exit codes: 0 done; 1 a failed solve or check (and any other file-system error); 2 bad input (scene
file, command-line value, input file); 3 an unstable run; 4 results could not be written (disk
full, no permission); 75 a run stopped at its wall-time limit after writing a checkpoint; 130 / 143
stopped by SIGINT (Ctrl-C) / SIGTERM after writing a checkpoint.

Every command takes ``-v`` (debug lines too) and ``-q`` (warnings and errors only, no progress):
they set the level of the ``zfwarp`` logger's console handler (stderr). Results stay on stdout.
``run_log`` copies a command's records, with timestamps, into a file (a run's ``run.log``).
"""

import argparse
import contextlib
import importlib
import logging
import re
import shlex
import sys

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
    "import-ibamr": ("zfwarp.import_ibamr", "IBAMR's .vertex, .spring, .target and .beam files as a structure model"),
    "bundle": ("zfwarp.bundle", "carry a run to another machine: pieces with a manifest of hashes, and back"),
    "surrogate": ("zfwarp.surrogate", "calibrate the ventricular pressure against a run's time series"),
    "info": ("zfwarp.info", "versions, the devices Warp sees, its kernel cache and the optional packages"),
}

EXIT_CODES = ("exit codes: 0 done, 1 a failed solve or check, 2 bad input, 3 unstable, 4 results not written, "
              "75 stopped at the wall-time limit, 130/143 stopped by Ctrl-C/SIGTERM")

USAGE = "\n".join(["usage: zfwarp <command> [options]   (zfwarp <command> --help for its options)", "",
                   "commands:", *(f"  {name:<12} {what}" for name, (_, what) in COMMANDS.items()), "",
                   "example: zfwarp simulate --scene zebrafish_small --device auto", EXIT_CODES])


LOG = logging.getLogger("zfwarp")
#: ``extra`` of a record whose text was printed already (a result, an error): files keep it, the console skips it
PRINTED = {"printed": True}
#: what ``run`` turns into one line and an exit code
FAILURES = (ZfwarpError, KeyboardInterrupt, OSError)


class _Console(logging.StreamHandler):
    """The zfwarp logger's lines on whatever ``sys.stderr`` is when each is written (a test's capture
    included), bare as the prints they stand for; records already printed are skipped."""

    def __init__(self, level: int):
        super().__init__()
        self.setLevel(level)
        self.addFilter(lambda record: not getattr(record, "printed", False))

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _):
        pass


def configure_logging(level: int) -> None:
    """The zfwarp logger prints its records at ``level`` and above on stderr (replacing an earlier
    console handler, so a process that runs several commands prints each line once); its own level
    is DEBUG, so that a run log gets every record."""
    for handler in [h for h in LOG.handlers if isinstance(h, _Console)]:
        LOG.removeHandler(handler)
    LOG.addHandler(_Console(level))
    LOG.setLevel(logging.DEBUG)


def echo(text: str) -> None:
    """Print result lines on stdout and keep them in the run log (each line a record)."""
    print(text, flush=True)
    for line in text.splitlines():
        LOG.info(line, extra=PRINTED)


class _CommandParser(argparse.ArgumentParser):
    """A parser whose parse sets the console's log level from ``-v`` / ``-q``."""

    def parse_known_args(self, args=None, namespace=None):
        parsed, rest = super().parse_known_args(args, namespace)
        if hasattr(parsed, "log_level"):  # a subcommand's parser leaves it to the command's
            configure_logging(parsed.log_level)
        return parsed, rest


def command_parser(prog: str, doc: str, example: str) -> argparse.ArgumentParser:
    """A command's parser: its docstring's first line as the description (without the leading
    ``command``: and backticks), ``-v`` and ``-q``, an example and the exit codes after the options."""
    first = re.sub(r"^``[^`]*``:\s*", "", doc.strip().splitlines()[0]).replace("``", "").replace("`", "")
    parser = _CommandParser(prog=prog, description=first[:1].upper() + first[1:],
                            epilog=f"example:\n  {example}\n\n{EXIT_CODES}",
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", dest="log_level", action="store_const", const=logging.DEBUG,
                           default=logging.INFO, help="print debug lines too")
    verbosity.add_argument("-q", "--quiet", dest="log_level", action="store_const", const=logging.WARNING,
                           help="print only warnings, errors and results (no progress)")
    return parser


def failure(prog: str, err: BaseException) -> tuple[str, int]:
    """The one line and the exit code for an error in ``FAILURES``."""
    if isinstance(err, ZfwarpError):
        return f"{prog}: error: {err}", err.exit_code
    if isinstance(err, KeyboardInterrupt):
        return f"{prog}: interrupted", 130
    from zfwarp.output import error_reason  # a file problem no command foresaw: still one line, naming the file

    where = f"{err.filename}: " if err.filename else ""
    return f"{prog}: error: {where}{error_reason(err)}", 1


def run(main, prog: str, argv=None) -> None:
    """Call ``main(argv)`` and exit; a ZfwarpError becomes one line on stderr and its exit code."""
    try:
        code = main(argv)
    except FAILURES as err:
        line, code = failure(prog, err)
        print(line, file=sys.stderr)
        sys.exit(code)
    sys.exit(code or 0)


class _RunLog(logging.FileHandler):
    def handleError(self, record):
        """A log that cannot be written (a full disk) must not add a traceback to the command's one
        line: the record is dropped, the run's own writes report the disk."""


@contextlib.contextmanager
def run_log(path, prog: str, argv=None, append: bool = False):
    """Within: every record the zfwarp logger passes (DEBUG and up once a command's parser has set
    the console), with its time, into ``path`` (a new file, or appended to with ``append``),
    starting with the command line; an error in ``FAILURES`` leaving the block is written there as
    the line ``run`` prints for it."""
    handler = _RunLog(path, mode="a" if append else "w", encoding="utf-8")
    handler.setLevel(logging.DEBUG)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(message)s"))
    LOG.addHandler(handler)
    try:
        LOG.debug("command: %s %s", prog, shlex.join(sys.argv[1:] if argv is None else argv))
        yield
    except FAILURES as err:
        LOG.error(failure(prog, err)[0], extra=PRINTED)
        raise
    finally:
        LOG.removeHandler(handler)
        handler.close()


def main(argv=None) -> None:
    """``zfwarp``: dispatch to a command's ``main``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        sys.exit(0 if argv else 2)
    if argv[0] == "--version":
        from zfwarp.info import version_line

        print(version_line())
        sys.exit(0)
    if argv[0] not in COMMANDS:
        print(f"zfwarp: error: unknown command {argv[0]!r}; expected one of {', '.join(COMMANDS)}", file=sys.stderr)
        sys.exit(2)
    module = importlib.import_module(COMMANDS[argv[0]][0])
    run(module.main, f"zfwarp {argv[0]}", argv[1:])


if __name__ == "__main__":
    main()
