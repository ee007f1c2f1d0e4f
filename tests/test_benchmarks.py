"""``rtht bench --smoke --json``: the benchmark suite runs and its JSON has the documented
structure (docs/design.md §5, issue 5). Timings are never asserted."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from bench.app import benchmarks

EXPECTED = ["ns.eval", "ns.linearize", "ns.step", "plant.ideal.step", "plant.mujoco.step",
            "plant.mujoco.mj_step_bare", "plant.mujoco_hydraulic.step", "controller.closed_form",
            "controller.regulation_adaptive",
            *[f"controller.mpc.N{n}.{b}" for b in ("daqp", "osqp") for n in (1, 5, 10, 20)],
            "controller.mpc.N10.daqp.bounds_active", "controller.mpc.N10.osqp.bounds_active",
            "controller.naive", "controller.horiuchi", "controller.model_based",
            "controller.tracking_mpc",
            "loop.mujoco.closed_form", "loop.mujoco.closed_form.plant_step",
            "loop.mujoco.closed_form.controller", "loop.mujoco.closed_form.other",
            "loop.mujoco.eight_links.closed_form",
            "loop.ideal.closed_form", "loop.ideal.daqp", "run.end_to_end", "startup.cold"]


def _positive(value) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value > 0


@pytest.fixture(scope="module")
def smoke_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "bench", "bench", "--smoke", "--json",
                           str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(out.read_text()), proc.stdout


def test_smoke_json_has_every_row_with_finite_positive_times(smoke_rows):
    rows, _ = smoke_rows
    assert isinstance(rows, list)
    names = [r["name"] for r in rows]
    assert names == EXPECTED
    for r in rows:
        for key in ("median_us", "p99_us", "max_us"):
            assert _positive(r[key]), (r["name"], key, r[key])
        assert r["median_us"] <= r["p99_us"] <= r["max_us"]


def test_loop_rows_carry_realtime_factor_and_mujoco_ratio(smoke_rows):
    rows, _ = smoke_rows
    by_name = {r["name"]: r for r in rows}
    for name in ("loop.mujoco.closed_form", "loop.mujoco.eight_links.closed_form",
                 "loop.ideal.closed_form", "loop.ideal.daqp"):
        assert _positive(by_name[name]["realtime_factor"]), name
        assert by_name[name]["status"] == "completed"
    eight = by_name["loop.mujoco.eight_links.closed_form"]
    assert eight["links"] == 8 and _positive(eight["ratio_to_mj_step_bare"])
    mujoco = by_name["loop.mujoco.closed_form"]
    assert _positive(mujoco["ratio_to_mj_step_bare"])
    assert mujoco["substeps"] >= 1
    expected = mujoco["median_us"] / (mujoco["substeps"] * mujoco["mj_step_bare_us"])
    # the same quotient through JSON: a few ulps (measured: 0)
    assert mujoco["ratio_to_mj_step_bare"] == pytest.approx(expected, rel=1e-15, abs=0)
    assert not any("realtime_factor" in r for r in rows if not r["name"].startswith("loop."))


def test_table_is_printed_with_one_line_per_row(smoke_rows):
    _, stdout = smoke_rows
    for name in EXPECTED:
        assert any(line.startswith(name + " ") for line in stdout.splitlines()), name


def test_row_statistics_and_check():
    r = benchmarks.row("x", np.array([1.0, 2.0, 3.0, 100.0]))
    assert r["median_us"] == 2.5 and r["max_us"] == 100.0 and r["calls"] == 4
    benchmarks.check_rows([r])
    with pytest.raises(ValueError, match="median_us"):
        benchmarks.check_rows([{**r, "median_us": float("nan")}])


def test_scaling_rows_cover_horizons_and_cords():
    settings = benchmarks.Settings(calls=3, warmup=1, loop_duration=0.1)
    rec = benchmarks.record_states(duration=0.05)
    rows = benchmarks.scaling_rows(settings, rec, horizons=(1, 2), backends=("closed_form",),
                                   cords=(2, 5), cord_horizons=(2,))
    assert [r["name"] for r in rows] == ["scaling.N1.closed_form", "scaling.N2.closed_form",
                                         "scaling.cords2.N2", "scaling.cords5.N2"]
    assert [r["variables"] for r in rows] == [10, 20, 16, 22]
    benchmarks.check_rows(rows)


def test_settings_are_validated():
    with pytest.raises(ValueError, match="calls"):
        benchmarks.Settings(calls=0, warmup=0, loop_duration=1.0)
    with pytest.raises(ValueError, match="loop_duration"):
        benchmarks.Settings(calls=1, warmup=0, loop_duration=0.0)


def test_whole_command_rows_carry_their_wall_times(smoke_rows):
    rows, _ = smoke_rows
    by_name = {r["name"]: r for r in rows}
    end = by_name["run.end_to_end"]
    assert _positive(end["wall_s"]) and _positive(end["loop_wall_s"])
    assert end["ratio_to_loop"] == pytest.approx(end["wall_s"] / end["loop_wall_s"], rel=1e-15,
                                                 abs=0)  # measured: 0
    assert end["ratio_to_loop"] > 1.0        # the command includes its loop
    assert _positive(by_name["startup.cold"]["wall_s"])


def test_sweep_smoke_rows(tmp_path):
    out = tmp_path / "sweep.json"
    proc = subprocess.run([sys.executable, "-m", "bench", "bench", "--sweep", "--smoke",
                           "--quiet", "--json", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(out.read_text())
    assert [r["name"] for r in rows] == ["sweep.workers1", "sweep.workers2", "sweep.dask_local"]
    benchmarks.check_rows(rows)
    for r in rows:
        assert r["cases"] == len(benchmarks.SWEEP_SCALES)
        assert _positive(r["wall_s"]) and _positive(r["cases_per_minute"]), r
        assert r["cases_per_minute"] == pytest.approx(60.0 * r["cases"] / r["wall_s"],
                                                      rel=1e-15, abs=0)  # measured: 0
    one, two, dask = rows
    assert two["speedup"] == pytest.approx(one["wall_s"] / two["wall_s"], rel=1e-15,
                                           abs=0)  # measured: 0
    assert _positive(two["speedup"])
    # a difference of walls, possibly near 0 s: a few ulps of the wall times (measured: 0)
    assert dask["overhead_per_case_s"] == pytest.approx(
        (dask["wall_s"] - two["wall_s"]) / two["cases"], rel=1e-15,
        abs=1e-15 * dask["wall_s"] / two["cases"])
    for name in ("sweep.workers1", "sweep.workers2", "sweep.dask_local"):
        assert any(line.startswith(name + " ") for line in proc.stdout.splitlines()), name
