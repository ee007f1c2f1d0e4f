"""Headless figures of a run (PNG, or SVG / PDF: :data:`FORMATS`), after the paper's Figs 7-9 and 13-16.

Figures are built on :class:`matplotlib.figure.Figure` objects rendered by the Agg canvas
(no pyplot, no change to matplotlib's global backend), so they work without a display and
leave the caller's matplotlib state alone. Translations are drawn in millimetres and angles
in degrees (the data stay SI / radians). Every function takes the run's series (the keys of
``timeseries.npz``, see :mod:`bench.analysis.results`) and returns the path written, or None when
the series it needs are missing.

Lines against time are drawn through :func:`envelope` (each of :data:`COLUMNS` bins keeps
the samples of its minimum and maximum: every peak stays visible, a 20480-sample record
draws about 3200 points), and the panels sit at fixed margins (:func:`fixed_figure`) rather
than under constrained layout, which measured every tick label again on each draw.

:func:`draw_figures` is the figure stage of a run (``rtht run``): every figure of
:data:`RUN_FIGURES`, one figure's failure never losing the others, optionally drawn by two
processes (a forked child draws :data:`CHILD_FIGURES`; the files are the same, byte for byte).

Optional series: ``q_ref`` (T, 6) reference motion; ``lam_ref`` (T, n_links) reference interface
force; ``elongation`` (T, n_links) m, link elongation for the hysteresis loops (otherwise lam_PS
is drawn against the table's z); ``controller_time_us`` (T,) for the timing histogram;
``tracking_indicator`` (T, 6) for :func:`plot_tracking_indicator`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bench.analysis.metrics import DEADLINE_US
from bench.app.processes import ForkedCall, ForkedCallFailed
from bench.config import CELL_NAMES, DOF_NAMES, DT

#: Most points drawn per line of a parametric (x-y) plot, the hysteresis loops; longer
#: records are thinned by a constant stride.
MAX_POINTS = 6000
#: Time bins of a line against time: more than the pixel columns of the widest figure (11 in
#: at :data:`DPI` is 1210 px). A longer series is drawn as its min/max envelope over these
#: bins (:func:`envelope`), a shorter one whole.
COLUMNS = 1600
DPI = 110
#: File formats of the figures (``--plot-format``); the first is the default.
FORMATS = ("png", "svg", "pdf")

_DOF_TITLES = ("a) longitudinal x", "b) lateral y", "c) vertical z", "d) roll", "e) pitch",
               "f) yaw")
_TRANSLATIONS = 3
_MM = 1e3
_DEG = 180.0 / np.pi


def _figure(width: float, height: float, layout: str | None = "constrained"):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def fixed_figure(width: float, height: float, rows: int, cols: int, sharex: bool = False,
                  left: float = 0.8, right: float = 0.2, top: float = 0.35, bottom: float = 0.5,
                  wspace: float = 0.9, hspace: float = 0.4):
    """A figure of ``rows`` x ``cols`` panels with fixed margins and gaps (inches): the
    layout is set once, where constrained layout measures every tick label on each draw.
    Returns (fig, axes (rows, cols) array, or one Axes)."""
    fig = _figure(width, height, layout=None)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    panel_w = (width - left - right - (cols - 1) * wspace) / cols
    panel_h = (height - top - bottom - (rows - 1) * hspace) / rows
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                        top=1 - top / height, wspace=wspace / panel_w, hspace=hspace / panel_h)
    return fig, (axes[0, 0] if rows == cols == 1 else axes)


def envelope(t: np.ndarray, y: np.ndarray, columns: int = COLUMNS
             ) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``y`` (n,) against ``t`` (n,) that a plot ``columns`` pixels wide can
    show: in each of ``columns`` consecutive bins of samples, the ones where the bin's minimum
    and maximum occur, in time order (every peak stays); the whole series when n <= 2 columns.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = len(y)
    if n <= 2 * columns:
        return t[:n], y
    edges = np.linspace(0, n, columns + 1).astype(np.intp)
    ids = np.repeat(np.arange(columns), np.diff(edges))
    order = np.lexsort((y, ids))  # by bin, then by value: each bin's min first, max last
    keep = np.union1d(order[edges[:-1]], order[edges[1:] - 1])
    return t[keep], y[keep]


def plot_line(ax, t: np.ndarray, y: np.ndarray, **style):
    """``ax.plot`` of y against t through :func:`envelope`."""
    return ax.plot(*envelope(t, y), **style)


def figure_path(out_dir: str | os.PathLike, name: str, fmt: str | None = None) -> Path:
    """``out_dir/name``, its suffix replaced by ``.fmt`` when a format is given."""
    path = Path(out_dir) / name
    return path if fmt is None else path.with_suffix(f".{fmt}")


def save_figure(fig, path: Path, dpi: int = DPI) -> Path:
    """Write ``fig`` in the format its suffix names (png, svg or pdf)."""
    fmt = path.suffix.lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}; known: {', '.join(FORMATS)}")
    fig.savefig(path, dpi=dpi, format=fmt)
    return path


def _save(fig, out_dir: str | os.PathLike, name: str) -> Path:
    return save_figure(fig, Path(out_dir) / name)


def _get(series: Mapping[str, Any], key: str, width: int | None = None) -> np.ndarray | None:
    value = series.get(key)
    if value is None:
        return None
    value = np.asarray(value, dtype=float)
    if width is not None and (value.ndim != 2 or value.shape[1] != width):
        return None
    return value


def _stride(n: int) -> int:
    return max(1, -(-n // MAX_POINTS))


def _time(series: Mapping[str, Any], n: int) -> np.ndarray:
    t = _get(series, "t")
    return t[:n] if t is not None and len(t) >= n else np.arange(n) * DT


def _dof_scale(dof: int) -> tuple[float, str]:
    return (_MM, "mm") if dof < _TRANSLATIONS else (_DEG, "deg")


def plot_coordinates(out_dir: str | os.PathLike, series: Mapping[str, Any],
                     name: str = "coordinates.png", ns_label: str = "$q_{NS}$",
                     title: str | None = None) -> Path | None:
    """Six panels of q_NS, q_PS, u_PS and q_ref per DOF (Figs 7, 13); needs ``q_ns``.

    Also for reference runs, whose series hold only t, q_ns, qd_ns and lam_ns.
    """
    q_ns = _get(series, "q_ns", len(DOF_NAMES))
    if q_ns is None:
        return None
    lines = [("q_ref", "reference", dict(color="0.2", ls=(0, (4, 2)), lw=1.0)),
             ("u_ps", "$u_{PS}$", dict(color="0.6", lw=0.8)),
             ("q_ns", ns_label, dict(color="C0", lw=1.2)),
             ("q_ps", "$q_{PS}$", dict(color="C1", ls="--", lw=1.0))]
    n = len(q_ns)
    t = _time(series, n)
    fig, axes = fixed_figure(11, 8, 3, 2, sharex=True, top=0.6 if title else 0.35)
    axes = axes.T.ravel()
    for dof, ax in enumerate(axes):
        scale, unit = _dof_scale(dof)
        for key, label, style in lines:
            values = _get(series, key, len(DOF_NAMES))
            if values is None:
                continue
            m = min(n, len(values))
            plot_line(ax, t[:m], scale * values[:m, dof], label=label, **style)
        ax.set_title(_DOF_TITLES[dof], loc="left", fontsize=10, y=1.0)
        ax.set_ylabel(f"{DOF_NAMES[dof]} [{unit}]")
        ax.grid(alpha=0.3)
    for ax in (axes[2], axes[5]):
        ax.set_xlabel("t [s]")
    return _finish_grid(fig, axes[0], title, out_dir, name)


def _finish_grid(fig, legend_ax, title: str | None, out_dir: str | os.PathLike,
                 name: str) -> Path:
    """The legend in the first panel, the run's title line on top, the file written."""
    legend_ax.legend(fontsize=8, loc="upper right")
    if title:
        fig.suptitle(title, fontsize=10, y=1 - 0.12 / fig.get_figheight())
    return _save(fig, out_dir, name)


