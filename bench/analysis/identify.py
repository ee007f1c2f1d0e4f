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
lag model of bench/ps/ts_model.py fitted to the same records (``controller.ts_model_file``).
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

    # One row per DOF: the whole record on the left, the zoomed window beside it (not as an
    # inset, which would cover the curves); the shaded band marks the window.
    fig, axes = plt.subplots(6, 2, figsize=(12, 15), constrained_layout=True,
                             gridspec_kw={"width_ratios": (3, 1)})
    titles = ("a) longitudinal x", "b) lateral y", "c) vertical z", "d) roll", "e) pitch", "f) yaw")
    styles = (("commanded", "k-"), ("measured", "C0-"), ("filtered", "C3--"))
    for i, name in enumerate(DOF_NAMES):
        ax, zoom = axes[i]
        sig = result["signals"][name]
        scale, unit = (1e3, "mm") if i < 3 else (np.degrees(1.0), "deg")
        t = sig["t"]
        mid = len(t) // 2
        sel = slice(mid, mid + round(0.4 / DT))
        for key, style in styles:
            ax.plot(t, scale * sig[key], style, lw=0.9, label=key)
            zoom.plot(t[sel], scale * sig[key][sel], style, lw=0.9)
        ax.axvspan(t[sel][0], t[sel][-1], color="0.85", zorder=0)
        ax.set_title(f"{titles[i]}: lag {result['lag_steps'][name]} steps "
                     f"({result['tau_ms'][name]:.2f} ms)", fontsize=10, loc="left")
        ax.set_ylabel(f"{name} [{unit}]")
        zoom.set_title("zoom (shaded window)", fontsize=9)
        for a in (ax, zoom):
            a.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    fig.suptitle(f"Open-loop transfer-system identification, average lag "
                 f"{result['lag_steps']['average']:.1f} steps ({result['tau_ms']['average']:.2f} ms)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- frequency response ----------------------------------------------------------------------
#: Band of the frequency-response test, Hz (issue 15: 0.1-30 Hz).
FRF_BAND = (0.1, 30.0)
#: Period of the periodic multi-sine, s: its lines are multiples of 1 / FRF_PERIOD (0.1 Hz).
FRF_PERIOD = 10.0
#: Lead-in before the analysed period (transients die out), s (assumed).
FRF_LEAD_IN = 2.0
#: Number of lines of the multi-sine, log-spaced over FRF_BAND (assumed).
FRF_LINES = 28
#: Amplitude of each line per DOF: 0.2 mm, 0.02 degree (assumed: a 30 Hz line moves the table
#: at 38 mm/s; the whole signal stays within a few mm / tenths of a degree).
FRF_LINE_AMPLITUDE = (2e-4, 2e-4, 2e-4, np.radians(0.02), np.radians(0.02), np.radians(0.02))
#: The amplitude-dependent lag: one DOF, one frequency, several amplitudes (assumed; peaks of
#: 1 to 25 mm at 5.12 Hz, a whole 400 control steps per cycle: the table at up to 0.8 m/s, the
#: legs beyond the hydraulic valves' no-load speed, 0.40 m/s).
LAG_DOF = "z"
LAG_FREQUENCY = 5.12
LAG_AMPLITUDES = (1e-3, 10e-3, 20e-3, 25e-3)
#: Cycles per amplitude, the last LAG_ANALYSED of them analysed (assumed).
LAG_CYCLES = 12
LAG_ANALYSED = 8


def frf_lines(band: tuple[float, float] = FRF_BAND, lines: int = FRF_LINES,
              period: float = FRF_PERIOD) -> np.ndarray:
    """Frequencies (Hz) of the multi-sine: log-spaced over ``band``, rounded to multiples of
    1 / ``period`` (so that a period holds whole cycles of each), duplicates removed."""
    df = 1.0 / period
    f = np.round(np.geomspace(band[0], band[1], lines) / df) * df
    return np.unique(f[f > 0])


def _fourier(x: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    """Complex amplitudes of x (whole periods of every line) at ``freqs`` (Hz)."""
    t = np.arange(len(x)) * DT
    return 2.0 / len(x) * np.exp(-2j * np.pi * freqs[:, None] * t[None, :]) @ x


def frequency_response(scenario: Scenario, seed: int = 0, plant: Any = None,
                       dofs: tuple[str, ...] = DOF_NAMES, period: float = FRF_PERIOD,
                       lines: int = FRF_LINES, scale: float = 1.0) -> dict[str, Any]:
    """Measured frequency response, command -> measured pose, of each DOF alone.

    The DOF is commanded with a periodic random-phase multi-sine (lines :func:`frf_lines`,
    ``scale`` x FRF_LINE_AMPLITUDE each); after FRF_LEAD_IN, one period of the command u and of
    the pose the table controller measures from its legs, ``q_legs`` (before the noise and the
    20 Hz conditioning filter, which would hide the oil column) gives H(f) = Y(f) / U(f). The
    phase includes the transport delay and the one-sample lag of the loop (measurement at k + 1).
    Returns ``{"frequency": (F,), dof: {"gain": (F,), "phase_deg": (F,), "lag_ms": (F,)}}``.
    """
    plant = _default_plant(scenario) if plant is None else plant
    freqs = frf_lines(lines=lines, period=period)
    lead, n = round(FRF_LEAD_IN / DT), round(period / DT)
    t = np.arange(lead + n) * DT
    out: dict[str, Any] = {"frequency": freqs}
    u = np.zeros(6)
    for name in dofs:
        i = DOF_NAMES.index(name)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0xF5, i)))
        phases = rng.uniform(0.0, 2 * np.pi, len(freqs))
        command = scale * FRF_LINE_AMPLITUDE[i] * np.sin(
            2 * np.pi * freqs[None, :] * t[:, None] + phases[None, :]).sum(axis=1)
        command *= np.minimum(t / 0.5, 1.0)
        measured = np.empty(lead + n)
        plant.reset(seed)
        for k in range(lead + n):
            u[i] = command[k]
            plant.step(u)
            measured[k] = plant.q_legs[i]
        u[i] = 0.0
        # measured[k] is the pose after step k, i.e. at k + 1: shift the command to match.
        h = _fourier(measured[lead:], freqs) / _fourier(command[lead:], freqs)
        phase = np.unwrap(np.angle(h)) - 2 * np.pi * freqs * DT
        out[name] = {"gain": np.abs(h), "phase_deg": np.degrees(phase),
                     "lag_ms": -1e3 * phase / (2 * np.pi * freqs)}
    return out


