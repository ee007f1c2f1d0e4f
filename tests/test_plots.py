"""Run figures: written, non-empty PNGs, tolerant of missing series. Kept short."""

from __future__ import annotations

import numpy as np

from bench.app.plots import plot_coordinates, plot_run, summary_title
from bench.config import DT

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
T = 600


def _series() -> dict[str, np.ndarray]:
    t = np.arange(T) * DT
    q = np.stack([0.01 * np.sin(2 * np.pi * (1 + c) * t) for c in range(6)], axis=1)
    lam = 1742.0 + 100.0 * q[:, :4]
    return {"t": t, "q_ns": q, "q_ps": np.roll(q, 5, axis=0), "u_ps": np.roll(q, -90, axis=0),
            "q_ref": 1.01 * q, "qd_ns": np.gradient(q, DT, axis=0), "lam_ns": -lam,
            "lam_ps": lam + 1.0, "elongation": 0.01 * q[:, :4],
            "controller_time_us": np.full(T, 12.0)}


def _is_png(path) -> bool:
    data = path.read_bytes()
    return data.startswith(PNG_SIGNATURE) and len(data) > 5000


def test_plot_run_writes_every_figure(tmp_path):
    metrics = {"status": "completed", "J1": {"overall": 0}, "J2": {"overall": 0.02},
               "J3": {"overall": None}}
    paths = plot_run(tmp_path, _series(), metrics)
    assert sorted(p.name for p in paths) == ["coordinates.png", "forces.png", "hysteresis.png",
                                            "residuals.png", "timing.png"]
    assert all(_is_png(p) for p in paths)
    assert "J3 = -" in summary_title(metrics)


def test_missing_optional_series_are_tolerated(tmp_path):
    series = _series()
    for key in ("q_ref", "u_ps", "elongation", "controller_time_us"):
        del series[key]
    names = sorted(p.name for p in plot_run(tmp_path, series))
    assert names == ["coordinates.png", "forces.png", "hysteresis.png", "residuals.png"]


def test_reference_run_coordinates(tmp_path):
    full = _series()
    series = {key: full[key] for key in ("t", "q_ns", "qd_ns", "lam_ns")}
    path = plot_coordinates(tmp_path, series, ns_label="reference")
    assert path is not None and _is_png(path)
    assert plot_coordinates(tmp_path, {"t": full["t"]}) is None


def test_titles_keep_significant_digits():
    """The ideal run's J2 is 1.6e-4 %: a title must not print it as 0.000."""
    metrics = {"status": "completed", "J1": {"overall": 0}, "J2": {"overall": 1.63e-4},
               "J3": {"overall": 3.9e-7}, "J3_dynamic": {"overall": 19.24}}
    title = summary_title(metrics)
    assert "J2 = 0.000163 %" in title and "J3 = 3.9e-07 %" in title
    assert "J3 dyn = 19.2 %" in title


def test_plot_run_vector_formats(tmp_path):
    from bench.app.plots import FORMATS

    assert FORMATS == ("png", "svg", "pdf")  # bench/app/cli.py --plot-format lists the same
    svg = plot_run(tmp_path, _series(), fmt="svg")
    assert svg and all(p.suffix == ".svg" for p in svg)
    assert svg[0].read_text()[:200].lstrip().startswith(("<?xml", "<svg"))
    pdf = plot_run(tmp_path, _series(), fmt="pdf")
    assert pdf[0].read_bytes().startswith(b"%PDF")
    assert not list(tmp_path.glob("*.png"))


def test_run_with_plot_format_svg_and_a_bad_format(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def rtht(*args):
        return subprocess.run([sys.executable, "-m", "bench", "run", "ideal", "--set",
                               "run.duration=0.2", "--quiet", *args], cwd=root,
                              capture_output=True, text=True, timeout=300)

    out = tmp_path / "svg"
    proc = rtht("--out", str(out), "--plot-format", "svg")
    assert proc.returncode == 0, proc.stderr
    text = (out / "coordinates.svg").read_text()
    assert text.lstrip().startswith(("<?xml", "<svg"))
    assert (out / "energy.svg").is_file()
    assert not list(out.glob("*.png"))
    bad = rtht("--out", str(tmp_path / "bad"), "--plot-format", "gif")
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "--plot-format" in lines[0], bad.stderr
    assert not (tmp_path / "bad").exists()


def test_envelope_keeps_the_min_and_max_of_every_column_bin():
    """Oracle: numpy's reduceat over the same bins of the raw series."""
    from bench.app.plots import COLUMNS, envelope

    rng = np.random.default_rng(3)
    n = 20480
    y = np.cumsum(rng.normal(size=n))
    y[rng.integers(0, n, 40)] += rng.normal(scale=50.0, size=40)  # one-sample spikes
    t = np.arange(n) * DT
    te, ye = envelope(t, y)
    idx = np.rint(te / DT).astype(int)
    assert np.array_equal(ye, y[idx])              # real samples, in time order
    assert np.all(np.diff(idx) > 0) and len(ye) <= 2 * COLUMNS
    edges = np.linspace(0, n, COLUMNS + 1).astype(int)
    bins = np.searchsorted(edges, idx, side="right") - 1
    kept_min = np.full(COLUMNS, np.inf)
    kept_max = np.full(COLUMNS, -np.inf)
    np.minimum.at(kept_min, bins, ye)
    np.maximum.at(kept_max, bins, ye)
    assert np.array_equal(kept_min, np.minimum.reduceat(y, edges[:-1]))
    assert np.array_equal(kept_max, np.maximum.reduceat(y, edges[:-1]))


def test_envelope_keeps_a_short_series_whole():
    from bench.app.plots import COLUMNS, envelope

    t = np.arange(2 * COLUMNS) * DT
    y = np.sin(t)
    te, ye = envelope(t, y)
    assert np.array_equal(te, t) and np.array_equal(ye, y)


def test_long_runs_are_drawn_as_envelopes_with_every_peak():
    from matplotlib.figure import Figure

    from bench.app.plots import COLUMNS, plot_line

    n = 20480
    t = np.arange(n) * DT
    y = np.zeros(n)
    y[12345] = 1.0  # one sample: a constant stride of 4 would keep it only by luck
    ax = Figure().subplots()
    (line,) = plot_line(ax, t, y)
    assert len(line.get_ydata()) <= 2 * COLUMNS and line.get_ydata().max() == 1.0