def cell_names(series: Mapping[str, Any]) -> tuple[str, ...]:
    """The load cells' names of a run's series: its ``cell_names`` entry (the runner hands
    the specimen's names with the series it draws), else "1".."n" for the width of
    ``lam_ps`` / ``lam_ns`` (the paper's P1..P4)."""
    names = series.get("cell_names")
    if names is not None:
        return tuple(str(n) for n in np.asarray(names).ravel())
    for key in ("lam_ps", "lam_ns"):
        value = series.get(key)
        if value is not None and np.ndim(value) == 2:
            return tuple(str(i + 1) for i in range(np.shape(value)[1]))
    return CELL_NAMES


def _cell_grid(n: int) -> tuple[int, int]:
    """(rows, columns) of one panel per load cell: 2 x 2 for the paper's four, then 2 or 3
    columns as the cells need."""
    cols = 2 if n <= 4 else 3
    return max(1, math.ceil(n / cols)), cols


def _panel_label(cell: int) -> str:
    return "abcdefghijklmnopqrstuvwxyz"[cell] if cell < 26 else str(cell + 1)


def plot_forces(out_dir: str | os.PathLike, series: Mapping[str, Any],
                name: str = "forces.png", title: str | None = None) -> Path | None:
    """One panel of lam_NS against -lam_PS (and the reference) per load cell (Figs 8, 14)."""
    cells = cell_names(series)
    lam_ns = _get(series, "lam_ns", len(cells))
    lam_ps = _get(series, "lam_ps", len(cells))
    lam_ref = _get(series, "lam_ref", len(cells))
    if lam_ns is None and lam_ps is None:
        return None
    n = len(lam_ns if lam_ns is not None else lam_ps)
    t = _time(series, n)
    rows, cols = _cell_grid(len(cells))
    fig, axes = fixed_figure(5.5 * cols, 3 * rows, rows, cols, sharex=True,
                             top=0.6 if title else 0.35)
    axes = axes.ravel()
    for ax in axes[len(cells):]:
        ax.set_visible(False)
    for cell, ax in enumerate(axes[:len(cells)]):
        if lam_ref is not None:
            m = min(n, len(lam_ref))
            plot_line(ax, t[:m], lam_ref[:m, cell], color="0.2", ls=(0, (4, 2)), lw=1.0,
                      label="reference")
        if lam_ns is not None:
            plot_line(ax, t, lam_ns[:, cell], color="C0", lw=1.2, label=r"$\lambda_{NS}$")
        if lam_ps is not None:
            plot_line(ax, t, -lam_ps[:, cell], color="C1", ls="--", lw=1.0,
                      label=r"$-\lambda_{PS}$")
        ax.set_title(f"{_panel_label(cell)}) load cell {cells[cell]}", loc="left",
                     fontsize=10, y=1.0)
        ax.set_ylabel("force [N]")
        ax.grid(alpha=0.3)
    for ax in axes[len(cells) - cols:len(cells)]:
        ax.set_xlabel("t [s]")
    return _finish_grid(fig, axes[0], title, out_dir, name)


