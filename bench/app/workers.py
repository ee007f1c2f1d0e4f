"""Warm-up of compiled kernels: one compilation, shared by the processes of a run or a sweep.

:func:`compile_ahead` compiles a coordinator's kernels in a forked child on a cold start;
:func:`warm_kernels` loads every kernel a sweep's cases run (and their shared truths) in the
sweep's parent before its workers fork. The process plumbing (pool workers, forked calls) is
bench/app/processes.py, re-exported here for the callers that know it from this module.
"""

from __future__ import annotations

from bench.app.processes import (STOP_GRACE, WATCH_PERIOD, ForkedCall,  # noqa: F401
                                 ForkedCallFailed, die_with_parent, fork_helps, init_worker,
                                 start_method, stop_pool, told_to_stop)

#: Control steps of the short run by which a sweep's parent loads (or compiles) the kernels
#: of its cases before its workers fork (assumed: every per-step kernel is called in the
#: first steps).
WARM_STEPS = 8


def _cache_is_empty() -> bool:
    from pathlib import Path

    import numba

    folder = Path(numba.config.CACHE_DIR)  # numba keeps one subfolder per source folder
    return not any(folder.rglob("*.nbi")) if folder.is_dir() else False


def compile_ahead(scenario, truth: bool = True) -> "ForkedCall | None":
    """On a cold start (numba's cache folder, controllers/numba_cache.py, holds no kernel
    yet): a forked child (:class:`ForkedCall`) compiles the kernels of ``scenario``'s
    coordinator (and of its truth) into the cache on the second core while this process
    builds the plant and the NS and compiles theirs; the loop reaches the coordinator later
    (the truth last) and loads their kernels from the cache. Returns the child, to
    :meth:`ForkedCall.stop` once the run is over, or None when nothing was forked (a warm
    cache, no ``fork``, a monolithic plant, a plug-in coordinator, whose code may have
    effects). ``truth`` False: leave the truth's kernels out (the run simulates its truth in
    a child of its own, which compiles them). The child writes nothing but cache files."""
    import multiprocessing

    from bench.coordinators import BUILDERS
    from bench.rig import MONOLITHIC_PLANTS as MONOLITHIC

    if ("fork" not in multiprocessing.get_all_start_methods()
            or multiprocessing.current_process().daemon  # it may not have children
            or scenario.run.plant in MONOLITHIC or scenario.controller.kind not in BUILDERS
            or not _cache_is_empty()):
        return None
    return ForkedCall.start(_compile_coordinator, (scenario, truth), "compile")


def _compile_coordinator(scenario, truth: bool) -> None:
    """Compile (into the cache) what the loop's first coordinator step compiles: the
    coordinator's kernels, and the predictive cords' gain, called with arrays of the types
    the loop passes (float64, C-contiguous; a step that fails on them has compiled the
    kernels it reached before it failed); then the kernels of the monolithic truth
    (a truth of WARM_STEPS steps), which the run needs after its loop."""
    import contextlib

    import numpy as np

    from bench.coordinators import as_coordinator, make_coordinator, run_info
    from bench.ns.model import NumericalSubstructure
    from bench.ps.model import PredictiveCords
    from controllers.base import NSTerms

    coordinator = as_coordinator(make_coordinator(scenario))
    ns = NumericalSubstructure(scenario)
    cords = PredictiveCords(scenario)
    info = run_info(scenario)
    info.clock.qdd_ns = ns.a
    # A positive-definite mass matrix and a full-rank interface Jacobian (not the NS's, whose
    # kernel this process leaves to the parent), so that the step runs its solver's path.
    np.fill_diagonal(ns.M, 1.0)
    np.fill_diagonal(ns.J, 1.0)
    terms = NSTerms(M=ns.M, f=ns.f, J=ns.J, K_ns=ns.K, C_ns=ns.C)
    q, qd, lam = np.zeros(6), np.zeros(6), np.zeros(ns.lam.shape)
    with contextlib.suppress(Exception):
        coordinator.bind(info)
        coordinator.reset()
        coordinator.step(q, qd, lam, ns.q, ns.qd, ns.lam, terms, cords.G)
    with contextlib.suppress(Exception):
        cords.update(q)
    if truth and scenario.run.compare_reference:  # the truth's, needed only after the loop
        from bench.app.truth import truth_of

        with contextlib.suppress(Exception):
            truth_of(_short(scenario))


def _short(scenario):
    """``scenario`` cut to :data:`WARM_STEPS` control steps."""
    import dataclasses

    from bench.config import DT

    return dataclasses.replace(scenario, run=dataclasses.replace(scenario.run,
                                                                 duration=WARM_STEPS * DT))


def warm_kernels(scenarios, truth_dir: str | None = None) -> None:
    """Load (or, in a cold cache, compile) in this process the kernels that ``scenarios``
    run, before a pool of workers forks from it: each worker then inherits them, none loads
    or compiles them again, and two workers never compile the same kernel at once.

    One run of :data:`WARM_STEPS` steps of the first scenario of each distinct (plant,
    coordinator kind, QP backend, integrator), its coordinator's kernels compiled ahead on
    the second core when the cache is cold (:func:`compile_ahead`); and the monolithic truth
    of every plant that more than one scenario shares, written to ``truth_dir``
    (:func:`bench.app.truth.cached_truth`), which the cases read instead of computing it each
    (two workers starting on cases of the same plant would both compute it). A warm-up that
    fails is skipped: the case that needs it fails, or loads its kernels, by itself."""
    import collections

    from bench.app.truth import cached_truth, truth_key
    from bench.loop.hybrid import run_hybrid
    from bench.rig import MONOLITHIC_PLANTS as MONOLITHIC

    import dataclasses

    from bench.coordinators import BUILDERS

    seen: set[tuple] = set()
    for scenario in scenarios:
        if scenario.controller.kind not in BUILDERS:
            # A plug-in is the user's code: it runs only in the workers, where it cannot take
            # the sweep down (sys.exit, os._exit, a crash, a hang). The plant's and the NS's
            # kernels are warmed with a built-in coordinator instead.
            scenario = dataclasses.replace(
                scenario, controller=dataclasses.replace(scenario.controller, kind="naive"))
        key = (scenario.run.plant, scenario.controller.kind, scenario.controller.backend,
               scenario.ns.integrator)
        if key in seen or scenario.run.plant in MONOLITHIC:
            continue
        seen.add(key)
        ahead = compile_ahead(scenario)
        try:
            run_hybrid(_short(scenario))
        except Exception:
            pass
        finally:
            if ahead is not None:
                ahead.stop()
    if truth_dir is None:
        return
    shared = collections.Counter(truth_key(s) for s in scenarios if s.run.compare_reference)
    done: set[str] = set()
    for scenario in scenarios:
        key = truth_key(scenario)
        if shared.get(key, 0) > 1 and key not in done and scenario.run.plant not in MONOLITHIC:
            done.add(key)
            try:
                cached_truth(scenario, truth_dir)
            except Exception:
                pass
