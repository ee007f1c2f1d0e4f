"""Robustness sweeps: many runs of one scenario with some fields changed, and their summary.

Three modules: :mod:`~bench.app.sweeps.spec` (what a sweep is: cases, built-in sweeps, sweep
files), :mod:`~bench.app.sweeps.execute` (running the cases on a pool or on Dask) and
:mod:`~bench.app.sweeps.summary` (rows, tables, figures); their public names are re-exported
here.

A sweep is a base scenario and a list of cases, each a set of field overrides; every case is
validated by the scenario machinery (:mod:`bench.scenarios`) before anything runs, so a bad
key or value is a ConfigError (exit 2) naming it. The cases run through
:func:`bench.app.runner.execute` in a process pool (``workers``), or on Dask (``scheduler`` an
address, or ``"local"`` for a LocalCluster on 127.0.0.1; the optional ``dask`` extra). Each case
writes its own run directory ``DIR/cases/<id>/``; the sweep writes ``DIR/sweep.json`` (the
definition), ``DIR/summary.csv``, ``DIR/summary.md`` (a table like the paper's Table 3) and
``DIR/summary.png`` (J2 and J3 over the swept values, unstable cases marked). A case that
raises, aborts or ends with non-finite metrics is recorded as such and never stops the sweep.

Built-in sweeps (:data:`BUILTIN`): ``paper-table3`` (model mismatch on the ideal plant, paper
Table 3) and ``robustness`` (plant nonlinearity and mismatch on the mujoco plant). A sweep
file (TOML)::

    [sweep]
    base = "ideal"              # a built-in scenario or a scenario file (relative to this one)
    kind = "monte_carlo"        # or "grid"
    samples = 8                 # monte_carlo: number of cases
    seed = 1                    # monte_carlo: seed of the draws
    [sweep.set]                 # fixed overrides of every case
    "run.duration" = 3.0
    [sweep.grid]                # grid: every combination of these values
    "controller.stiffness_scale" = [0.5, 1.0, 2.0]
    [sweep.uniform]             # monte_carlo: uniform draws in [low, high] (ints rounded)
    "ns.mass" = [500.0, 600.0]
    [sweep.choice]              # monte_carlo: draws from a list
    "controller.prediction_steps" = [1, 2]
"""

from bench.app.sweeps.execute import failed_row, read_sweep, run_case, run_sweep
from bench.app.sweeps.spec import (BUILTIN, CASES_DIR, COORDINATOR_KEYS, KINDS, SUMMARY_CSV,
                                   SUMMARY_MD, SUMMARY_PNG, SWEEP_JSON, Case, Sweep, build,
                                   builtin_descriptions, coordinator_entries, coordinator_variants,
                                   coordinators_sweep, load, load_file, split_key, value_of)
from bench.app.sweeps.summary import (METRIC_COLUMNS, STABLE_J2_LIMIT, coordinator_name,
                                      format_markdown, plot_league, plot_summary, ranked, row_keys,
                                      summary_row, write_summary)

__all__ = ["BUILTIN", "CASES_DIR", "COORDINATOR_KEYS", "KINDS", "METRIC_COLUMNS",
           "STABLE_J2_LIMIT", "SUMMARY_CSV", "SUMMARY_MD", "SUMMARY_PNG", "SWEEP_JSON", "Case",
           "Sweep", "build", "builtin_descriptions", "coordinator_entries", "coordinator_name",
           "coordinator_variants", "coordinators_sweep", "failed_row", "format_markdown", "load",
           "load_file", "plot_league", "plot_summary", "ranked", "read_sweep", "row_keys",
           "run_case", "run_sweep", "split_key", "summary_row", "value_of", "write_summary"]
