"""Open-loop identification of the transfer-system delay, paper Sec. 5.1.

Each DOF is commanded alone with a band-limited random-phase multi-sine (``IDENT_LINES`` lines up
to ``IDENT_BAND_HZ``, phases from the seed, of amplitude ``IDENT_AMPLITUDE``), the others held at
zero; the
commanded signal u[k] (the command issued at control instant k) and the filtered measured
displacement y[k] (the conditioned pose the coordinator sees at instant k, before the command
of instant k acts) are recorded, and the lag L >= 0 maximizing their cross-correlation
sum_k u[k] y[k + L] (means removed) is the identified delay of that DOF. A plant that
reproduced its command instantly would give L = 1: the measurement at k + 1 is the first to
see the command of k (so does the lab's loop).

:func:`identify` runs the tests; :func:`run_identification` also writes ``DIR/delay.json`` =
``{"lag_steps": {"x": ..., ..., "average": ...}, "tau_ms": {...}}``, a figure like the
paper's Fig. 12, ``DIR/identification.png``, and ``DIR/ts_model.json``, the per-DOF delay +
lag model of bench/ts_model.py fitted to the same records (``controller.ts_model_file``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from bench.config import DOF_NAMES, DT, Scenario

#: Length of one DOF's test, s (assumed).
IDENT_DURATION = 4.0
#: Fade-in / fade-out of the test signal, s (assumed).
IDENT_FADE = 0.25
#: Highest frequency of the multi-sine test signal, Hz (assumed; inside the 20 Hz passband of
#: the conditioning filter, paper Sec. 5.1).
IDENT_BAND_HZ = 4.0
#: Number of sine lines of the test signal, evenly spaced up to IDENT_BAND_HZ (assumed).
IDENT_LINES = 16
#: Standard deviation of the test signal per DOF: 2 mm, 0.2 degree (assumed, "a few mm /
#: tenths of a degree").
IDENT_AMPLITUDE = (2e-3, 2e-3, 2e-3, np.radians(0.2), np.radians(0.2), np.radians(0.2))
#: Largest lag searched, control steps (assumed; well above paper Table 4's 103).
IDENT_MAX_LAG = 400


def command_signal(seed: int, dof: int, steps: int) -> np.ndarray:
    """Random-phase multi-sine command (steps,) of DOF ``dof``: equal amplitudes at
    ``IDENT_LINES`` frequencies spread evenly up to ``IDENT_BAND_HZ``, phases drawn from the
    seed, scaled to the standard deviation ``IDENT_AMPLITUDE[dof]``, faded in and out.

    A flat, fixed amplitude spectrum makes the identified lag depend on the plant, not on the
    draw: only the phases are random.
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x1D, dof)))
    phases = rng.uniform(0.0, 2 * np.pi, IDENT_LINES)
    freqs = IDENT_BAND_HZ * np.arange(1, IDENT_LINES + 1) / IDENT_LINES
    t = np.arange(steps) * DT
    x = np.sin(2 * np.pi * freqs[None, :] * t[:, None] + phases[None, :]).sum(axis=1)
    x *= IDENT_AMPLITUDE[dof] / np.std(x)
    fade = round(IDENT_FADE / DT)
    window = np.ones(steps)
    ramp = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, fade))
    window[:fade] = ramp
    window[-fade:] = ramp[::-1]
    return x * window


def estimate_lag(u: np.ndarray, y: np.ndarray, max_lag: int = IDENT_MAX_LAG) -> int:
    """Lag L in [0, max_lag] maximizing sum_k u[k] y[k + L] (means removed), control steps."""
    u = u - u.mean()
    y = y - y.mean()
    n = len(u)
    corr = signal.correlate(y, u, mode="full", method="fft")
    lags = signal.correlation_lags(len(y), n, mode="full")
    keep = (lags >= 0) & (lags <= max_lag)
    return int(lags[keep][np.argmax(corr[keep])])


def _default_plant(scenario: Scenario):
    from bench.plants.mujoco_plant import MujocoPlant

    return MujocoPlant(scenario)


