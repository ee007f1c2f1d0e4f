"""Running a sweep: each case through :func:`bench.app.runner.execute`, on a process pool or
on Dask, its run folder ``DIR/cases/<id>/`` and a summary row; ``sweep.json`` and the summary
files once every case has ended (bench/app/sweeps/summary.py).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench.app.sweeps.spec import CASES_DIR, SWEEP_JSON, Case, Sweep, Trials, value_of
from bench.app.sweeps.summary import (METRIC_COLUMNS, format_cell, jsonable, row_keys, summary_row,
                                      write_summary)
from bench.config import Scenario
from bench.errors import ConfigError

Log = Callable[[str], None]


def failed_row(message: str) -> dict[str, Any]:
    row: dict[str, Any] = {"status": f"failed: {message}", "stable": False, "wall_s": None,
                           "error": message, "reference_error_null": ""}
    for _, _, column, _, _ in METRIC_COLUMNS:
        row[column] = None
    return row


def _stopped(started: bool) -> dict[str, Any]:
    """The row of a case whose worker was stopped on a signal before it reported: it had
    started (its folder exists) or it was still queued."""
    if not started:
        return failed_row("not run (the sweep was interrupted)")
    return {**failed_row("its worker was stopped"),
            "status": "aborted: interrupted, its worker was stopped"}


def run_case(scenario: Scenario, out_dir: str | None,
             truth_dir: str | None = None, plots: bool = False,
             plot_format: str = "png") -> dict[str, Any]:
    """Run one case (in a worker); never raises. With ``out_dir`` None the run directory is
    returned as {"files": {name: bytes}} for the caller to write (remote Dask workers).
    ``truth_dir``: a folder shared by the cases to compute the truth once per distinct plant
    (:func:`bench.app.runner.cached_truth`). ``plots``: draw the case's figures too (off by
    default: a sweep is read from its summary, and the figures cost wall time per case), in
    ``plot_format`` (png, svg or pdf)."""
    tmp = None
    from bench.app.processes import told_to_stop

    if told_to_stop():  # a stopped worker handed a queued case
        return failed_row("not run (the sweep was interrupted)")
    try:
        from bench.app import runner
        from bench.loop import realtime

        realtime.limit_blas_threads(1)  # as rtht run: tiny matrices, and workers share cores
        target = out_dir
        if target is None:
            tmp = tempfile.mkdtemp(prefix="rtht-case-")
            target = tmp
        Path(target).mkdir(parents=True, exist_ok=True)
        try:
            metrics = runner.execute(scenario, target, plots=plots, truth_cache=truth_dir,
                                     plot_format=plot_format, force=True,  # its case folder
                                     interrupts=_installed())
            row = summary_row(metrics)
        except KeyboardInterrupt:  # told to stop (bench/app/workers.py)
            row = _as_written(target)
        except Exception as exc:  # a failed case is recorded, never raised
            row = failed_row(f"{type(exc).__name__}: {exc}".splitlines()[0])
            Path(target, "error.txt").write_text(traceback.format_exc())
        if tmp is not None:
            row["files"] = {p.name: p.read_bytes() for p in Path(tmp).iterdir() if p.is_file()}
        return row
    except Exception as exc:
        return failed_row(f"{type(exc).__name__}: {exc}".splitlines()[0])
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _installed():
    """The worker's signal handler (bench/app/workers.py init_worker), so that the case's
    writes are deferred spans a SIGTERM cannot cut; None outside a pool worker."""
    import signal

    from bench.app.signals import Interrupts

    owner = getattr(signal.getsignal(signal.SIGTERM), "__self__", None)
    return owner if isinstance(owner, Interrupts) else None


def _as_written(target: str) -> dict[str, Any]:
    """The row of a case stopped by a signal: what its folder holds (the loop's results are
    written before anything else), else "interrupted before its loop"."""
    from bench.analysis import results

    try:
        return summary_row(results.load(target).metrics)
    except Exception:  # noqa: BLE001 - nothing (readable) was written
        return {**failed_row("interrupted before its loop"),
                "status": "aborted: interrupted before its loop"}


def _run_pool(jobs: list[tuple[int, Scenario, str]], workers: int,
              done: Callable[[int, dict], None], truth_dir: str | None = None,
              interrupts=None, plots: bool = False, plot_format: str = "png") -> None:
    """Run ``jobs`` (index, scenario, out_dir) in a process pool; a case whose worker dies
    is retried alone in a fresh pool, and recorded as failed if its worker dies again.

    The pool forks where the system can (bench/app/workers.py start_method), after this process
    has loaded the cases' kernels and computed the truths they share (warm_kernels): a worker
    starts with nothing to import, load or compile. Workers never outlive this process
    (bench/app/workers.py). On a signal (KeyboardInterrupt
    here) nothing more is dispatched: queued cases are cancelled, running ones are told to
    stop (they end "aborted: interrupted" and are recorded as such), and the interrupt is
    raised again once every case that ended is recorded.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from bench.app import workers as workers_mod
    from bench.app.signals import NoInterrupts

    interrupts = interrupts if interrupts is not None else NoInterrupts()
    context = multiprocessing.get_context(workers_mod.start_method())
    # Kernels and shared truths once, here: forked workers inherit them, spawned ones load
    # them from the cache (bench/app/workers.py warm_kernels).
    from bench.loop import realtime

    realtime.limit_blas_threads(1)  # as every case does; and no BLAS pool across a fork
    workers_mod.warm_kernels([scenario for _, scenario, _ in jobs], truth_dir)
    pending = list(jobs)
    alone = False
    while pending:
        batch, pending = (pending[:1], pending[1:]) if alone else (pending, [])
        broken: list[tuple[int, Scenario, str]] = []
        with ProcessPoolExecutor(max_workers=1 if alone else min(workers, len(batch)),
                                 mp_context=context, initializer=workers_mod.init_worker,
                                 initargs=(os.getpid(),)) as pool:
            futures = {pool.submit(run_case, scenario, out, truth_dir, plots, plot_format):
                       (i, scenario, out)
                       for i, scenario, out in batch}
            finished: set = set()

            def collect(future) -> None:
                job = futures[future]
                finished.add(future)
                try:
                    done(job[0], future.result())
                except (BrokenProcessPool, KeyboardInterrupt):
                    if interrupts.interrupted:
                        done(job[0], _stopped(Path(job[2]).exists()))
                    else:
                        broken.append(job)
                except Exception as exc:
                    done(job[0], failed_row(f"{type(exc).__name__}: {exc}"))

            try:
                for future in as_completed(futures):
                    collect(future)
            except KeyboardInterrupt:
                with interrupts.deferred():
                    rest = {f: job for f, job in futures.items() if f not in finished}
                    for future in workers_mod.stop_pool(pool, rest, collect):
                        i, _, out = futures[future]
                        done(i, _stopped(Path(out).exists()))
                raise
        if alone:
            for job in broken:
                done(job[0], failed_row("the worker process died"))
        else:
            pending = sorted(broken) + pending
            alone = True


