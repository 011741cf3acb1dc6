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
