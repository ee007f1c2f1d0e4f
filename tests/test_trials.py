"""Seeded uncertainty trials: sweep files of kind "uncertainty" and the built-in sweep
``uncertainty`` (bench/app/sweeps/spec.py), their statistics (trials.csv, summary.md,
trials.png; bench/app/sweeps/summary.py). The draws are bit-identical for a seed, the same
whatever the coordinators, inside their stated ranges; the statistics are numpy's of the case
rows; a tiny sweep runs end to end through ``python -m bench sweep``; bad input exits 2 naming
the key. Durations are short for test speed."""

from __future__ import annotations

import csv
import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench import scenarios
from bench.app import sweeps
from bench.app.cli import main
from bench.app.sweeps import spec, summary
from bench.coordinators import BUILDERS

ROOT = Path(__file__).resolve().parents[1]

#: The tiny end-to-end sweep: 2 coordinators x (the nominal plant + 2 drawn ones) on the ideal
#: plant, 0.5 s runs with the pulse moved inside them (a run that ends before the load acts
#: has no reference error).
TINY = """
[sweep]
base = "ideal"
kind = "uncertainty"
trials = 2
seed = 3
coordinators = ["naive", "horiuchi"]
[sweep.set]
"run.duration" = 0.5
"ns.pulse_center" = 0.2
"ns.pulse_width" = 0.05
[sweep.uncertainty]
"transfer.tau" = {relative = 0.2}
"cords.stiffness" = {uniform = [0.8, 1.2], scale = true}
"""


def default_set() -> dict:
    table = spec.UNCERTAINTY_SETS[spec.DEFAULT_UNCERTAINTY][1]
    return {key: spec.check_distribution(key, dist) for key, dist in table.items()}


def plants_by_trial(sweep: sweeps.Sweep) -> dict[int, list[dict]]:
    """{trial: [each case's overrides without controller.kind]} of an uncertainty sweep."""
    out: dict[int, list[dict]] = {}
    for case in sweep.cases:
        plant = {k: v for k, v in case.overrides.items() if k != "controller.kind"}
        out.setdefault(sweep.trials.trial[case.id], []).append(plant)
    return out


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_builtin_uncertainty_sweep_runs_every_coordinator_on_the_same_plants():
    sweep = sweeps.load("uncertainty", duration=1.0)
    kinds = list(BUILDERS)
    assert sweep.trials.coordinators == tuple(kinds) and sweep.trials.count == 10
    assert len(sweep.cases) == len(kinds) * 11
    assert set(sweep.keys) == {"transfer.delay_steps", "cords.stiffness", "cords.hysteresis",
                               "sensors.force_noise", "hexapod.servo_frequency"}
    by_trial = plants_by_trial(sweep)
    assert sorted(by_trial) == list(range(11))
    assert by_trial[0] == [{}] * len(kinds)          # the nominal plant: nothing drawn
    for trial in range(1, 11):                        # common random numbers
        assert all(p == by_trial[trial][0] for p in by_trial[trial])
        assert set(by_trial[trial][0]) == set(sweep.keys)
    # The coordinator's own model is never drawn: every case's controller section is the base
    # scenario's with its kind.
    base = scenarios.load("mujoco")
    for case, scenario in zip(sweep.cases, sweep.scenarios):
        assert scenario.controller == dataclasses.replace(base.controller,
                                                          kind=case.overrides["controller.kind"])
        assert scenario.ns == base.ns and scenario.run.seed == base.run.seed
    assert "uncertainty" in sweeps.builtin_descriptions()


def test_a_kind_registered_later_joins_the_builtin_sweep_on_the_same_plants(monkeypatch):
    from bench import config, coordinators

    before = sweeps.load("uncertainty", duration=1.0)
    monkeypatch.setitem(coordinators.BUILDERS, "naive_test", ("a test kind", None))
    monkeypatch.setattr(config, "COORDINATOR_KINDS", (*config.COORDINATOR_KINDS, "naive_test"))
    grown = sweeps.load("uncertainty", duration=1.0)
    assert len(grown.cases) == len(before.cases) + 11
    assert {t: p[0] for t, p in plants_by_trial(grown).items()} == \
        {t: p[0] for t, p in plants_by_trial(before).items()}
    assert "trial10-naive_test" in grown.trials.trial


