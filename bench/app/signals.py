"""SIGINT, SIGTERM and SIGHUP as one "interrupt", and spans of work no interrupt may cut.

:class:`Interrupts` installs one handler for the three signals: outside a
:meth:`Interrupts.deferred` span the first signal raises KeyboardInterrupt in the main thread
(the loop turns it into "aborted: interrupted", :mod:`bench.app.runner` then skips the long
truth simulation); inside one (writing the results, swapping the folder in),
and for every later signal, it is only counted, so a second Ctrl-C or a SIGTERM while the
results are written cannot lose them.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupts:
    """The signal handler of one ``rtht`` command; ``count`` signals received so far."""

    def __init__(self) -> None:
        self.count = 0
        self.names: list[str] = []
        self._depth = 0
        self._raised = False
        self._old: dict[int, object] = {}

    @property
    def interrupted(self) -> bool:
        return self.count > 0

    def install(self) -> "Interrupts":
        """Handle SIGINT, SIGTERM, SIGHUP (main thread only; a no-op elsewhere)."""
        if threading.current_thread() is threading.main_thread():
            for sig in SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        """Put the previous handlers back; after an interrupt, ignore the signals instead (the
        command is ending with its results written; a late signal must not kill it and
        change its exit status)."""
        for sig, old in self._old.items():
            signal.signal(sig, signal.SIG_IGN if self.count else old)
        self._old.clear()

    def _handle(self, signum, frame) -> None:
        self.count += 1
        self.names.append(signal.Signals(signum).name)
        # Only one signal raises (the first outside a deferred span): the command is winding
        # down after it, and a burst (Ctrl-C held, a SIGTERM after it) must not cut the
        # clean-up that keeps the results, wherever it lands.
        if self._depth == 0 and not self._raised:
            self._raised = True
            raise KeyboardInterrupt(signal.Signals(signum).name)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A span in which signals are counted, not raised."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1

    def __enter__(self) -> "Interrupts":
        return self.install()

    def __exit__(self, *exc) -> None:
        self.restore()


class NoInterrupts(Interrupts):
    """For library calls without a handler: never interrupted, deferred spans do nothing."""

    def install(self) -> "Interrupts":
        return self
