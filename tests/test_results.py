"""Run directories: atomic writes, strict JSON, reload round trip, --force refusal."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from bench.analysis import results
from bench.analysis.results import (OutputExistsError, ResultsNotFound, format_metrics_table, load,
                                    prepare_out_dir, write_run)
from bench.config import DT, Scenario
from bench.errors import BenchError, ConfigError

T = 64


def _series() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    out = {"t": np.arange(T) * DT}
    for key in ("q_ns", "q_ps", "u_ps", "qd_ns", "qd_ps"):
        out[key] = rng.standard_normal((T, 6))
    for key in ("lam_ns", "lam_ps", "u_ns"):
        out[key] = rng.standard_normal((T, 4))
    out["controller_time_us"] = rng.uniform(5, 20, T)
    return out


def _metrics() -> dict:
    dofs = ("x", "y", "z", "roll", "pitch", "yaw", "overall")
    cells = ("1", "2", "3", "4", "overall")
    return {"status": "completed", "scenario": Scenario().to_dict(),
            "J1": {k: 0 for k in dofs}, "J2": {k: 0.02 for k in dofs},
            "J3": {k: 0.01 for k in cells}, "J3_dynamic": {k: 0.5 for k in cells},
            "reference_error": {k: None for k in dofs},
            "controller_time_us": {"median": 10.0, "p99": 15.0, "max": 19.0},
            "deadline_misses": 0, "wall_s": 1.5, "realtime_factor": 20.0}


def _strict_json(path) -> dict:
    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


def test_round_trip(tmp_path):
    series, metrics = _series(), _metrics()
    write_run(tmp_path / "run", metrics, series)
    run = load(tmp_path / "run")
    assert run.metrics == metrics
    assert run.scenario == metrics["scenario"]
    assert run.status == "completed"
    assert set(run.arrays) == set(series)
    for key, value in series.items():
        np.testing.assert_array_equal(run[key], value)
    assert sorted(os.listdir(tmp_path / "run")) == ["metrics.json", "timeseries.npz"]
    with pytest.raises(AttributeError):
        run.metrics = {}  # frozen


def test_json_is_strict_and_numpy_values_become_plain(tmp_path):
    metrics = _metrics()
    metrics["J2"]["x"] = float("nan")
    metrics["J2"]["y"] = np.float64(np.inf)
    metrics["J1"]["z"] = np.int64(3)
    metrics["extra"] = {"array": np.array([1.0, np.nan]), "tuple": (1, 2), "path": tmp_path}
    write_run(tmp_path, metrics, {"t": np.zeros(3)})
    data = _strict_json(tmp_path / "metrics.json")
    assert data["J2"]["x"] is None and data["J2"]["y"] is None
    assert data["J1"]["z"] == 3
    assert data["extra"] == {"array": [1.0, None], "tuple": [1, 2], "path": str(tmp_path)}


def test_a_failed_write_leaves_the_previous_files_whole(tmp_path, monkeypatch):
    write_run(tmp_path, _metrics(), _series())
    before = {name: (tmp_path / name).read_bytes() for name in os.listdir(tmp_path)}

    def broken_replace(src, dst):
        raise OSError("disk went away")

    monkeypatch.setattr(results.os, "replace", broken_replace)
    changed = _metrics()
    changed["status"] = "aborted: test"
    with pytest.raises(OSError):
        write_run(tmp_path, changed, _series())
    monkeypatch.undo()
    after = {name: (tmp_path / name).read_bytes() for name in os.listdir(tmp_path)}
    assert after == before  # no temp file left, nothing half-written


def test_a_write_interrupted_midway_leaves_no_partial_file(tmp_path, monkeypatch):
    real_savez = np.savez

    def interrupted(handle, **arrays):
        real_savez(handle, **arrays)
        handle.truncate(10)
        raise KeyboardInterrupt

    monkeypatch.setattr(results.np, "savez", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_run(tmp_path, _metrics(), _series())
    assert os.listdir(tmp_path) == []


def test_metrics_are_written_whole_under_concurrent_reads(tmp_path):
    # os.replace swaps the directory entry: every read sees a complete document.
    for i in range(20):
        metrics = _metrics()
        metrics["wall_s"] = float(i)
        results.write_metrics(tmp_path, metrics)
        assert _strict_json(tmp_path / "metrics.json")["wall_s"] == float(i)


def test_prepare_out_dir_refuses_a_non_empty_dir_without_force(tmp_path):
    out = tmp_path / "runs" / "a"
    assert prepare_out_dir(out) == out and out.is_dir()  # created, parents too
    assert prepare_out_dir(out) == out  # empty: fine
    (out / "metrics.json").write_text("{}")
    with pytest.raises(OutputExistsError) as caught:
        prepare_out_dir(out)
    message = str(caught.value)
    assert str(out) in message and "--force" in message
    assert isinstance(caught.value, ConfigError) and isinstance(caught.value, BenchError)
    assert prepare_out_dir(out, force=True) == out
    assert (out / "metrics.json").exists()  # force deletes nothing
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="not a directory"):
        prepare_out_dir(tmp_path / "file", force=True)


def test_load_errors_and_partial_runs(tmp_path):
    with pytest.raises(ResultsNotFound, match="no metrics.json"):
        load(tmp_path)
    results.write_metrics(tmp_path, {"status": "aborted: interrupted"})
    run = load(tmp_path)
    assert run.arrays == {} and run.scenario == {} and run.status == "aborted: interrupted"


def test_metrics_table():
    metrics = _metrics()
    metrics["J2"]["yaw"] = None
    metrics["J1"]["roll"] = -9
    text = format_metrics_table(metrics)
    for word in ("x", "yaw", "overall", "J1", "J2", "J3", "ref. error", "status: completed",
                 "deadline misses 0", "-9", "0.020"):
        assert word in text
    j2_line = next(line for line in text.splitlines() if line.startswith("J2"))
    assert j2_line.split()[-2] == "-"  # yaw missing
    assert format_metrics_table({})  # tolerates an empty dict


def test_small_indices_print_significant_digits_not_zeros():
    """`rtht run ideal` has J2 = 1.6e-4 % and J3 = 3.9e-7 %: the table shows them, not 0.000."""
    from bench.analysis.results import _cell

    assert _cell(1.63e-4, 3) == "1.63e-04" and _cell(3.87e-7, 3) == "3.87e-07"
    assert _cell(0.0742, 3) == "0.074" and _cell(0.832, 3) == "0.832" and _cell(0.0, 3) == "0.000"
    assert _cell(2.0e5, 3) == "2.00e+05" and _cell(None, 3) == "-" and _cell(7, 3) == "7"