def test_draws_are_bit_identical_for_a_seed_and_differ_for_another():
    nominal = scenarios.load("mujoco")
    first = spec.draw_plants(default_set(), nominal, 10, seed=0)
    again = spec.draw_plants(default_set(), nominal, 10, seed=0)
    assert first == again                             # float ==: the same bits (no NaN here)
    assert [c.overrides for c in sweeps.load("uncertainty").cases] == \
        [c.overrides for c in sweeps.load("uncertainty").cases]
    other = spec.draw_plants(default_set(), nominal, 10, seed=1)
    for a, b in zip(first, other):
        for key in ("cords.stiffness", "cords.hysteresis", "sensors.force_noise",
                    "hexapod.servo_frequency"):
            assert a[key] != b[key], key
    assert [p["transfer.delay_steps"] for p in first] != \
        [p["transfer.delay_steps"] for p in other]


def test_the_coordinators_do_not_change_the_plants_drawn():
    one = spec.uncertainty_sweep(1.0, trials=4, seed=5, kinds=["naive"])
    three = spec.uncertainty_sweep(1.0, trials=4, seed=5,
                                   kinds=["horiuchi", "regulation", "naive"])
    assert {t: p[0] for t, p in plants_by_trial(one).items()} == \
        {t: p[0] for t, p in plants_by_trial(three).items()}
    # Each field has its own stream: more trials extend the list, and another field or another
    # order of the set leaves a field's draws alone.
    nominal = scenarios.load("mujoco")
    table = default_set()
    few = spec.draw_plants(table, nominal, 3, seed=7)
    assert spec.draw_plants(table, nominal, 6, seed=7)[:3] == few
    alone = spec.draw_plants({"cords.stiffness": table["cords.stiffness"]}, nominal, 3, seed=7)
    reordered = spec.draw_plants(dict(reversed(list(table.items()))), nominal, 3, seed=7)
    assert [p["cords.stiffness"] for p in alone] == [p["cords.stiffness"] for p in few]
    assert reordered == few


def test_drawn_fields_stay_inside_their_stated_ranges():
    nominal = scenarios.load("mujoco")
    plants = spec.draw_plants(default_set(), nominal, 200, seed=0)
    delays = np.array([p["transfer.delay_steps"] for p in plants])
    assert all(isinstance(v, int) for p in plants for v in p["transfer.delay_steps"])
    d = np.array(nominal.transfer.delay_steps)
    # +-15 % of each DOF's delay, then rounded to whole steps: within half a step more.
    assert np.all(np.abs(delays - d) <= 0.15 * d + 0.5)
    assert np.all(delays.min(axis=0) < d) and np.all(delays.max(axis=0) > d)
    ranges = {"cords.stiffness": (0.8 * 1e4, 1.2 * 1e4),        # x[0.8, 1.2] of 10 kN/m
              "cords.hysteresis": (0.8 * 0.5, 1.2 * 0.5),       # x[0.8, 1.2] of 0.5
              "sensors.force_noise": (0.5 * 2.0, 2.0 * 2.0),    # x[0.5, 2] of 2 N
              "hexapod.servo_frequency": (0.9 * 20.0, 1.1 * 20.0)}
    for key, (low, high) in ranges.items():
        values = np.array([p[key] for p in plants])
        assert values.min() >= low and values.max() <= high, key
        # 200 draws reach within 5 % of the range of either end (measured: within 2.4 %)
        margin = 0.05 * (high - low)
        assert values.min() < low + margin and values.max() > high - margin
    # log-uniform noise: as many draws below the nominal 2 N as above (measured: 97 of 200)
    below = sum(p["sensors.force_noise"] < 2.0 for p in plants)
    assert 80 <= below <= 120


def fake_rows(sweep: sweeps.Sweep, seed: int = 4) -> list[dict]:
    """Summary rows of ``sweep`` with random index values; trial 2 of the first coordinator
    aborted and trial 3 failed, one completed case without a reference error."""
    rng = np.random.default_rng(seed)
    rows = []
    for case, scenario in zip(sweep.cases, sweep.scenarios):
        row = {"id": case.id, "label": case.label,
               **{k: sweeps.value_of(scenario, k) for k in summary.row_keys(sweep)},
               **sweeps.failed_row("x"), "status": "completed", "stable": True, "error": ""}
        for column in summary.TRIAL_INDICES:
            row[column] = float(rng.lognormal())
        rows.append(row)
    first = sweep.trials.coordinators[0]
    by_id = {r["id"]: r for r in rows}
    by_id[f"trial02-{first}"]["status"] = "aborted: interlock max_velocity on x at t = 0.5 s"
    by_id[f"trial03-{first}"].update(sweeps.failed_row("the worker process died"))
    by_id[f"trial04-{first}"]["reference_error_unitless"] = None
    return rows


