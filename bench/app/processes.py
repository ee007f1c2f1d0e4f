"""Process plumbing: worker processes of a sweep that never outlive their parent, stopping them
on a signal, and a call forked beside this process (:class:`ForkedCall`).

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


def die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent dies, however the parent ends
    (Linux ``prctl(PR_SET_PDEATHSIG)``; elsewhere nothing)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def init_worker(parent_pid: int) -> None:
    """Signals and parent watch of a pool worker (see the module docstring)."""
    from bench.app.signals import Interrupts

    Interrupts().install()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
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


def start_method() -> str:
    """The start method of a sweep's pool: "fork" where the system has it (a worker inherits
    the parent's imported modules and loaded kernels, so it starts at once), else "spawn"
    (a worker imports the bench and loads the kernels from the cache itself)."""
    import multiprocessing

    return "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"


def fork_helps(asked: bool | None, paced: bool) -> bool:
    """Whether to run a piece of work in a :class:`ForkedCall` beside this process: as
    ``asked`` where a forked child is possible (``fork`` exists, this process is not
    daemonic); ``asked`` None: only where a child can help (more than one allowed core, not
    a paced run, not a pool worker, whose sweep already runs cases in parallel)."""
    import multiprocessing

    if multiprocessing.current_process().daemon:
        return False  # a daemonic process may not have children
    if asked is not None:
        return asked and "fork" in multiprocessing.get_all_start_methods()
    if paced or multiprocessing.parent_process() is not None:
        return False
    import threading

    if threading.active_count() > 1:
        return False  # another thread (a plug-in's) may hold a lock the forked child would wait on
    if "fork" not in multiprocessing.get_all_start_methods():
        return False
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (cores or 1) > 1


class ForkedCallFailed(RuntimeError):
    """A :class:`ForkedCall` did not give its result: ``line`` says why in one line (the
    child's exception, or its exit without an answer)."""

    def __init__(self, line: str) -> None:
        super().__init__(line)
        self.line = line


def _forked_child(target: Callable, args: tuple, conn) -> None:
    """The child of a :class:`ForkedCall`: ``target(*args)`` sent back through ``conn``. It
    ignores SIGINT and SIGHUP (the parent decides whether the result is still wanted) and dies
    of SIGTERM (:meth:`ForkedCall.stop`) or with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()
    try:
        message = ("result", target(*args))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which records it
        message = ("failed", f"{type(exc).__name__}: {exc}".splitlines()[0][:300])
    conn.send(message)
    conn.close()


class ForkedCall:
    """``target(*args)`` in a forked child process while this one goes on: the fork shares the
    parent's loaded modules and data, so it starts in milliseconds and nothing is imported or
    copied again (the ``fork`` start method; the caller checks that it is available). Used for
    the truth beside the loop (bench/app/truth.py) and half of the figures
    (bench/app/plots.py) and compiling ahead on a cold start (bench/app/workers.py
    ``compile_ahead``)."""

    def __init__(self, process, conn, what: str) -> None:
        self._process = process
        self._conn = conn
        self.what = what

    @classmethod
    def start(cls, target: Callable, args: tuple, what: str) -> "ForkedCall":
        """Fork the child; ``what`` names it (in its process name and its failures)."""
        import multiprocessing

        context = multiprocessing.get_context("fork")
        receive, send = context.Pipe(duplex=False)
        process = context.Process(target=_forked_child, args=(target, args, send),
                                  name=f"rtht-{what}", daemon=True)
        process.start()
        send.close()  # the child holds the sending end: its exit ends the pipe
        return cls(process, receive, what)

    def result(self) -> object:
        """Wait for the child's return value; :class:`ForkedCallFailed` for its exception or
        its exit without an answer, KeyboardInterrupt from a signal to this process while
        waiting."""
        try:
            kind, value = self._conn.recv()
        except EOFError:
            self._process.join()
            raise ForkedCallFailed(f"the {self.what} process ended with exit code "
                                   f"{self._process.exitcode} before sending its result"
                                   ) from None
        self._process.join()
        if kind == "failed":
            raise ForkedCallFailed(value)
        return value

    def stop(self) -> None:
        """End the child if it still runs (interrupted or unwanted) and close the pipe."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()
