"""Ctrl-C and SIGTERM as a request the time loop answers between steps, instead of an exception in
the middle of one: the loop finishes its step, writes a checkpoint and exits with 128 + the signal
number (130 for SIGINT, 143 for SIGTERM).

    with StopRequest() as stop:
        for n in ...:
            step()
            if stop.requested:
                write_checkpoint(...)
                raise stop.error(f"at step {n}; wrote {path}, continue with --resume")

A second signal while the first is being answered (a checkpoint that hangs on a slow disk) stops
at once: it raises Interrupted from where the program is; files being written are left as they
were (every writer goes through a temporary file). SIGKILL cannot be caught; the checkpoints and
the flushed time series are what such a run keeps.
"""

from __future__ import annotations

import signal

from zfwarp.config.errors import Interrupted


class StopRequest:
    """Context manager: installs SIGINT and SIGTERM handlers that set ``signal`` (the first signal
    number received), and puts the previous handlers back on exit. Main thread only (Python's rule)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signal: int | None = None
        self._previous = {}

    @property
    def requested(self) -> bool:
        return self.signal is not None

    @property
    def name(self) -> str:
        """The first signal's name (SIGINT, SIGTERM)."""
        return signal.Signals(self.signal).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signal

    def error(self, detail: str) -> Interrupted:
        """The one-line error to raise once the state is saved: 'stopped by SIGTERM <detail>'."""
        return Interrupted(f"stopped by {signal.Signals(self.signal).name} {detail}", self.exit_code)

    def _handle(self, signum, frame):
        if self.signal is not None:
            raise Interrupted(f"stopped by a second {signal.Signals(signum).name} before the state was saved",
                              128 + signum)
        self.signal = signum

    def __enter__(self):
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():  # None: a handler not set from Python
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        self._previous.clear()
