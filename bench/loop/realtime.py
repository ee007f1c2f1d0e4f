"""Soft real-time pacing of the hybrid-test loop against the wall clock (``rtht run --realtime``).

A :class:`Pacer` is a loop hook (``on_step(k, plant, ns)`` of :func:`bench.loop.hybrid.run_hybrid`,
called after step k). It holds the loop back until the wall-clock instant at which step
k + 1 is due, so that the simulated time advances at one second per second, for users who
couple the bench to external hardware-in-the-loop code. It only waits: it never touches the
plant, the NS or the coordinator, so a paced run gives the same numbers as an unpaced one.

Schedule. The deadlines are absolute (no drift, no re-anchoring after a late step): step k is
due at ``t_0 + k DT`` of wall time. The epoch t_0 is fixed when step 0 completes (the first
hook call), as ``t_0 = now - DT``: step 0 (first-call warm-ups) runs unpaced, and step 1 is
due at once. Waiting sleeps until ``spin`` before the deadline (``time.sleep`` overshoots
by tens of microseconds on Linux), then busy-waits the rest for precision.

Figures (:meth:`Pacer.summary`, microseconds):

- ``lateness_us``: median / p99 / max of (start of step k) - (its deadline), k >= 1; the start
  of a step is when the hook released it (>= 0 up to the clock's resolution);
- ``late_starts``: steps that started more than ``tolerance`` after their deadline;
- ``overruns``: steps that ended after the next step's deadline (no time left to wait);
- ``controller_deadline_misses``: steps whose controller time exceeded the period.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from bench.config import DT

#: The control period in nanoseconds (DT = 2^-11 s).
PERIOD_NS = round(DT * 1e9)
#: Busy-wait this long before each deadline instead of sleeping, ns (assumed: above the
#: ~50 us timer slack of a normal Linux thread, below the period).
SPIN_NS = 100_000
#: A step that starts more than this after its deadline counts as a late start, ns
#: (assumed: 10 % of the period).
LATE_TOLERANCE_NS = round(0.1 * DT * 1e9)

Hook = Callable[[int, Any, Any], None]


class Pacer:
    """Loop hook that paces the steps to the wall clock; see the module docstring.

    ``clock`` returns integer nanoseconds (``time.perf_counter_ns``); ``sleep`` takes seconds.
    ``lateness_ns`` (steps,) holds the lateness of each step's start (NaN for step 0 and for
    steps not run). Call :meth:`reset` (or build a new pacer) before each run.
    """

    def __init__(self, steps: int, period_ns: int = PERIOD_NS, spin_ns: int = SPIN_NS,
                 tolerance_ns: int = LATE_TOLERANCE_NS,
                 clock: Callable[[], int] = time.perf_counter_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if steps < 1:
            raise ValueError(f"steps must be at least 1, got {steps}")
        if period_ns <= 0 or spin_ns < 0 or tolerance_ns < 0:
            raise ValueError("period_ns must be positive, spin_ns and tolerance_ns non-negative")
        self.steps = steps
        self.period_ns = int(period_ns)
        self.spin_ns = int(spin_ns)
        self.tolerance_ns = int(tolerance_ns)
        self._clock = clock
        self._sleep = sleep
        self.lateness_ns = np.full(steps, np.nan)
        self.reset()

    def reset(self) -> None:
        """Forget the epoch and every record."""
        self.lateness_ns[:] = np.nan
        self.epoch_ns: int | None = None
        self.overruns = 0
        self.completed = 0

    def __call__(self, k: int, plant: Any = None, ns: Any = None) -> None:
        """Step k has completed: wait for the deadline of step k + 1 and record its lateness."""
        self.completed = k + 1
        if k + 1 >= self.steps:
            return
        now = self._clock()
        if self.epoch_ns is None:
            self.epoch_ns = now - self.period_ns
        deadline = self.epoch_ns + (k + 1) * self.period_ns
        if now > deadline:
            self.overruns += 1
        else:
            coarse = deadline - self.spin_ns - now
            if coarse > 0:
                self._sleep(coarse * 1e-9)
            while True:
                now = self._clock()
                if now >= deadline:
                    break
        self.lateness_ns[k + 1] = now - deadline

    def summary(self, controller_time_us: Sequence[float] | np.ndarray | None = None
                ) -> dict[str, Any]:
        """The ``"realtime"`` section of metrics.json (times in microseconds)."""
        late = self.lateness_ns[np.isfinite(self.lateness_ns)] * 1e-3
        if late.size:
            lateness = {"median": float(np.median(late)), "p99": float(np.percentile(late, 99)),
                        "max": float(late.max())}
        else:
            lateness = {"median": None, "p99": None, "max": None}
        out: dict[str, Any] = {
            "period_us": self.period_ns * 1e-3,
            "spin_us": self.spin_ns * 1e-3,
            "tolerance_us": self.tolerance_ns * 1e-3,
            "paced_steps": int(late.size),
            "lateness_us": lateness,
            "late_starts": int(np.count_nonzero(late > self.tolerance_ns * 1e-3)),
            "overruns": int(self.overruns),
            "controller_deadline_misses": None,
        }
        if controller_time_us is not None:
            times = np.asarray(controller_time_us, dtype=float)
            times = times[np.isfinite(times)]
            out["controller_deadline_misses"] = int(
                np.count_nonzero(times > self.period_ns * 1e-3))
        return out


#: Thread-count setters of the OpenBLAS builds numpy and scipy ship (64- and 32-bit ints).
_OPENBLAS_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                     "openblas_set_num_threads64_", "openblas_set_num_threads")


def limit_blas_threads(threads: int = 1) -> int:
    """Set every loaded OpenBLAS to ``threads`` threads; returns how many libraries were set.

    The loop's matrices are tiny (at most a few hundred rows): a BLAS worker pool never pays
    there, and on a busy machine waking it costs up to hundreds of milliseconds per call
    (OSQP's active-set refinement at N = 10: p99 236 ms with the default pool, 1.4 ms with one
    thread). Process-wide and not undone. It loads numpy and scipy.linalg first, so that both
    of their OpenBLAS builds are in the process; Linux only (/proc/self/maps), elsewhere it
    does nothing and returns 0.
    """
    import ctypes

    import numpy.linalg  # noqa: F401  (loads numpy's OpenBLAS)
    import scipy.linalg  # noqa: F401  (loads scipy's)

    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "openblas" in line.lower()}
    except OSError:
        return 0
    done = 0
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _OPENBLAS_SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter(ctypes.c_int(threads))
                done += 1
                break
    return done


def chain(*hooks: Hook | None) -> Hook | None:
    """One loop hook that calls ``hooks`` in order (None entries are left out)."""
    present = [hook for hook in hooks if hook is not None]
    if not present:
        return None
    if len(present) == 1:
        return present[0]

    def hook(k: int, plant: Any, ns: Any) -> None:
        for h in present:
            h(k, plant, ns)

    return hook
