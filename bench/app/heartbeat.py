"""A line at least every :data:`PERIOD` seconds while a command works on without printing.

A command's phases (``runner.execute``'s ``log``) can be long and silent: numba compiling the
kernels on a first run, the monolithic truth, an identification, a video's frames, a sweep's
warm-up before its first case. :class:`Heartbeat` wraps the command's line printer; while it
is entered, a daemon thread prints one line whenever nothing has been printed for ``period``
seconds: what is being done (the last phase line), and, while numba compiles a kernel in this
process (numba's ``numba:compile`` event, raised only when a kernel is not in the cache), its
name and for how long it has compiled::

    ... compiling bench.ns.generated.ns_terms (4 s; 9 kernels compiled so far)
    ... still simulating the monolithic truth

Every line goes through the wrapped printer, so it carries the command's elapsed time. The
thread only reads what the phase lines and the compile listener record, and prints, holding
:data:`_PRINTING`; a fork (the truth's child, a sweep's workers) waits for that lock, so a
child never inherits a stream locked by a print of this thread that it will not finish.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable

from numba.core import event

#: Longest silence, in seconds, before a heartbeat line (assumed: a command silent for 10 s
#: looks hung; the margin covers a machine under load, and the thread wakes every TICK).
PERIOD = 7.0
#: Seconds between two checks of the silence by the thread.
TICK = 0.5
#: Held by a heartbeat thread while it prints, and by :func:`os.fork` around a fork.
_PRINTING = threading.Lock()
if hasattr(os, "register_at_fork"):
    os.register_at_fork(before=_PRINTING.acquire, after_in_parent=_PRINTING.release,
                        after_in_child=_PRINTING.release)


def kernel_name(dispatcher) -> str:
    """``module.function`` of a numba dispatcher (its Python function)."""
    func = getattr(dispatcher, "py_func", None)
    if func is None:
        return str(dispatcher)
    return f"{func.__module__}.{func.__qualname__}"


def _internal(name: str) -> bool:
    return name.startswith(("None.", "numba.", "<"))


class Heartbeat:
    """``log(line)`` of a command, plus a line every ``period`` s of silence while entered.

    ``heartbeat(line)`` prints a phase line (and remembers it as what is being done);
    :meth:`beat` marks that something else was printed (a progress line); ``log`` None makes
    a heartbeat that prints nothing (``--quiet``)."""

    def __init__(self, log: Callable[[str], None] | None, period: float = PERIOD):
        self._log = log
        self.period = period
        self.phase = ""
        self.compiled = 0
        self._compiling: list[tuple[str, float]] = []  # nested compiles, innermost last
        self._last = time.perf_counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listener = None

    # -- what the command prints ---------------------------------------------------------
    def __call__(self, line: str) -> None:
        # A phase line names what it does; its parenthesised remarks need not be repeated.
        self.phase = line.strip().split(" (", 1)[0].rstrip(".")
        self._print(line)

    def beat(self) -> None:
        self._last = time.perf_counter()

    def note(self, phase: str) -> None:
        """Something was printed (a progress line, by the caller) and ``phase`` is now what
        the heartbeat says is being done."""
        self.phase = phase
        self.beat()

    def progress(self, inner: Callable | None) -> Callable | None:
        """A progress callback that calls ``inner`` and counts as a printed line."""
        if inner is None:
            return None

        def call(*args) -> None:
            inner(*args)
            self.beat()

        return call

    def _print(self, line: str) -> None:
        self._last = time.perf_counter()
        if self._log is not None:
            self._log(line)

    # -- the thread ----------------------------------------------------------------------
    def status(self) -> str:
        """The heartbeat line: the kernel being compiled, if any, else the phase."""
        # The innermost kernel of the bench (or a user's) being compiled: numba's own
        # implementations it compiles on the way (module None or numba.*) say nothing.
        stack = list(self._compiling)
        compiling = [(n, t) for n, t in stack if not _internal(n)] or stack
        if compiling:
            name, since = compiling[-1]
            return (f"... compiling {name} ({time.perf_counter() - since:.0f} s; "
                    f"{self.compiled} kernels compiled so far)")
        return f"... still {self.phase or 'working'}"

    def _run(self) -> None:
        while not self._stop.wait(TICK):
            if time.perf_counter() - self._last >= self.period:
                with _PRINTING:
                    self._print(self.status())

    def __enter__(self) -> "Heartbeat":
        if self._log is None:
            return self
        self._listener = _CompileListener(self)
        event.register("numba:compile", self._listener)
        self._last = time.perf_counter()
        self._thread = threading.Thread(target=self._run, daemon=True, name="rtht-heartbeat")
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._listener is not None:
            event.unregister("numba:compile", self._listener)


class _CompileListener(event.Listener):
    """numba's ``numba:compile`` listener: the stack of kernels being compiled."""

    def __init__(self, heartbeat: Heartbeat):
        self.heartbeat = heartbeat

    def on_start(self, event) -> None:
        name = kernel_name(event.data.get("dispatcher"))
        self.heartbeat._compiling.append((name, time.perf_counter()))

    def on_end(self, event) -> None:
        if self.heartbeat._compiling:
            self.heartbeat._compiling.pop()
        self.heartbeat.compiled += 1