def _dask_client(scheduler: str, workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--scheduler", "Dask is not installed; install the extra with "
                                         "pip install 'rtht-bench[dask]'") from None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        return Client(cluster), cluster
    _probe(scheduler)
    # The client in a daemon thread, waited for SCHEDULER_TIMEOUT: a server that accepts the
    # connection and never speaks would otherwise hang the sweep (the thread is left behind).
    import threading

    made: list = []

    def connect() -> None:
        try:
            made.append(Client(scheduler, timeout=SCHEDULER_TIMEOUT))
        except BaseException as exc:  # noqa: BLE001 - reported below
            made.append(exc)

    thread = threading.Thread(target=connect, name="rtht-dask-connect", daemon=True)
    thread.start()
    thread.join(SCHEDULER_TIMEOUT + 1.0)
    if not made:
        raise ConfigError("--scheduler", f"the Dask scheduler {scheduler!r} did not answer within "
                                         f"{SCHEDULER_TIMEOUT:g} s (is it a Dask scheduler?)")
    if isinstance(made[0], BaseException):
        exc = made[0]
        text = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
        raise ConfigError("--scheduler", f"cannot reach the Dask scheduler {scheduler!r} within "
                                         f"{SCHEDULER_TIMEOUT:g} s: {text}")
    return made[0], None


#: Seconds to connect to a Dask scheduler and hear its answer (assumed: a scheduler on a lab
#: network answers in well under a second; a slow one may be given --scheduler local instead).
SCHEDULER_TIMEOUT = 10.0


def _probe(scheduler: str) -> None:
    """Refuse at once a tcp:// scheduler address where nothing listens (ConfigError)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(scheduler)
    if parts.scheme != "tcp" or parts.hostname is None or parts.port is None:
        return
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=SCHEDULER_TIMEOUT):
            pass
    except OSError as exc:
        raise ConfigError("--scheduler", f"cannot reach the Dask scheduler {scheduler!r} "
                                         f"(timeout {SCHEDULER_TIMEOUT:g} s): "
                                         f"{exc.strerror or exc}") from None


def _run_dask(jobs: list[tuple[int, Scenario, str]], scheduler: str, workers: int,
              done: Callable[[int, dict], None], truth_dir: str | None = None,
              plots: bool = False, plot_format: str = "png") -> None:
    """Run ``jobs`` on Dask. A LocalCluster shares this filesystem, so its workers write their
    run directories; remote workers send them back and they are written here."""
    from distributed import as_completed

    from bench.app import workers as workers_mod

    if scheduler == "local":  # one compilation into the cache the local workers load from
        workers_mod.warm_kernels([scenario for _, scenario, _ in jobs], truth_dir)
    client, cluster = _dask_client(scheduler, workers)
    local = cluster is not None
    try:
        futures = {}
        for i, scenario, out in jobs:
            future = client.submit(run_case, scenario, out if local else None,
                                   truth_dir if local else None, plots, plot_format,
                                   pure=False,
                                   key=f"rtht-case-{os.getpid()}-{i}-{Path(out).name}")
            futures[future] = (i, out)
        try:
            for future in as_completed(list(futures)):
                _record_dask(future, futures[future], done)
        except KeyboardInterrupt:
            client.cancel(list(futures))  # queued and running cases alike
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _record_dask(future, job: tuple[int, str], done: Callable[[int, dict], None]) -> None:
    """Record a finished Dask case, writing a remote worker's files here."""
    i, out = job
    try:
        row = future.result()
    except Exception as exc:  # e.g. KilledWorker
        row = failed_row(f"{type(exc).__name__}: {exc}".splitlines()[0])
    files = row.pop("files", None)
    if files:
        Path(out).mkdir(parents=True, exist_ok=True)
        for name, blob in files.items():
            Path(out, name).write_bytes(blob)
    done(i, row)