def test_the_statistics_are_numpys_of_the_case_rows(tmp_path):
    sweep = spec.uncertainty_sweep(1.0, trials=5, seed=2, kinds=["naive", "horiuchi"],
                                   base="ideal", uncertainty={"transfer.tau": {"relative": 0.2}})
    rows = fake_rows(sweep)
    stats = summary.trial_statistics(sweep, rows)
    assert len(stats) == 2 * len(summary.TRIAL_INDICES)
    for s in stats:
        kind = "naive" if s["coordinator"] == "naive" else "horiuchi"
        drawn = [r for r in rows
                 if r["controller.kind"] == kind and not r["id"].startswith("nominal")]
        values = [r[s["index"]] for r in drawn
                  if r["status"] == "completed" and r[s["index"]] is not None]
        nominal = next(r for r in rows if r["id"] == f"nominal-{kind}")
        # the same numbers through the same numpy calls (measured: equal to the last bit)
        assert s["mean"] == pytest.approx(np.mean(values), rel=1e-12, abs=0)
        assert s["std"] == pytest.approx(np.std(values, ddof=1), rel=1e-12, abs=0)
        assert (s["min"], s["max"]) == (min(values), max(values))
        assert s["nominal"] == nominal[s["index"]] and s["n"] == len(values)
        assert s["trials"] == 5
        expected = (3, 1, 1) if kind == "naive" else (5, 0, 0)
        assert (s["completed"], s["aborted"], s["failed"]) == expected
    naive = {s["index"]: s for s in stats if s["coordinator"] == "naive"}
    assert naive["reference_error_unitless"]["n"] == 2 and naive["J2"]["n"] == 3

    summary.write_trials(sweep, rows, tmp_path)
    written = read_csv(tmp_path / spec.TRIALS_CSV)
    assert [(r["coordinator"], r["index"]) for r in written] == \
        [(s["coordinator"], s["index"]) for s in stats]
    for r, s in zip(written, stats):                  # repr of a float reads back exactly
        assert float(r["mean"]) == s["mean"] and float(r["std"]) == s["std"]
    assert (tmp_path / spec.TRIALS_PNG).stat().st_size > 0
    table = "\n".join(summary.format_trials_table(sweep, rows))
    u = naive["reference_error_unitless"]
    assert (f"| naive | 3 / 1 / 1 | {summary.format_cell(u['nominal'])} | "
            f"{summary.format_cell(u['mean'])} | {summary.format_cell(u['std'])} |") in table