def amplitude_lag(scenario: Scenario, seed: int = 0, plant: Any = None, dof: str = LAG_DOF,
                  frequency: float = LAG_FREQUENCY,
                  amplitudes: tuple[float, ...] = LAG_AMPLITUDES) -> dict[str, Any]:
    """Gain and lag (command -> ``q_legs``, as :func:`frequency_response`) of one sine of each
    amplitude at one frequency: ``{"amplitude": (A,), "gain": (A,), "lag_ms": (A,)}``."""
    plant = _default_plant(scenario) if plant is None else plant
    i = DOF_NAMES.index(dof)
    per = round(1.0 / (frequency * DT))
    if abs(per * DT * frequency - 1.0) > 1e-12:
        raise ValueError(f"{frequency:g} Hz is not a whole number of control steps per cycle")
    steps, keep = LAG_CYCLES * per, LAG_ANALYSED * per
    t = np.arange(steps) * DT
    freq = np.array([frequency])
    gains, lags = [], []
    u = np.zeros(6)
    for amp in amplitudes:
        command = amp * np.sin(2 * np.pi * frequency * t) * np.minimum(t / 0.5, 1.0)
        measured = np.empty(steps)
        plant.reset(seed)
        for k in range(steps):
            u[i] = command[k]
            plant.step(u)
            measured[k] = plant.q_legs[i]
        h = (_fourier(measured[-keep:], freq) / _fourier(command[-keep:], freq))[0]
        phase = np.angle(h) - 2 * np.pi * frequency * DT
        phase = phase - 2 * np.pi if phase > 0 else phase
        gains.append(abs(h))
        lags.append(-1e3 * phase / (2 * np.pi * frequency))
    u[i] = 0.0
    return {"dof": dof, "frequency": frequency, "amplitude": np.array(amplitudes),
            "gain": np.array(gains), "lag_ms": np.array(lags)}


