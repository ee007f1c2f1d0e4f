"""Worker processes of a sweep that never outlive their parent, and stopping them on a signal.

:func:`init_worker` runs first in every pool worker (``ProcessPoolExecutor(initializer=)``):

- SIGINT is ignored (a Ctrl-C at the terminal reaches the whole process group; the parent
  decides what happens to the running cases), SIGTERM and SIGHUP raise KeyboardInterrupt, so
  a case told to stop ends "aborted: interrupted" and writes its results;
- the worker dies with its parent, however the parent ends (SIGKILL included): on Linux the
  kernel sends it SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``), and a daemon
  thread checks every ``WATCH_PERIOD`` seconds that the parent is still its parent (other
  systems, or a parent that died before the prctl took effect). With the workers gone, the
  multiprocessing resource tracker sees its pipe close and exits too, and nothing keeps the
  sweep's stdout open (``rtht sweep | tee`` ends).

:func:`stop_pool` is what the parent does on a signal: cancel the queued cases, send the
running workers SIGTERM, wait up to ``grace`` seconds for their cases to end and report, then
SIGKILL whatever is left.
"""

from __future__ import annotations

import ctypes
import os
import signal
import threading
import time
from collections.abc import Callable

#: Seconds between two checks of the parent by a worker's watcher thread (assumed).
WATCH_PERIOD = 0.5
#: Seconds a running case has to end and write its results after SIGTERM (assumed: the
#: loop stops within a step and the truth is skipped; writing takes ~1 s).
STOP_GRACE = 30.0
_PR_SET_PDEATHSIG = 1


def init_worker(parent_pid: int) -> None:
    """Signals and parent watch of a pool worker (see the module docstring)."""
    from bench.app.signals import Interrupts

    Interrupts().install()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before the prctl
        os._exit(1)
    threading.Thread(target=_watch, args=(parent_pid,), daemon=True,
                     name="rtht-parent-watch").start()


def told_to_stop() -> bool:
    """True in a worker that has received SIGTERM or SIGHUP: it must not start another case
    (the pool may already have queued one to it). Read from the installed handler."""
    from bench.app.signals import Interrupts

    owner = getattr(signal.getsignal(signal.SIGTERM), "__self__", None)
    return isinstance(owner, Interrupts) and owner.interrupted


def _watch(parent_pid: int) -> None:
    while True:
        time.sleep(WATCH_PERIOD)
        if os.getppid() != parent_pid:
            os._exit(1)


def stop_pool(pool, futures: dict, collect: Callable[[object], None],
              grace: float = STOP_GRACE) -> list:
    """Cancel queued ``futures``, SIGTERM the running workers, collect the cases that end
    within ``grace`` s (``collect(future)``), SIGKILL the rest. Returns the futures that
    neither ran nor were cancelled cleanly (their workers were killed)."""
    from concurrent.futures import wait

    for future in futures:
        future.cancel()
    processes = list(getattr(pool, "_processes", {}).values())  # ProcessPoolExecutor's workers
    for process in processes:
        if process.is_alive():
            try:
                process.terminate()
            except (OSError, ValueError):
                pass
    running = [f for f in futures if not f.cancelled()]
    wait(running, timeout=grace)
    lost = []
    for future in running:
        if future.done() and not future.cancelled():
            collect(future)
        else:
            lost.append(future)
    for process in processes:
        if process.is_alive():
            process.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    return lost