def identify(scenario: Scenario, seed: int = 0, plant: Any = None) -> dict[str, Any]:
    """Run the six open-loop tests on ``plant`` (the scenario's MuJoCo plant by default).

    Returns ``{"lag_steps": {dof: int, "average": float}, "tau_ms": {...}, "signals": {dof:
    {"t": (T,), "commanded": (T,), "measured": (T,), "filtered": (T,)}}}`` with the true table
    displacement as "measured" and the conditioned one as "filtered" (SI units, radians).
    """
    plant = _default_plant(scenario) if plant is None else plant
    steps = round(IDENT_DURATION / DT)
    t = np.arange(steps) * DT
    lags: dict[str, Any] = {}
    signals: dict[str, dict[str, np.ndarray]] = {}
    u = np.zeros(6)
    for i, name in enumerate(DOF_NAMES):
        command = command_signal(seed, i, steps)
        measured = np.empty(steps)
        filtered = np.empty(steps)
        plant.reset(seed)
        for k in range(steps):
            measured[k] = plant.q_true[i]
            filtered[k] = plant.q[i]
            u[i] = command[k]
            plant.step(u)
        u[i] = 0.0
        lags[name] = estimate_lag(command, filtered)
        signals[name] = {"t": t, "commanded": command, "measured": measured, "filtered": filtered}
    lags["average"] = float(np.mean([lags[n] for n in DOF_NAMES]))
    tau = {key: 1e3 * DT * value for key, value in lags.items()}
    return {"lag_steps": lags, "tau_ms": tau, "signals": signals}


def plot_identification(result: dict[str, Any], path: Path) -> None:
    """Figure like the paper's Fig. 12: commanded, measured and filtered signal per DOF, with
    a zoomed view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(11, 9), constrained_layout=True)
    titles = ("a) longitudinal x", "b) lateral y", "c) vertical z", "d) roll", "e) pitch", "f) yaw")
    for i, (name, ax) in enumerate(zip(DOF_NAMES, axes.T.ravel())):
        sig = result["signals"][name]
        scale, unit = (1e3, "mm") if i < 3 else (np.degrees(1.0), "deg")
        for key, style in (("commanded", "k-"), ("measured", "C0-"), ("filtered", "C3--")):
            ax.plot(sig["t"], scale * sig[key], style, lw=0.9, label=key)
        ax.set_title(f"{titles[i]}: lag {result['lag_steps'][name]} steps "
                     f"({result['tau_ms'][name]:.2f} ms)", fontsize=10)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [{unit}]")
        zoom = ax.inset_axes([0.62, 0.62, 0.36, 0.34])
        t = sig["t"]
        mid = len(t) // 2
        sel = slice(mid, mid + round(0.4 / DT))
        for key, style in (("commanded", "k-"), ("measured", "C0-"), ("filtered", "C3--")):
            zoom.plot(t[sel], scale * sig[key][sel], style, lw=0.9)
        zoom.tick_params(labelsize=7)
        ax.indicate_inset_zoom(zoom, edgecolor="0.5")
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"Open-loop transfer-system identification, average lag "
                 f"{result['lag_steps']['average']:.1f} steps ({result['tau_ms']['average']:.2f} ms)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_identification(scenario: Scenario, out_dir: str | Path) -> dict[str, Any]:
    """Identify the delays of ``scenario``'s plant (seed ``run.seed``); write
    ``out_dir/delay.json``, ``out_dir/ts_model.json`` and ``out_dir/identification.png``;
    return the delay.json content."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = identify(scenario, scenario.run.seed)
    summary = {"lag_steps": result["lag_steps"], "tau_ms": result["tau_ms"]}
    (out / "delay.json").write_text(json.dumps(summary, indent=2) + "\n")
    from bench.ts_model import fit_ts_model, save_ts_model

    save_ts_model(fit_ts_model(result["signals"]), out / "ts_model.json")
    plot_identification(result, out / "identification.png")
    return summary