def plot_residuals(out_dir: str | os.PathLike, series: Mapping[str, Any],
                   name: str = "residuals.png") -> Path | None:
    """eps_q = q_PS - q_NS (translational, rotational) and eps_lam = lam_PS + lam_NS
    (Figs 9, 16); needs q_ns and q_ps, or lam_ns and lam_ps."""
    cells = cell_names(series)
    q_ns, q_ps = _get(series, "q_ns", len(DOF_NAMES)), _get(series, "q_ps", len(DOF_NAMES))
    lam_ns, lam_ps = _get(series, "lam_ns", len(cells)), _get(series, "lam_ps", len(cells))
    have_q = q_ns is not None and q_ps is not None
    have_lam = lam_ns is not None and lam_ps is not None
    if not (have_q or have_lam):
        return None
    fig, axes = fixed_figure(10, 8, 3, 1, sharex=True)
    axes = axes[:, 0]
    if have_q:
        n = min(len(q_ns), len(q_ps))
        t = _time(series, n)
        eps = q_ps[:n] - q_ns[:n]
        for dof in range(len(DOF_NAMES)):
            ax = axes[0] if dof < _TRANSLATIONS else axes[1]
            scale, _ = _dof_scale(dof)
            plot_line(ax, t, scale * eps[:, dof], lw=1.0, label=DOF_NAMES[dof])
    if have_lam:
        n = min(len(lam_ns), len(lam_ps))
        t = _time(series, n)
        eps = lam_ps[:n] + lam_ns[:n]
        for cell, cell_name in enumerate(cells):
            plot_line(axes[2], t, eps[:, cell], lw=1.0, label=f"cell {cell_name}")
    labels = (r"a) $\varepsilon_q$ translational [mm]", r"b) $\varepsilon_q$ rotational [deg]",
              r"c) $\varepsilon_\lambda$ [N]")
    for ax, label in zip(axes, labels):
        ax.set_title(label, loc="left", fontsize=10, y=1.0)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8, loc="upper right", ncol=4)
    axes[2].set_xlabel("t [s]")
    return _save(fig, out_dir, name)


