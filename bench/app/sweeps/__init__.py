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
Table 3), ``robustness`` (plant nonlinearity and mismatch on the mujoco plant), ``coordinators``
(the league) and ``uncertainty`` (seeded uncertainty trials, below). A sweep file (TOML)::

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

Uncertainty trials (``kind = "uncertainty"``, :func:`~bench.app.sweeps.spec.uncertainty_sweep`):
every coordinator on the nominal plant and on ``trials`` plants drawn with ``seed`` from an
uncertainty set over plant fields (sections cords, transfer, hexapod, hydraulic, sensors; the
controller section, the coordinator's own model, is never drawn). Every coordinator runs the
same plants; each field has its own stream, ``numpy.random.default_rng([seed, crc32(key)])``,
so the draws do not depend on the coordinators, the other fields or their order::

    [sweep]
    base = "mujoco"
    kind = "uncertainty"
    trials = 10                 # drawn plants (besides the nominal one)
    seed = 0
    coordinators = ["regulation", "horiuchi"]   # controller.kind values; default: every built-in
    # uncertainty = "mujoco-default"    # a named set (UNCERTAINTY_SETS; the default) or:
    [sweep.uncertainty]
    "transfer.delay_steps" = {relative = 0.15}                  # nominal (1 +- 0.15), per DOF
    "cords.stiffness" = {uniform = [0.8, 1.2], scale = true}    # nominal x U[0.8, 1.2]
    "sensors.force_noise" = {log_uniform = [0.5, 2.0], scale = true}

Integer fields are rounded; the cases are validated like any input. The summary adds
``trials.csv`` (per coordinator and index: nominal, mean, sample std, min, max over the
completed drawn plants, and the counts completed / aborted / failed), a statistics table at
the top of summary.md and ``trials.png`` (the unit-free reference error per coordinator,
nominal marked).
"""

from bench.app.sweeps.execute import failed_row, read_sweep, run_case, run_sweep
from bench.app.sweeps.spec import (BUILTIN, CASES_DIR, COORDINATOR_KEYS, DEFAULT_UNCERTAINTY,
                                   DISTRIBUTIONS, KINDS, PLANT_SECTIONS, SUMMARY_CSV, SUMMARY_MD,
                                   SUMMARY_PNG, SWEEP_JSON, TRIALS_CSV, TRIALS_PNG,
                                   UNCERTAINTY_SETS, Case, Sweep, Trials, build,
                                   builtin_descriptions, check_distribution, coordinator_entries,
                                   coordinator_variants, coordinators_sweep, draw_plants, load,
                                   load_file, split_key, uncertainty_sweep, value_of)
from bench.app.sweeps.summary import (METRIC_COLUMNS, STABLE_J2_LIMIT, TRIAL_INDICES,
                                      coordinator_name, format_markdown, format_trials_table,
                                      plot_league, plot_summary, ranked, row_keys, summary_row,
                                      trial_statistics, write_summary, write_trials)

__all__ = ["BUILTIN", "CASES_DIR", "COORDINATOR_KEYS", "DEFAULT_UNCERTAINTY", "DISTRIBUTIONS",
           "KINDS", "METRIC_COLUMNS", "PLANT_SECTIONS", "STABLE_J2_LIMIT", "SUMMARY_CSV",
           "SUMMARY_MD", "SUMMARY_PNG", "SWEEP_JSON", "TRIALS_CSV", "TRIALS_PNG", "TRIAL_INDICES",
           "UNCERTAINTY_SETS", "Case", "Sweep", "Trials", "build", "builtin_descriptions",
           "check_distribution", "coordinator_entries", "coordinator_name",
           "coordinator_variants", "coordinators_sweep", "draw_plants", "failed_row",
           "format_markdown", "format_trials_table", "load", "load_file", "plot_league",
           "plot_summary", "ranked", "read_sweep", "row_keys", "run_case", "run_sweep",
           "split_key", "summary_row", "trial_statistics", "uncertainty_sweep", "value_of",
           "write_summary", "write_trials"]
