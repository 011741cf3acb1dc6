"""Errors that reach the user as one line, never a traceback (see ``zfwarp.cli``)."""


class ZfwarpError(Exception):
    """Base class: the message is complete and fit to print as it is."""

    exit_code = 1


class ConfigError(ZfwarpError):
    """A scene file or a command-line value is wrong: names the file, key, value and what was expected."""

    exit_code = 2


class SolverError(ZfwarpError):
    """A numerical solve failed (no convergence): says which stage, how far it got and what to try."""

    exit_code = 1


class InstabilityError(ZfwarpError):
    """A run went unstable: names the step, time, quantity and a suggested time step."""

    exit_code = 3


class OutputError(ZfwarpError):
    """Results could not be written (disk full, no permission): names the file and the reason.

    The file it was writing is left as it was before (writes go through a temporary file)."""

    exit_code = 4


class Interrupted(ZfwarpError):
    """A run stopped on SIGINT or SIGTERM after saving its state; exit code 128 + the signal number
    (130 for SIGINT, 143 for SIGTERM), as a shell reports a process killed by that signal."""

    def __init__(self, message: str, exit_code: int):
        super().__init__(message)
        self.exit_code = exit_code