def plot_hysteresis(out_dir: str | os.PathLike, series: Mapping[str, Any],
                    name: str = "hysteresis.png") -> Path | None:
    """lam_PS against link elongation (or the table's z) per load cell (Fig. 15)."""
    cells = cell_names(series)
    lam_ps = _get(series, "lam_ps", len(cells))
    if lam_ps is None:
        return None
    elongation = _get(series, "elongation", len(cells))
    if elongation is not None:
        x, xlabel = elongation, "link elongation [mm]"
    else:
        q_ps = _get(series, "q_ps", len(DOF_NAMES))
        if q_ps is None:
            return None
        x, xlabel = np.repeat(q_ps[:, 2:3], len(cells), axis=1), "table z [mm]"
    n = min(len(lam_ps), len(x))
    s = _stride(n)
    rows, cols = _cell_grid(len(cells))
    fig, axes = fixed_figure(4.5 * cols, 3.5 * rows, rows, cols, hspace=0.85)
    axes = axes.ravel()
    for ax in axes[len(cells):]:
        ax.set_visible(False)
    for cell, ax in enumerate(axes[:len(cells)]):
        ax.plot(_MM * x[:n:s, cell], lam_ps[:n:s, cell], color="C3", lw=0.8)
        ax.set_title(f"{_panel_label(cell)}) load cell {cells[cell]}", loc="left",
                     fontsize=10, y=1.0)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(r"$\lambda_{PS}$ [N]")
        ax.grid(alpha=0.3)
    return _save(fig, out_dir, name)


def plot_timing(out_dir: str | os.PathLike, series: Mapping[str, Any],
                name: str = "timing.png") -> Path | None:
    """Histogram of the controller's evaluation time with the 488.3 us deadline."""
    times = _get(series, "controller_time_us")
    if times is None or times.size == 0:
        return None
    times = times[np.isfinite(times)]
    if times.size == 0:
        return None
    fig, ax = fixed_figure(7, 4, 1, 1)
    # Log-spaced bins on a log axis: the bulk (microseconds) and the tail (up to and past the
    # deadline) are both visible, whatever a single outlier does.
    lower = max(float(times.min()), 1e-3) / 1.1
    upper = max(float(times.max()), DEADLINE_US) * 1.1
    # One filled outline, not 119 bar patches: the same pixels at half the figure's cost.
    ax.hist(times, bins=np.geomspace(lower, upper, 120), color="C0", log=True,
            histtype="stepfilled")
    ax.set_xscale("log")
    ax.axvline(DEADLINE_US, color="C3", ls="--", label=f"deadline {DEADLINE_US:.1f} µs")
    ax.set_title(f"controller time: median {np.median(times):.1f} µs, "
                 f"p99 {np.percentile(times, 99):.1f} µs, max {times.max():.1f} µs",
                 loc="left", fontsize=10, y=1.0)
    ax.set_xlabel("controller evaluation time [µs]")
    ax.set_ylabel("steps")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    return _save(fig, out_dir, name)


def draw_adaptation(fig, series: Mapping[str, Any], reference: Mapping[str, Any] | None = None,
                    title: str | None = None) -> bool:
    """Online estimates of an adaptive coordinator (``coordinator_delay_steps`` (T, 6),
    ``coordinator_ts_gain`` (T, 6), ``coordinator_stiffness_factor`` (T,)) into ``fig``;
    ``reference`` optional {"delay_steps": (6,)} drawn dashed. False if there are none."""
    delay = _get(series, "coordinator_delay_steps", 6)
    if delay is None or len(delay) == 0:
        return False
    gain = _get(series, "coordinator_ts_gain", 6)
    stiff = _get(series, "coordinator_stiffness_factor")
    n = len(delay)
    t = _time(series, n)
    sl = slice(None, None, _stride(n))
    axes = fig.subplots(3, 1, sharex=True)
    names = ("x", "y", "z", "roll", "pitch", "yaw")
    for i, name in enumerate(names):
        (line,) = axes[0].plot(t[sl], delay[sl, i], lw=1.0, label=name)
        if reference is not None and "delay_steps" in reference:
            axes[0].axhline(reference["delay_steps"][i], color=line.get_color(), ls="--",
                            lw=0.8)
        if gain is not None:
            axes[1].plot(t[sl], gain[sl, i], lw=1.0, label=name)
    axes[0].set_ylabel("delay D [steps]")
    axes[0].legend(fontsize=7, ncol=6, loc="upper right")
    axes[1].set_ylabel("TS gain a [-]")
    if stiff is not None and stiff.ndim == 1 and len(stiff) == n:
        axes[2].plot(t[sl], stiff[sl], color="k", lw=1.0)
    axes[2].set_ylabel("k seen / k model [-]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(title or "online estimates of the adaptive coordinator", loc="left",
                      fontsize=10)
    return True


