"""Sweeps end to end through ``rtht sweep``: the built-in paper-table3, a seeded Monte Carlo TOML
sweep, the Dask path on a loopback LocalCluster; validation before anything runs; failed and
aborted cases recorded without stopping the sweep. Durations are short for test speed."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench import scenarios
from bench.app import sweeps
from bench.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_FILES = (sweeps.SUMMARY_CSV, sweeps.SUMMARY_MD, sweeps.SUMMARY_PNG, sweeps.SWEEP_JSON)

MONTE_CARLO = """
[sweep]
name = "mc-ideal"
base = "ideal"
kind = "monte_carlo"
samples = 8
seed = 1
[sweep.set]
"run.compare_reference" = false
[sweep.uniform]
"ns.mass" = [500.0, 600.0]
"controller.stiffness_scale" = [0.8, 1.25]
[sweep.choice]
"controller.horizon" = [3, 5]
"""


def rtht(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "bench", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def check_summary(out: Path, ids: list[str]) -> list[dict[str, str]]:
    for name in SUMMARY_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    rows = read_csv(out / sweeps.SUMMARY_CSV)
    assert [r["id"] for r in rows] == ids
    for case in ids:
        metrics = json.loads((out / sweeps.CASES_DIR / case / "metrics.json").read_text())
        assert metrics["status"] == "completed"
    table = (out / sweeps.SUMMARY_MD).read_text()
    for label in ("J1 overall", "J2 overall", "J3 overall", "J3 dynamic", "ref. error", "status"):
        assert label in table
    return rows


def test_paper_table3_sweep(tmp_path):
    out = tmp_path / "t3"
    proc = rtht("sweep", "paper-table3", "--workers", "2", "--duration", "3", "--out", str(out),
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    ids = ["baseline", "k_half", "k_double", "tau_half", "tau_double"]
    rows = check_summary(out, ids)
    assert all(r["status"] == "completed" and r["stable"] == "True" for r in rows)
    by_id = {r["id"]: r for r in rows}
    assert float(by_id["k_half"]["controller.stiffness_scale"]) == 0.5
    # summary.csv writes floats with %.6g: half a unit of the 6th digit of 0.09 (measured: 0)
    assert float(by_id["tau_double"]["controller.tau_model"]) == pytest.approx(0.09, rel=0,
                                                                              abs=5e-8)
    # Every case ran the requested duration.
    metrics = json.loads((out / "cases" / "baseline" / "metrics.json").read_text())
    assert metrics["scenario"]["run"]["duration"] == 3.0
    # The table carries the paper's numbers beside the bench's (Source: paper Table 3).
    assert "2.321" in (out / sweeps.SUMMARY_MD).read_text()


def test_monte_carlo_toml_sweep_is_seeded(tmp_path):
    path = tmp_path / "mc.toml"
    path.write_text(MONTE_CARLO)
    first, again = sweeps.load(str(path), duration=0.5), sweeps.load(str(path), duration=0.5)
    assert len(first.cases) == 8
    assert [c.overrides for c in first.cases] == [c.overrides for c in again.cases]
    masses = [s.ns.mass for s in first.scenarios]
    assert all(500.0 <= m <= 600.0 for m in masses) and len(set(masses)) == 8
    assert {s.controller.horizon for s in first.scenarios} <= {3, 5}
    assert all(s.run.duration == 0.5 and not s.run.compare_reference for s in first.scenarios)

    out = tmp_path / "mc"
    proc = rtht("sweep", str(path), "--duration", "0.5", "--workers", "2", "--out", str(out),
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = check_summary(out, [f"{i:03d}" for i in range(8)])
    # %.6g of 500..600 kg rounds to 1e-3 kg: half of that (the bare approx's rel 1e-6 was
    # 5.0e-4..6.0e-4 kg; measured: 4.76e-4 kg)
    assert [float(r["ns.mass"]) for r in rows] == pytest.approx(masses, rel=0, abs=5e-4)


def test_dask_local_cluster(tmp_path):
    pytest.importorskip("distributed")
    path = tmp_path / "grid.toml"
    path.write_text('[sweep]\nbase = "ideal"\nkind = "grid"\n'
                    '[sweep.set]\n"run.compare_reference" = false\n'
                    '[sweep.grid]\n"controller.stiffness_scale" = [0.5, 2.0]\n')
    out = tmp_path / "dask"
    proc = rtht("sweep", str(path), "--scheduler", "local", "--workers", "2", "--duration",
                "0.5", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    check_summary(out, ["000", "001"])


def test_dask_scheduler_address_sends_results_back(tmp_path):
    """A scheduler given by address is treated as remote: workers return the run directories
    and the client writes them (here a loopback cluster started by the test)."""
    distributed = pytest.importorskip("distributed")
    path = tmp_path / "grid.toml"
    path.write_text('[sweep]\nbase = "reference"\nkind = "grid"\n'
                    '[sweep.grid]\n"ns.mass" = [500.0, 600.0]\n')
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        out = tmp_path / "remote"
        proc = rtht("sweep", str(path), "--scheduler", cluster.scheduler_address,
                    "--duration", "0.5", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    check_summary(out, ["000", "001"])
    assert (out / "cases" / "001" / "timeseries.npz").is_file()


@pytest.mark.parametrize("text, key", [
    ('[sweep]\nbase = "ideal"\n[sweep.grid]\n"controller.stiffnes_scale" = [1, 2]\n',
     "controller.stiffnes_scale"),
    ('[sweep]\nbase = "ideal"\nkind = "monte_carlo"\n[sweep.uniform]\n"nss.mass" = [1, 2]\n',
     "nss.mass"),
    ('[sweep]\nbase = "ideal"\n[sweep.grid]\n"ns.mass" = [500, -1]\n', "ns.mass"),
    ('[sweep]\nbase = "ideal"\nsamples = 3\nkinds = "grid"\n', "sweep.kinds"),
])
def test_bad_sweep_exits_2_before_running(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    proc = rtht("sweep", str(path), "--out", str(out), cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], proc.stderr
    assert not out.exists()


def test_unknown_builtin_sweep():
    with pytest.raises(ConfigError, match="paper-table3"):
        sweeps.load("no-such-sweep")


def test_builtin_sweeps_validate():
    robust = sweeps.load("robustness", duration=1.0)
    assert robust.scenarios[0].run.plant == "mujoco"
    assert set(robust.keys) == {"cords.hysteresis", "controller.stiffness_scale",
                                "controller.prediction_steps", "transfer.delay_steps",
                                "sensors.force_noise", "ns.mass"}
    delays = [s.transfer.delay_steps for s in robust.scenarios]
    assert len(set(delays)) == 3  # base, no spread, double spread


def test_failed_case_is_recorded_not_raised(tmp_path, monkeypatch):
    from bench.app import runner

    def explode(scenario, out_dir=None, **_):
        raise RuntimeError("solver blew up")

    monkeypatch.setattr(runner, "execute", explode)
    scenario = scenarios.load("ideal", ["run.duration=0.1"])
    row = sweeps.run_case(scenario, str(tmp_path / "case"))
    assert row["status"] == "failed: RuntimeError: solver blew up"
    assert row["stable"] is False and row["J2"] is None
    assert "solver blew up" in (tmp_path / "case" / "error.txt").read_text()


def test_summary_marks_aborted_and_non_finite_cases(tmp_path):
    sweep = sweeps.build("t", "test", "ideal",
                         [sweeps.Case(f"c{i}", f"case {i}", {"ns.mass": m})
                          for i, m in enumerate((500.0, 550.0, 600.0, 650.0))],
                         ["ns.mass"], duration=0.1)
    good = {"status": "completed", "J1": {"overall": 0}, "J2": {"overall": 0.1},
            "J3": {"overall": 0.01}, "J3_dynamic": {"overall": 0.2},
            "reference_error": {"overall": 0.3}, "wall_s": 1.0}
    rows = [sweeps.summary_row(good),
            sweeps.summary_row({**good, "status": "aborted: interlock x"}),
            sweeps.summary_row({**good, "J2": {"overall": float("nan")}}),
            sweeps.failed_row("worker died")]
    assert [r["stable"] for r in rows] == [True, False, False, False]
    full = [{"id": c.id, "label": c.label, "ns.mass": s.ns.mass, **r}
            for c, s, r in zip(sweep.cases, sweep.scenarios, rows)]
    sweeps.write_summary(sweep, full, tmp_path)
    table = (tmp_path / sweeps.SUMMARY_MD).read_text()
    assert table.count("**no**") == 3 and "aborted: interlock x" in table
    assert [r["status"] for r in read_csv(tmp_path / sweeps.SUMMARY_CSV)][3] == "failed: worker died"
    assert (tmp_path / sweeps.SUMMARY_PNG).stat().st_size > 0


@pytest.mark.parametrize("flag", [[], ["--plots"]])
def test_case_plots_only_with_the_flag(tmp_path, flag):
    path = tmp_path / "two.toml"
    path.write_text('[sweep]\nbase = "ideal"\nkind = "grid"\n'
                    '[sweep.set]\n"run.compare_reference" = false\n'
                    '[sweep.grid]\n"controller.stiffness_scale" = [0.5, 2.0]\n')
    out = tmp_path / "out"
    proc = rtht("sweep", str(path), "--duration", "0.5", "--workers", "2", "--out", str(out),
                "--quiet", *flag, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (out / sweeps.SUMMARY_PNG).stat().st_size > 0  # always drawn
    for case in ("000", "001"):
        pngs = sorted(p.name for p in (out / sweeps.CASES_DIR / case).glob("*.png"))
        assert ("coordinates.png" in pngs) == bool(flag), pngs
        assert bool(pngs) == bool(flag), pngs


def test_sweep_summary_in_svg(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text('[sweep]\nbase = "ideal"\nkind = "grid"\n'
                    '[sweep.set]\n"run.compare_reference" = false\n'
                    '[sweep.grid]\n"controller.stiffness_scale" = [0.5]\n')
    out = tmp_path / "out"
    proc = rtht("sweep", str(path), "--duration", "0.3", "--workers", "1", "--out", str(out),
                "--quiet", "--plots", "--plot-format", "svg", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (out / "summary.svg").read_text().lstrip().startswith(("<?xml", "<svg"))
    assert not (out / sweeps.SUMMARY_PNG).exists()
    assert (out / sweeps.CASES_DIR / "000" / "coordinates.svg").is_file()


def _series(case_dir: Path) -> dict:
    import numpy as np

    with np.load(case_dir / "timeseries.npz") as data:
        return {k: data[k] for k in data.files if k != "controller_time_us"}


def test_a_two_worker_sweep_gives_every_case_of_a_serial_run_exactly(tmp_path):
    """Forked workers (bench/app/workers.py: the parent's kernels and shared truth inherited)
    compute what one worker computes, and what run_case computes in this process, to the
    bit: every series of timeseries.npz (controller_time_us, a wall clock, aside) and every
    metric but the wall times."""
    import numpy as np

    sweep = sweeps.build("t", "test", "ideal",
                         [sweeps.Case(f"k{s:g}", f"k {s:g}", {"controller.stiffness_scale": s})
                          for s in (0.5, 1.0, 2.0)], ("controller.stiffness_scale",), 0.5)
    for workers in (1, 2):
        rows = sweeps.run_sweep(sweep, tmp_path / f"w{workers}", workers=workers)
        assert [r["status"] for r in rows] == ["completed"] * 3
    for case, scenario in zip(sweep.cases, sweep.scenarios):
        serial = tmp_path / "serial" / case.id
        assert sweeps.run_case(scenario, str(serial))["status"] == "completed"
        ref = _series(serial)
        ref_metrics = json.loads((serial / "metrics.json").read_text())
        for workers in (1, 2):
            folder = tmp_path / f"w{workers}" / sweeps.CASES_DIR / case.id
            got = _series(folder)
            assert sorted(got) == sorted(ref)
            for key in ref:
                assert np.array_equal(got[key], ref[key], equal_nan=True), (workers, case.id, key)
            metrics = json.loads((folder / "metrics.json").read_text())
            for key in ("J1", "J2", "J3", "J3_dynamic", "reference_error"):
                assert metrics[key] == ref_metrics[key], (workers, case.id, key)


def test_the_pool_forks_where_the_system_can():
    import multiprocessing

    from bench.app import workers

    expected = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    assert workers.start_method() == expected