def write_frequency_response(frf: dict[str, Any], lag: dict[str, Any], out: Path) -> None:
    """``out/frequency_response.csv`` (dof, frequency_hz, gain, gain_db, phase_deg, lag_ms),
    ``out/amplitude_lag.csv`` and the Bode plot ``out/bode.png``."""
    rows = ["dof,frequency_hz,gain,gain_db,phase_deg,lag_ms"]
    for name in DOF_NAMES:
        if name not in frf:
            continue
        r = frf[name]
        for j, f in enumerate(frf["frequency"]):
            rows.append(f"{name},{f:.4g},{r['gain'][j]:.6g},{20 * np.log10(r['gain'][j]):.4f},"
                        f"{r['phase_deg'][j]:.4f},{r['lag_ms'][j]:.4f}")
    (out / "frequency_response.csv").write_text("\n".join(rows) + "\n")
    rows = ["dof,frequency_hz,amplitude,gain,lag_ms"]
    for a, g, l in zip(lag["amplitude"], lag["gain"], lag["lag_ms"]):
        rows.append(f"{lag['dof']},{lag['frequency']:g},{a:.6g},{g:.6g},{l:.4f}")
    (out / "amplitude_lag.csv").write_text("\n".join(rows) + "\n")
    plot_bode(frf, lag, out / "bode.png")


def plot_bode(frf: dict[str, Any], lag: dict[str, Any], path: Path) -> None:
    """Bode plot of the measured responses, with the amplitude-dependent lag as a legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_g, ax_p) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, constrained_layout=True)
    f = frf["frequency"]
    for name in DOF_NAMES:
        if name in frf:
            ax_g.semilogx(f, 20 * np.log10(frf[name]["gain"]), ".-", lw=1, label=name)
            ax_p.semilogx(f, frf[name]["phase_deg"], ".-", lw=1, label=name)
    ax_g.set_ylabel("gain [dB]")
    ax_g.grid(True, which="both", alpha=0.3)
    ax_g.legend(ncol=6, fontsize=8)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_p.grid(True, which="both", alpha=0.3)
    text = ", ".join(f"{1e3 * a:g} mm: {l:.1f} ms" for a, l in zip(lag["amplitude"], lag["lag_ms"]))
    ax_p.set_title(f"lag of {lag['dof']} at {lag['frequency']:g} Hz by amplitude: {text}",
                   fontsize=9)
    fig.suptitle("Measured frequency response, command -> pose measured from the legs")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_identification(scenario: Scenario, out_dir: str | Path,
                       frequency: bool = True, log=None) -> dict[str, Any]:
    """Identify the delays of ``scenario``'s plant (seed ``run.seed``); write
    ``out_dir/delay.json``, ``out_dir/ts_model.json`` and ``out_dir/identification.png``,
    and with ``frequency`` the measured frequency response (``frequency_response.csv``,
    ``amplitude_lag.csv``, ``bode.png``); return the delay.json content. ``log(line)`` hears
    of each phase (``log=print`` from Python)."""
    say = log if log is not None else (lambda line: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say("building the plant (and, on a first run, compiling its kernels)")
    plant = _default_plant(scenario)
    say(f"open-loop delay tests: {IDENT_DURATION:g} s of commanded motion in each of the "
        f"{len(DOF_NAMES)} DOF")
    result = identify(scenario, scenario.run.seed, plant)
    summary = {"lag_steps": result["lag_steps"], "tau_ms": result["tau_ms"]}
    (out / "delay.json").write_text(json.dumps(summary, indent=2) + "\n")
    from bench.ps.ts_model import fit_ts_model, save_ts_model

    say("fitting the transfer-system model (ts_model.json) and drawing identification.png")
    save_ts_model(fit_ts_model(result["signals"]), out / "ts_model.json")
    plot_identification(result, out / "identification.png")
    if frequency:
        say(f"frequency response: a multi-sine in each of the {len(DOF_NAMES)} DOF")
        frf = frequency_response(scenario, scenario.run.seed, plant)
        say(f"lag by amplitude: one sine in {LAG_DOF} at {LAG_FREQUENCY:g} Hz, "
            f"{len(LAG_AMPLITUDES)} amplitudes")
        lag = amplitude_lag(scenario, scenario.run.seed, plant)
        say("writing frequency_response.csv, amplitude_lag.csv and bode.png")
        write_frequency_response(frf, lag, out)
    return summary