def plot_adaptation(out_dir: str | os.PathLike, series: Mapping[str, Any],
                    name: str = "adaptation.png") -> Path | None:
    """The adaptive coordinator's estimates over the run (:func:`draw_adaptation`)."""
    fig = _figure(9, 7)
    if not draw_adaptation(fig, series):
        return None
    return _save(fig, out_dir, name)


def plot_energy(out_dir: str | os.PathLike, series: Mapping[str, Any], limit: float | None = None,
                fmt: str = "png") -> Path | None:
    """``energy.<fmt>`` (png, svg or pdf): the interface powers (top) and the spurious
    energy (bottom) of the energy monitor (bench/loop/energy.py); None without its series."""
    if "energy_spurious" not in series or not len(series["energy_spurious"]):
        return None
    t = series["t"][: len(series["energy_spurious"])]
    fig, (top, bottom) = fixed_figure(8, 5, 2, 1, sharex=True, top=0.15, hspace=0.2)
    top, bottom = top[0], bottom[0]
    plot_line(top, t, series["energy_power_ns"], lw=0.8, label="P_NS (into the NS)")
    plot_line(top, t, series["energy_power_ps"], lw=0.8, label="P_PS (from the PS cords)")
    top.set_ylabel("power [W]")
    top.legend(fontsize=8)
    plot_line(bottom, t, series["energy_spurious"], color="tab:red", lw=1.0)
    if limit is not None:
        bottom.axhline(limit, color="k", ls="--", lw=0.8, label="max_spurious_energy")
        bottom.legend(fontsize=8)
    bottom.set_ylabel("spurious energy [J]")
    bottom.set_xlabel("t [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    return save_figure(fig, figure_path(out_dir, "energy.png", fmt))


def plot_tracking_indicator(out_dir: str | os.PathLike, series: Mapping[str, Any],
                            name: str = "tracking_indicator.png") -> Path | None:
    """Six panels of the tracking indicator of Mercan and Ricles (2007) over time per DOF
    (``tracking_indicator`` (T, 6), m^2 and rad^2, drawn in mm^2 and deg^2;
    :func:`bench.analysis.metrics.tracking_indicator_series`), its final value in each
    panel's title; below zero (shaded) the PS lags the NS: the test loses damping."""
    from matplotlib.ticker import FormatStrFormatter

    ti = _get(series, "tracking_indicator", len(DOF_NAMES))
    if ti is None or len(ti) == 0:
        return None
    n = len(ti)
    t = _time(series, n)
    fig, axes = fixed_figure(11, 8, 3, 2, sharex=True, top=0.6, left=1.0, wspace=1.1)
    axes = axes.T.ravel()
    for dof, ax in enumerate(axes):
        scale, unit = _dof_scale(dof)
        values = scale ** 2 * ti[:, dof]
        plot_line(ax, t, values, color="C0", lw=1.2)
        ax.axhline(0.0, color="0.3", lw=0.8)
        low = min(0.0, float(np.min(values)))
        if low < 0.0:
            ax.axhspan(low, 0.0, color="C3", alpha=0.08, lw=0)
        ax.set_title(f"{_DOF_TITLES[dof]}: TI(end) = {values[-1]:.3g} {unit}$^2$", loc="left",
                     fontsize=10, y=1.0)
        ax.set_ylabel(f"TI {DOF_NAMES[dof]} [{unit}$^2$]")
        ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))  # no offset text on the title
        ax.grid(alpha=0.3)
    for ax in (axes[2], axes[5]):
        ax.set_xlabel("t [s]")
    fig.suptitle("tracking indicator (Mercan and Ricles 2007) of q_PS against q_NS: "
                 "< 0 the PS lags (damping lost), > 0 it leads", fontsize=10,
                 y=1 - 0.12 / fig.get_figheight())
    return _save(fig, out_dir, name)


