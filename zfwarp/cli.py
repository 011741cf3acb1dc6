"""Shared command-line plumbing: every ``python -m zfwarp.<command>`` goes through ``run``."""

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
    sys.exit(code or 0)