def rtht(*args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "bench", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


def test_a_tiny_uncertainty_sweep_through_the_cli(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "out"
    proc = rtht("sweep", str(path), "--workers", "1", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name in (spec.TRIALS_CSV, spec.TRIALS_PNG, spec.SUMMARY_CSV, spec.SUMMARY_MD):
        assert (out / name).stat().st_size > 0, name
    trials = read_csv(out / spec.TRIALS_CSV)
    assert [(r["coordinator"], r["index"]) for r in trials] == \
        [(c, i) for c in ("naive", "horiuchi") for i in summary.TRIAL_INDICES]
    assert all((r["trials"], r["completed"], r["aborted"], r["failed"]) == ("2", "2", "0", "0")
               for r in trials)
    cases = read_csv(out / spec.SUMMARY_CSV)
    assert sorted(r["id"] for r in cases) == sorted(
        f"{t}-{k}" for t in ("nominal", "trial01", "trial02") for k in ("naive", "horiuchi"))
    # Each case's drawn values are in its row (%.6g), the same for both coordinators.
    sweep = sweeps.load(str(path))
    drawn = {c.id: c.overrides for c in sweep.cases}
    for row in cases:
        for key in ("transfer.tau", "cords.stiffness"):
            expected = drawn[row["id"]].get(key, sweeps.value_of(sweep.scenarios[0], key))
            assert float(row[key]) == pytest.approx(expected, rel=5e-6, abs=0)  # %.6g
    by = {(r["coordinator"], r["index"]): r for r in trials}
    for kind in ("naive", "horiuchi"):
        values = [float(r["reference_error_unitless"]) for r in cases
                  if r["controller.kind"] == kind and r["id"].startswith("trial")]
        s = by[(kind, "reference_error_unitless")]
        assert float(s["mean"]) == pytest.approx(np.mean(values), rel=1e-12, abs=0)
        assert float(s["std"]) == pytest.approx(np.std(values, ddof=1), rel=1e-12, abs=0)
        assert float(s["min"]) == min(values) and float(s["max"]) == max(values)
        nominal = next(r for r in cases if r["id"] == f"nominal-{kind}")
        assert float(s["nominal"]) == float(nominal["reference_error_unitless"])
    # naive trails horiuchi on every plant here (measured: 77-147 % against 17-20 %)
    assert float(by[("naive", "reference_error_unitless")]["min"]) > \
        float(by[("horiuchi", "reference_error_unitless")]["max"])
    assert "Uncertainty trials: 2 plants drawn with seed 3" in (out / spec.SUMMARY_MD).read_text()
    # Another coordinator list runs the same plants: naive's cases alone give the same
    # numbers, bit for bit (summary.csv writes floats with repr).
    alone = tmp_path / "alone.toml"
    alone.write_text(TINY.replace('coordinators = ["naive", "horiuchi"]',
                                  'coordinators = ["naive"]'))
    proc = rtht("sweep", str(alone), "--workers", "1", "--out", str(tmp_path / "alone"),
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    naive = {r["id"]: r for r in cases if r["controller.kind"] == "naive"}
    for row in read_csv(tmp_path / "alone" / spec.SUMMARY_CSV):
        for column in ("transfer.tau", "cords.stiffness", *summary.TRIAL_INDICES):
            assert row[column] == naive[row["id"]][column], (row["id"], column)
    # The folder read back (read_sweep) gives the same statistics.
    again, rows = sweeps.read_sweep(out)
    assert again.trials == sweep.trials
    assert [s["mean"] for s in summary.trial_statistics(again, rows)] == \
        [None if r["mean"] == "" else float(r["mean"]) for r in trials]


BAD = '[sweep]\nbase = "ideal"\nkind = "uncertainty"\ntrials = 2\n'


@pytest.mark.parametrize("text, key", [
    (BAD + '[sweep.uncertainty]\n"cords.stifness" = {relative = 0.1}\n', "cords.stifness"),
    (BAD.replace("trials = 2", "trials = -1"), "sweep.trials"),
    (BAD + '[sweep.uncertainty]\n"cords.stiffness" = {uniform = [0.8]}\n', "cords.stiffness"),
    (BAD + '[sweep.uncertainty]\n"transfer.tau" = {relative = [0.1, 0.2]}\n', "transfer.tau"),
    (BAD + '[sweep.uncertainty]\n"cords.stiffness" = [0.8, 1.2]\n', "cords.stiffness"),
    (BAD + '[sweep.uncertainty]\n"cords.stiffness" = {uniform = [0.8, 1.2], relative = 0.1}\n',
     "cords.stiffness"),
    (BAD + '[sweep.uncertainty]\n"sensors.force_noise" = {log_uniform = [0.0, 2.0]}\n',
     "sensors.force_noise"),
    (BAD + '[sweep.uncertainty]\n"controller.stiffness_scale" = {relative = 0.1}\n',
     "controller.stiffness_scale"),
    (BAD + '[sweep.uncertainty]\n"cords.law" = {relative = 0.1}\n', "cords.law"),
    # an empty nominal value (the pretension that balances gravity) cannot be scaled
    (BAD + '[sweep.uncertainty]\n"cords.pretension" = {relative = 0.1}\n', "cords.pretension"),
    # drawn values are validated like any input: a hysteresis share above 1
    (BAD.replace("trials = 2", "trials = 8") +
     '[sweep.uncertainty]\n"cords.hysteresis" = {uniform = [0.5, 1.5]}\n', "cords.hysteresis"),
    (BAD + 'coordinators = ["regulaton"]\n', "sweep.coordinators"),
    (BAD + 'samples = 3\n', "sweep.samples"),
    (BAD + 'uncertainty = "no-such-set"\n', "sweep.uncertainty"),
    ('[sweep]\nbase = "ideal"\ntrials = 3\n[sweep.grid]\n"ns.mass" = [500.0]\n', "sweep.trials"),
])
def test_bad_uncertainty_input_exits_2_naming_the_key(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], lines
    assert not out.exists()


def test_negative_trials_exit_2_from_the_command_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD.replace("trials = 2", "trials = -3"))
    proc = rtht("sweep", str(path), "--out", str(tmp_path / "out"), cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "sweep.trials" in lines[0] and "-3" in lines[0], proc.stderr