def plot_run(out_dir: str | os.PathLike, series: Mapping[str, Any],
             metrics: Mapping[str, Any] | None = None, fmt: str = "png") -> list[Path]:
    """Every figure the series allow, written into ``out_dir``; the paths written.

    ``metrics`` (the docs/design.md §3 dict, optional) titles the coordinate and force figures
    with the run's status and overall J1, J2 and J3. ``fmt``: one of :data:`FORMATS`
    (coordinates.png, or coordinates.svg, ...). The energy figure is :func:`plot_energy`.
    """
    _check_format(fmt)
    title = summary_title(metrics) if metrics else None
    written = [plot_figure(name, out_dir, series, title=title, fmt=fmt)
               for name in RUN_FIGURES if name != "energy"]
    return [path for path in written if path is not None]


#: The figures of a run in the order a serial figure stage draws them: the name of each
#: file (``<name>.<fmt>``) and of its function ``plot_<name>``.
RUN_FIGURES = ("coordinates", "forces", "residuals", "hysteresis", "timing", "adaptation",
               "energy", "tracking_indicator")
#: The figures the forked child of a parallel figure stage draws (:func:`draw_figures`):
#: about half of the stage's CPU time, measured on the default run (coordinates 0.28 s,
#: residuals 0.19 s, energy 0.11 s; in the parent forces 0.20 s, hysteresis 0.18 s, timing
#: 0.15 s; each process's first figure also pays about 0.1 s of first text and font use).
CHILD_FIGURES = ("coordinates", "residuals", "energy")


def plot_figure(name: str, out_dir: str | os.PathLike, series: Mapping[str, Any],
                title: str | None = None, fmt: str = "png",
                energy_limit: float | None = None) -> Path | None:
    """The figure ``name`` of :data:`RUN_FIGURES` as ``out_dir/<name>.<fmt>`` (``title`` on
    the coordinate and force figures, ``energy_limit`` on the energy one); None when the
    series it needs are missing."""
    file = f"{name}.{fmt}"
    if name == "coordinates":
        return plot_coordinates(out_dir, series, file, title=title)
    if name == "forces":
        return plot_forces(out_dir, series, file, title=title)
    if name == "energy":
        return plot_energy(out_dir, series, energy_limit, fmt)
    draw = {"residuals": plot_residuals, "hysteresis": plot_hysteresis,
            "timing": plot_timing, "adaptation": plot_adaptation,
            "tracking_indicator": plot_tracking_indicator}.get(name)
    if draw is None:
        raise ValueError(f"figure {name!r}; known: {', '.join(RUN_FIGURES)}")
    return draw(out_dir, series, file)


class FigureFailed(RuntimeError):
    """A figure of :func:`draw_figures` failed: ``figure`` (its file name) and ``line`` (its
    exception in one line); the message is ``"<figure>: <line>"``."""

    def __init__(self, figure: str, line: str) -> None:
        super().__init__(f"{figure}: {line}")
        self.figure = figure
        self.line = line


def draw_figures(out_dir: str | os.PathLike, series: Mapping[str, Any],
                 metrics: Mapping[str, Any] | None = None, fmt: str = "png",
                 energy_limit: float | None = None, parallel: bool = False) -> list[Path]:
    """The figure stage of a run: :func:`plot_run` and :func:`plot_energy` (every figure of
    :data:`RUN_FIGURES`); the paths written, in that order.

    Each figure is drawn even when another one fails; the first failure in that order is
    then raised as :class:`FigureFailed` naming its file. ``parallel``: a child forked from
    this process (``fork`` start method; the caller checks that it exists) draws
    :data:`CHILD_FIGURES` while this process draws the others, and is waited for; the files,
    the paths and the failure raised are those of the serial stage. A KeyboardInterrupt here
    (a signal) ends the child before it is raised.
    """
    _check_format(fmt)
    title = summary_title(metrics) if metrics else None
    args = (out_dir, series, title, fmt, energy_limit)
    job = None
    if parallel:
        _import_matplotlib()  # once, before the fork: the child inherits the loaded modules
        theirs = [name for name in RUN_FIGURES if name in CHILD_FIGURES]
        job = ForkedCall.start(_draw_each, (theirs, *args), "figures")
    try:
        mine = [name for name in RUN_FIGURES if job is None or name not in CHILD_FIGURES]
        written, failed = _draw_each(mine, *args)
        if job is not None:
            try:
                their_written, their_failures = job.result()
            except ForkedCallFailed as exc:  # the child died: its first figure names it
                their_written, their_failures = {}, {theirs[0]: exc.line}
            written.update(their_written)
            failed.update(their_failures)
    finally:
        if job is not None:
            job.stop()
    for name in RUN_FIGURES:
        if name in failed:
            raise FigureFailed(f"{name}.{fmt}", failed[name])
    return [written[name] for name in RUN_FIGURES if written.get(name) is not None]


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}; known: {', '.join(FORMATS)}")


