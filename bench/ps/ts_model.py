"""Per-DOF transfer-system model (delay + first-order lag) fitted to command / measurement
records, and its file format ``ts_model.json``.

Model of DOF i, from the command u(k) issued at control instant k to the measured
(conditioned) pose y(k) the coordinator sees at instant k (controllers/regulation_adaptive.py,
eq. (A2)):

    w(k) = w(k-1) + (1 - e) (u(k) - w(k-1)),   y(k + D) = w(k),   e = exp(-DT / tau).

It lumps the servo and the conditioning filter into the lag tau after a pure delay of D
steps. :func:`fit_dof` fits it by output error (the simulated model against the record,
least squares over a grid of D and tau).

File (JSON): ``{"dt": DT, "dofs": {"x": {"delay_steps": D, "lag_s": tau,
"rms_residual": r (output error)}, ...}, "source": "..."}``; :func:`load_ts_model` reads it back for
``controller.ts_model_file``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from bench.config import DOF_NAMES, DT
from bench.errors import ConfigError

#: Delays tried by the fit, control steps (assumed; paper Table 4's lags are 84-103).
FIT_MAX_DELAY = 400
#: Lags tried by the fit, s: 0 to 60 ms by 0.25 ms (assumed; the servo and filter of the
#: mujoco plant together lag by about 40 ms, models/README.md).
FIT_LAGS = np.arange(0.0, 0.060 + 1e-12, 0.00025)


@dataclass(frozen=True)
class TSModel:
    """Per-DOF delays D (control steps) and lags tau (s), in the order of DOF_NAMES."""

    delay_steps: tuple[float, ...]
    lag: tuple[float, ...]
    rms_residual: tuple[float, ...] = (0.0,) * 6


def fit_dof(u: np.ndarray, y: np.ndarray, max_delay: int = FIT_MAX_DELAY,
            dt: float = DT) -> tuple[int, float, float]:
    """(D, tau (s), rms output error) of the delay + lag model for one DOF's record.

    Output error: for every tau on a grid (:data:`FIT_LAGS`) the lag's output w = lag(u) is
    simulated, and sum_k (y(k) - w(k - D))^2 over the record is evaluated for every D at
    once from one cross-correlation; the (D, tau) with the smallest error wins.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(u)
    max_delay = min(max_delay, n - 2)
    best = (1, 0.0, math.inf)
    yy = float(y @ y)
    for tau in FIT_LAGS:
        if tau > 0:
            e = math.exp(-dt / tau)
            w = signal.lfilter([1.0 - e], [1.0, -e], u)
        else:
            w = u
        # sum_k y(k) w(k - D) for D = 0 .. n-1, and sum over the overlap of w(k - D)^2
        cross = signal.correlate(y, w, mode="full", method="fft")[n - 1:]
        w2 = np.cumsum(w * w)
        d = np.arange(1, max_delay + 1)
        sse = yy - 2.0 * cross[d] + w2[n - 1 - d]
        i = int(np.argmin(sse))
        if sse[i] < best[2]:
            best = (int(d[i]), float(tau), float(sse[i]))
    d, tau, sse = best
    return d, tau, math.sqrt(max(sse, 0.0) / n)


def fit_ts_model(signals: dict[str, dict[str, np.ndarray]]) -> TSModel:
    """Fit every DOF of an identification record (``bench.analysis.identify.identify()["signals"]``:
    per DOF ``commanded`` and ``filtered`` arrays)."""
    fits = [fit_dof(signals[name]["commanded"], signals[name]["filtered"])
            for name in DOF_NAMES]
    return TSModel(delay_steps=tuple(float(f[0]) for f in fits),
                   lag=tuple(f[1] for f in fits), rms_residual=tuple(f[2] for f in fits))


def save_ts_model(model: TSModel, path: str | Path, source: str = "rtht identify") -> None:
    """Write ``model`` as ts_model.json."""
    dofs = {name: {"delay_steps": d, "lag_s": tau, "rms_residual": r}
            for name, d, tau, r in zip(DOF_NAMES, model.delay_steps, model.lag,
                                       model.rms_residual)}
    Path(path).write_text(json.dumps({"dt": DT, "dofs": dofs, "source": source}, indent=2)
                          + "\n")


def load_ts_model(path: str | Path, key: str = "ts_model_file") -> TSModel:
    """Read a ts_model.json; ConfigError naming ``key`` if it is missing or malformed."""
    p = Path(path).expanduser()
    try:
        data = json.loads(p.read_text())
        dofs = data["dofs"]
        if abs(float(data.get("dt", DT)) - DT) > 1e-15:
            raise ConfigError(key, f"{p} was fitted at dt = {data['dt']} s, not {DT} s")
        delay = tuple(float(dofs[n]["delay_steps"]) for n in DOF_NAMES)
        lag = tuple(float(dofs[n]["lag_s"]) for n in DOF_NAMES)
        resid = tuple(float(dofs[n].get("rms_residual", 0.0)) for n in DOF_NAMES)
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError(key, f"{p} does not exist") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(key, f"{p} is not a ts_model.json ({type(exc).__name__}: "
                               f"{exc})") from None
    if min(delay) < 2 or any(t < 0 or not math.isfinite(t) for t in lag):
        raise ConfigError(key, f"{p}: delays must be >= 2 steps and lags >= 0")
    return TSModel(delay_steps=delay, lag=lag, rms_residual=resid)