def run_sweep(sweep: Sweep, out_dir: str | os.PathLike, workers: int = 2,
              scheduler: str | None = None, log: Log | None = None,
              interrupts=None, plots: bool = False,
              plot_format: str = "png") -> list[dict[str, Any]]:
    """Run every case of ``sweep`` into ``out_dir/cases/<id>/``; write the summary files.

    ``plots``: also draw every case's figures (:func:`bench.app.plots.plot_run`); summary.png is
    always drawn. ``plot_format``: png, svg or pdf, of the cases' figures and the summary's.

    Returns the summary rows in case order (see :func:`summary_row`, plus "id", "label" and
    the swept values).
    """
    out = Path(out_dir)
    (out / CASES_DIR).mkdir(parents=True, exist_ok=True)
    (out / SWEEP_JSON).write_text(json.dumps(jsonable(sweep.to_dict()), indent=2) + "\n")
    jobs = [(i, scenario, str(out / CASES_DIR / case.id))
            for i, (case, scenario) in enumerate(zip(sweep.cases, sweep.scenarios))]
    rows: list[dict[str, Any] | None] = [None] * len(jobs)

    def done(i: int, row: dict[str, Any]) -> None:
        case, scenario = sweep.cases[i], sweep.scenarios[i]
        row.pop("files", None)
        full = {"id": case.id, "label": case.label,
                **{key: value_of(scenario, key) for key in row_keys(sweep)}, **row}
        rows[i] = full
        if log is not None:
            finished = sum(r is not None for r in rows)
            log(f"  [{finished}/{len(rows)}] {case.id}: {full['status']}, "
                f"J2 {format_cell(full['J2'])} %, ref. error {format_cell(full['reference_error'])} %")

    def summarize(missing: str) -> list[dict[str, Any]]:
        final = [row if row is not None else {"id": c.id, "label": c.label,
                                              **{k: value_of(s, k) for k in row_keys(sweep)},
                                              **failed_row(missing)}
                 for row, c, s in zip(rows, sweep.cases, sweep.scenarios)]
        write_summary(sweep, final, out, plot_format)
        return final

    # The monolithic truth once per distinct plant, shared by the cases through this folder
    # (fresh for every sweep run, so never stale; removed at the end).
    truth_dir = tempfile.mkdtemp(dir=out, prefix=".truth-")
    from bench.app.signals import NoInterrupts

    interrupts = interrupts if interrupts is not None else NoInterrupts()
    try:
        if scheduler:
            _run_dask(jobs, scheduler, workers, done, truth_dir, plots, plot_format)
        else:
            _run_pool(jobs, workers, done, truth_dir, interrupts, plots, plot_format)
    except KeyboardInterrupt:
        with interrupts.deferred():  # each case as it ended; the queued ones never ran
            summarize("not run (the sweep was interrupted)")
        raise
    finally:
        shutil.rmtree(truth_dir, ignore_errors=True)
    return summarize("not run")


def read_sweep(out_dir: str | os.PathLike) -> tuple[Sweep, list[dict[str, Any]]]:
    """A finished (or interrupted) sweep folder: its definition (sweep.json, without resolved
    scenarios) and the summary rows rebuilt from each case's metrics.json (a case without
    one is "not run"). ConfigError ("--from") if the folder holds no sweep."""
    from bench.analysis import results

    out = Path(out_dir)
    try:
        spec = json.loads((out / SWEEP_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError("--from", f"{str(out)!r} holds no readable {SWEEP_JSON}: {exc}") from None
    cases = tuple(Case(c["id"], c["label"], c.get("overrides", {})) for c in spec["cases"])
    sweep = Sweep(name=spec["name"], description=spec["description"], base=spec["base"],
                  cases=cases, keys=tuple(spec["keys"]), scenarios=(),
                  league=bool(spec.get("league")), variants=dict(spec.get("variants") or {}),
                  trials=Trials.from_dict(spec["trials"]) if spec.get("trials") else None)
    rows = []
    for case in cases:
        head = {"id": case.id, "label": case.label}
        try:
            run = results.load(out / CASES_DIR / case.id)
        except results.ResultsNotFound:
            rows.append({**head, **failed_row("not run")})
            continue
        scenario = run.scenario
        for key in row_keys(sweep):
            section, name = key.split(".")
            value = (scenario.get(section) or {}).get(name)
            head[key] = tuple(value) if isinstance(value, list) else value
        rows.append({**head, **summary_row(run.metrics)})
    return sweep, rows