def _import_matplotlib() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:300]


def _draw_each(names, out_dir, series, title, fmt, energy_limit
               ) -> tuple[dict[str, Path | None], dict[str, str]]:
    """:func:`plot_figure` of each name: ({name: path or None}, {name: failure in one line})."""
    written: dict[str, Path | None] = {}
    failed: dict[str, str] = {}
    for name in names:
        try:
            written[name] = plot_figure(name, out_dir, series, title, fmt, energy_limit)
        except Exception as exc:  # noqa: BLE001 - recorded; the other figures are still drawn
            failed[name] = _one_line(exc)
    return written, failed


def summary_title(metrics: Mapping[str, Any]) -> str:
    """One line: status, overall J1 [steps], J2 [%], J3 [%] and J3 dynamic [%]."""
    def overall(key: str, fmt: str) -> str:
        value = (metrics.get(key) or {}).get("overall")
        return "-" if value is None else format(value, fmt)

    parts = [str(metrics["status"])] if metrics.get("status") else []
    # Three significant digits: J2 of the ideal plant is 1.6e-4 %, not 0.000 %.
    parts += [f"J1 = {overall('J1', 'd')}", f"J2 = {overall('J2', '.3g')} %",
              f"J3 = {overall('J3', '.3g')} %", f"J3 dyn = {overall('J3_dynamic', '.3g')} %"]
    return ", ".join(parts)


def plot_trials(groups: list[tuple[str, list[float], float | None]], path: str | os.PathLike,
                title: str, ylabel: str, log_span: float = 20.0) -> Path:
    """Uncertainty trials (bench/app/sweeps/summary.py): per coordinator, a box plot of one
    index over the drawn plants (``groups`` (label, values, nominal value or None), the box
    the quartiles, the whiskers 1.5 interquartile ranges) with every value drawn on it as a
    dot, and the nominal plant's value as a red diamond; a log axis when the values span more
    than ``log_span``."""
    fig = _figure(max(6.0, 0.9 * len(groups) + 1.5), 4.2)
    ax = fig.subplots()
    fig.suptitle(title, fontsize=9)
    positions = np.arange(1, len(groups) + 1)
    filled = [(x, values) for x, (_, values, _) in zip(positions, groups) if values]
    if filled:
        ax.boxplot([v for _, v in filled], positions=[x for x, _ in filled], widths=0.5,
                   showfliers=False, medianprops={"color": "tab:blue"})
    every = []
    for x, (_, values, nominal) in zip(positions, groups):
        if values:
            # Spread evenly about the box's centre line (deterministic: no random jitter).
            offsets = np.linspace(-0.15, 0.15, len(values)) if len(values) > 1 else [0.0]
            ax.plot(x + np.asarray(offsets), values, "o", color="0.3", ms=3.5, alpha=0.8)
            every += list(values)
        if nominal is not None:
            ax.plot(x, nominal, "D", color="tab:red", ms=7, mfc="none", mew=1.8)
            every.append(nominal)
    positive = [v for v in every if v > 0]
    if positive and max(positive) > log_span * min(positive) and len(positive) == len(every):
        ax.set_yscale("log")
    ax.set_xticks(positions, [label for label, _, _ in groups], fontsize=7, rotation=30,
                  ha="right")
    ax.set_xlim(0.4, len(groups) + 0.6)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.set_xlabel("coordinator (completed / drawn plants)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    ax.plot([], [], "o", color="0.3", ms=3.5, label="a drawn plant")
    ax.plot([], [], "D", color="tab:red", mfc="none", mew=1.8, label="nominal plant")
    ax.legend(fontsize=7, loc="best")
    return save_figure(fig, Path(path))
