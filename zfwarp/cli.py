"""Shared command-line plumbing: every ``python -m zfwarp.<command>`` goes through ``run``.

Exit codes: 0 done; 1 a failed solve or check (and any other file-system error); 2 bad input (scene
file, command-line value, input file); 3 an unstable run; 4 results could not be written (disk
full, no permission); 130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM.
"""

import sys

from .errors import ZfwarpError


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
        from .output import error_reason

        where = f"{err.filename}: " if err.filename else ""
        print(f"{prog}: error: {where}{error_reason(err)}", file=sys.stderr)
        sys.exit(1)
    sys.exit(code or 0)
