"""The figure stage in two processes (bench/app/plots.py draw_figures, a bench.app.workers.ForkedCall).

Oracle: the serial stage (``parallel=False``, every figure drawn in this process) on the
same series; the files must be equal byte for byte, and a failing figure must be reported
the same way from the child as from the parent.
"""

from __future__ import annotations

import multiprocessing
import os

import numpy as np
import pytest

from bench.analysis import results
from bench.app import plots, runner, workers
from bench.config import DT
from bench.scenarios import load

T = 600


def _series() -> dict[str, np.ndarray]:
    """Every series a run's figures use, so that all of RUN_FIGURES are drawn."""
    t = np.arange(T) * DT
    q = np.stack([0.01 * np.sin(2 * np.pi * (1 + c) * t) for c in range(6)], axis=1)
    lam = 1742.0 + 100.0 * q[:, :4]
    power = 50.0 * np.sin(2 * np.pi * t)
    return {"t": t, "q_ns": q, "q_ps": np.roll(q, 5, axis=0), "u_ps": np.roll(q, -90, axis=0),
            "q_ref": 1.01 * q, "lam_ns": -lam, "lam_ps": lam + 1.0,
            "elongation": 0.01 * q[:, :4],
            "controller_time_us": 10.0 + np.abs(np.sin(np.arange(T))) * 50.0,
            "energy_power_ns": power, "energy_power_ps": 0.9 * power,
            "energy_spurious": np.cumsum(0.1 * power) * DT,
            "coordinator_delay_steps": np.full((T, 6), 90.0) + q * 100,
            "coordinator_ts_gain": np.ones((T, 6)),
            "coordinator_stiffness_factor": np.ones(T),
            "tracking_indicator": -1e-4 * np.cumsum(q * q, axis=0) * DT}


METRICS = {"status": "completed", "J1": {"overall": 0}, "J2": {"overall": 0.83},
           "J3": {"overall": 0.07}, "J3_dynamic": {"overall": 19.2}}


def test_parallel_and_serial_stages_write_the_same_files(tmp_path):
    written = {}
    for parallel in (False, True):
        out = tmp_path / str(parallel)
        out.mkdir()
        paths = plots.draw_figures(out, _series(), METRICS, "png", 1.0, parallel=parallel)
        assert [p.name for p in paths] == [f"{name}.png" for name in plots.RUN_FIGURES]
        written[parallel] = {p.name: p.read_bytes() for p in paths}
        assert not multiprocessing.active_children()
    assert written[True] == written[False]  # bytes: the PNGs carry no date or random id


def test_the_child_draws_its_figures_in_another_process(tmp_path, monkeypatch):
    draw = plots.plot_residuals

    def residuals(out_dir, series, name):
        (tmp_path / "pid").write_text(str(os.getpid()))
        return draw(out_dir, series, name)

    monkeypatch.setattr(plots, "plot_residuals", residuals)  # the fork inherits the patch
    assert "residuals" in plots.CHILD_FIGURES
    plots.draw_figures(tmp_path, _series(), parallel=True)
    assert int((tmp_path / "pid").read_text()) != os.getpid()
    assert (tmp_path / "residuals.png").is_file()


def _boom(out_dir, series, name):
    raise OverflowError("math range error")


@pytest.mark.parametrize("figure", ["residuals", "timing"])  # drawn by the child, the parent
def test_a_failing_figure_is_recorded_by_name_from_either_process(tmp_path, monkeypatch,
                                                                  figure):
    assert (figure in plots.CHILD_FIGURES) == (figure == "residuals")
    monkeypatch.setattr(plots, f"plot_{figure}", _boom)
    sc = load("ideal", ["run.duration=0.2"])
    runs = {}
    for parallel in (False, True):
        out = tmp_path / str(parallel)
        runs[parallel] = runner.execute(sc, out, parallel_plots=parallel, parallel_truth=False)
        # one figure's failure loses no other figure
        assert (out / "coordinates.png").is_file() and (out / "energy.png").is_file()
        assert not (out / f"{figure}.png").exists()
    line = f"failed: {figure}.png: OverflowError: math range error"
    for metrics in runs.values():
        assert metrics["stages"]["plots"] == line
        assert metrics["status"] == f"failed after the loop: plots {line}"
    on_disk = results.load(tmp_path / "True")
    assert on_disk.metrics["stages"]["plots"] == line


def test_an_interrupt_ends_the_child(tmp_path, monkeypatch):
    def hang(out_dir, series, name, title=None):
        import time

        time.sleep(120)

    def interrupt(out_dir, series, name, title=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "plot_coordinates", hang)   # the child's first figure
    monkeypatch.setattr(plots, "plot_forces", interrupt)   # the parent's first figure
    with pytest.raises(KeyboardInterrupt):
        plots.draw_figures(tmp_path, _series(), parallel=True)
    assert not multiprocessing.active_children()


def test_one_allowed_core_keeps_the_figures_serial(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    assert not workers.fork_helps(None, paced=False)
    assert workers.fork_helps(True, paced=False)  # asked for: two processes anyway
