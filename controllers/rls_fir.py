"""RLS-FIR decentralized adaptive compensation of the table command, per DOF (kind ``rls_fir``).

Quiroz, Galmez and Fermandois (2024), robust decentralized adaptive compensation (RoDeAC)
for the multi-axial RTHS benchmark; public code FermandoisLab/maRTHS-bmk-RoDeAC:
``Support_files/S3_Controller.m`` (the settings), ``Support_files/Offline_calibration.m``
(the initial parameters) and the "RLS-AC" subsystems of ``Model_vmaRHTS_R2021a.slx`` (the
structure, one independent compensator per actuator). Re-implemented here from that
published form, one compensator per table DOF i (decentralized):

* **Feedforward FIR.** The command is an FIR filter of the target x_t = q_NS,i:

      u_i(k) = theta(k)^T phi_t(k),   phi_t(k) = [x_t(k), x_t(k - s), ..., x_t(k - (n-1) s)]

  (a tapped delay of n taps, newest first, the current sample included).
* **RLS inverse model.** theta is the recursive least-squares fit of the filtered command
  to the filtered measured response, an inverse model of the transfer system:

      x_m = B(q_PS,i),  u_f = B(u_i),   B: digital Butterworth, order 4, 20 Hz
                                       (``butter(4, fc / (fs / 2))``),
      phi_m(k) = [x_m(k), x_m(k - s), ..., x_m(k - (n-1) s)],
      e = u_f - theta^T phi_m,   g = P phi_m / (lambda + phi_m^T P phi_m),
      P <- (P - g phi_m^T P) / lambda,   theta <- theta + g e,

  lambda the forgetting factor (S3_Controller.m: 1).
* **Initial parameters.** Offline_calibration.m fits, on calibration runs of a model of the
  plant driven by a target x_t (no compensation), the batch least squares of x_t on the
  raw measured regressor, Gamma rows phi_m(k): P0 = (Gamma^T Gamma)^-1 and
  theta0 = P0 Gamma^T x_t. Here the model is what the coordinator is told of its
  transfer system, a delay of ``controller.delay_steps`` per DOF (RunInfo.delay_steps),
  and the calibration record is an assumed linear chirp (``calibration_*``). Without
  calibration (``initial = "identity"``) theta0 = [1, 0, ..., 0] (u = x_t) and
  P0 = ``initial_covariance`` I.

Published numbers: n = 4 taps (the four regressor columns of Offline_calibration.m),
lambda = 1, Butterworth order 4 at 20 Hz. The benchmark runs at fs = 1024 Hz; at the
bench's 2048 Hz the taps are ``tap_spacing`` = 2 control steps apart by default, so that
the FIR spans the published 3 samples = 2.93 ms (the filter is designed for 2048 Hz at
the same 20 Hz cutoff). The NS receives the measured force, u_NS = -lam_PS (eq. (18)).

One detail of the implementation, not of the method: the published diagram updates theta
with u_f(k) = B(u(k)) while u(k) needs theta(k) (an algebraic loop through the filter's
direct term); here the update at step k uses the aligned pair of step k - 1
(phi_m(k-1), u_f(k-1)), one step later. The filters run as second-order sections from rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.base import CoordinatorBase, RunInfo

__all__ = ["RLSFIRCoordinator", "RLSFIRParams", "calibrate", "rls_update", "sos_step"]

#: DOFs of the table command.
NQ = 6


@dataclass(frozen=True)
class RLSFIRParams:
    """RLS-FIR settings (S3_Controller.m); times in s.

    ``taps`` n and ``tap_spacing`` s (control steps) of the FIR; ``forgetting`` lambda;
    ``filter_order`` and ``filter_cutoff`` (Hz) of the Butterworth noise filter;
    ``initial`` "calibrated" or "identity" (module docstring); ``initial_covariance`` P0 / I
    without calibration (per m^2 or rad^2); the calibration chirp runs from
    ``calibration_f0`` to ``calibration_f1`` (Hz) over ``calibration_duration`` (s) with
    amplitude ``calibration_amplitude`` (m or rad).
    """

    dt: float = 2.0 ** -11
    taps: int = 4
    tap_spacing: int = 2
    forgetting: float = 1.0
    filter_order: int = 4
    filter_cutoff: float = 20.0
    initial: str = "calibrated"
    initial_covariance: float = 1.0e5
    calibration_f0: float = 0.1
    calibration_f1: float = 10.0
    calibration_duration: float = 10.0
    calibration_amplitude: float = 0.01

    def __post_init__(self) -> None:
        if self.taps < 1 or self.tap_spacing < 1:
            raise ValueError("taps and tap_spacing must be >= 1")
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting:g}")
        if self.initial not in ("calibrated", "identity"):
            raise ValueError(f"initial must be calibrated or identity, got {self.initial!r}")
        if not 0 < self.filter_cutoff < 0.5 / self.dt:
            raise ValueError(f"filter_cutoff must be in (0, {0.5 / self.dt:g}) Hz")


def butterworth_sos(order: int, cutoff_hz: float, dt: float) -> np.ndarray:
    """(sections, 6) second-order sections [b0 b1 b2 1 a1 a2] of the digital Butterworth
    low-pass ``butter(order, fc / (fs / 2))`` (bilinear, prewarped), fs = 1 / dt."""
    from scipy import signal

    return signal.butter(order, cutoff_hz * 2.0 * dt, output="sos")


@njit(cache=True)
def sos_step(sos, z, x) -> float:
    """One sample through the sections (transposed direct form II); ``z`` (sections, 2)."""
    y = x
    for s in range(sos.shape[0]):
        v = sos[s, 0] * y + z[s, 0]
        z[s, 0] = sos[s, 1] * y - sos[s, 4] * v + z[s, 1]
        z[s, 1] = sos[s, 2] * y - sos[s, 5] * v
        y = v
    return y


@njit(cache=True)
def rls_update(theta, P, phi, target, lam, g, Pphi) -> None:
    """theta, P <- one RLS step with regressor ``phi`` (n,) and desired output ``target``
    (the RoDeAC "RLS" function): e = target - theta^T phi, g = P phi / (lam + phi^T P phi),
    P = (P - g phi^T P) / lam, theta = theta + g e. ``g``, ``Pphi`` (n,) scratch."""
    n = theta.shape[0]
    e = target
    for j in range(n):
        e -= theta[j] * phi[j]
    den = lam
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += P[r, c] * phi[c]
        Pphi[r] = acc
        den += phi[r] * acc
    for r in range(n):
        g[r] = Pphi[r] / den
    # P symmetric: phi^T P = (P phi)^T
    for r in range(n):
        for c in range(n):
            P[r, c] = (P[r, c] - g[r] * Pphi[c]) / lam
    for j in range(n):
        theta[j] += g[j] * e


@njit(cache=True)
def rls_fir_step(k, q_ps, q_t, sos, zx, zu, ring_m, ring_t, span, spacing, theta, P,
                 phi_prev, uf_prev, lam, g, Pphi, phi_m, phi_t, u_out) -> None:
    """One control step of every DOF (module docstring). ``zx``, ``zu`` (6, sections, 2)
    filter states of the measured pose and the command; ``ring_m``, ``ring_t`` (span, 6)
    the filtered measured pose and the raw target, row (k mod span) = time k;
    ``theta`` (6, n), ``P`` (6, n, n); ``phi_prev`` (6, n), ``uf_prev`` (6,) the aligned
    pair of step k - 1 (used when k >= 1)."""
    n = theta.shape[1]
    head = k % span
    for i in range(q_ps.shape[0]):
        ring_m[head, i] = sos_step(sos, zx[i], q_ps[i])
        ring_t[head, i] = q_t[i]
        for j in range(n):
            row = (head - j * spacing) % span
            phi_m[j] = ring_m[row, i]
            phi_t[j] = ring_t[row, i]
        if k >= 1:
            rls_update(theta[i], P[i], phi_prev[i], uf_prev[i], lam, g, Pphi)
        u = 0.0
        for j in range(n):
            u += theta[i, j] * phi_t[j]
        u_out[i] = u
        uf_prev[i] = sos_step(sos, zu[i], u)
        for j in range(n):
            phi_prev[i, j] = phi_m[j]


def chirp(f0: float, f1: float, duration: float, dt: float, amplitude: float) -> np.ndarray:
    """amplitude sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))), t = 0, dt, .. < T (linear chirp)."""
    t = np.arange(round(duration / dt)) * dt
    return amplitude * np.sin(2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t ** 2))


def regressor(x: np.ndarray, taps: int, spacing: int) -> np.ndarray:
    """Rows [x(k), x(k - s), ..., x(k - (n-1) s)] for k = (n-1) s .. len(x) - 1."""
    first = (taps - 1) * spacing
    return np.column_stack([x[first - j * spacing: len(x) - j * spacing] for j in range(taps)])


def calibrate(params: RLSFIRParams, delay_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(theta0 (n,), P0 (n, n)) of Offline_calibration.m on a delay of ``delay_steps``:
    x_m(k) = x_t(k - d) for the calibration chirp x_t; Gamma = regressor(x_m),
    P0 = (Gamma^T Gamma)^-1, theta0 = P0 Gamma^T x_t (rows aligned; solved by lstsq)."""
    p = params
    x_t = chirp(p.calibration_f0, p.calibration_f1, p.calibration_duration, p.dt,
                p.calibration_amplitude)
    d = int(delay_steps)
    x_m = np.concatenate([np.zeros(d), x_t[:len(x_t) - d]])
    gamma = regressor(x_m, p.taps, p.tap_spacing)
    y = x_t[(p.taps - 1) * p.tap_spacing:]
    P0 = np.linalg.inv(gamma.T @ gamma)
    # theta0 = P0 Gamma^T y, solved by lstsq (orthogonal factorization) rather than through the
    # explicit inverse: the same estimate, without squaring Gamma's condition number
    return np.linalg.lstsq(gamma, y, rcond=None)[0], 0.5 * (P0 + P0.T)


class RLSFIRCoordinator(CoordinatorBase):
    """RLS-FIR compensation per DOF (module docstring); u_NS = -lam_PS.

    ``theta`` (6, n) the current FIR per DOF, ``P`` (6, n, n) its inverse correlation
    matrix; ``step`` returns internal buffers. ``delay_steps`` (per DOF, control steps) is
    the model the initial parameters are calibrated on; :meth:`bind` takes the run's.
    """

    def __init__(self, params: RLSFIRParams, delay_steps=(0,) * NQ) -> None:
        self.params = params
        p = params
        n = p.taps
        self.sos = butterworth_sos(p.filter_order, p.filter_cutoff, p.dt)
        sections = self.sos.shape[0]
        self.span = (n - 1) * p.tap_spacing + 1
        self.zx = np.zeros((NQ, sections, 2))
        self.zu = np.zeros((NQ, sections, 2))
        self.ring_m = np.zeros((self.span, NQ))
        self.ring_t = np.zeros((self.span, NQ))
        self.theta = np.zeros((NQ, n))
        self.P = np.zeros((NQ, n, n))
        self.phi_prev = np.zeros((NQ, n))
        self.uf_prev = np.zeros(NQ)
        self._g, self._Pphi = np.zeros(n), np.zeros(n)
        self._phi_m, self._phi_t = np.zeros(n), np.zeros(n)
        self.u_ps = np.zeros(NQ)
        self.u_ns = np.zeros(0)
        self._log = np.zeros((0, NQ, n))
        self._set_initial(delay_steps)
        self.reset()

    def _set_initial(self, delay_steps) -> None:
        p, n = self.params, self.params.taps
        self.delay_steps = tuple(int(d) for d in delay_steps)
        self.theta0 = np.zeros((NQ, n))
        self.P0 = np.zeros((NQ, n, n))
        cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for i, d in enumerate(self.delay_steps):
            if p.initial == "calibrated":
                if d not in cache:
                    cache[d] = calibrate(p, d)
                self.theta0[i], self.P0[i] = cache[d]
            else:
                self.theta0[i, 0] = 1.0
                self.P0[i] = p.initial_covariance * np.eye(n)

    def bind(self, info: RunInfo) -> None:
        self.info = info
        if tuple(int(d) for d in info.delay_steps) != self.delay_steps:
            self._set_initial(info.delay_steps)
        self._log = np.zeros((info.steps, NQ, self.params.taps))

    def reset(self) -> None:
        self.zx[:] = 0.0
        self.zu[:] = 0.0
        self.ring_m[:] = 0.0
        self.ring_t[:] = 0.0
        self.theta[:] = self.theta0
        self.P[:] = self.P0
        self.phi_prev[:] = 0.0
        self.uf_prev[:] = 0.0
        self._k = 0
        self.reset_outputs()

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        p = self.params
        rls_fir_step(self._k, q_ps, q_ns, self.sos, self.zx, self.zu, self.ring_m, self.ring_t,
                     self.span, p.tap_spacing, self.theta, self.P, self.phi_prev, self.uf_prev,
                     p.forgetting, self._g, self._Pphi, self._phi_m, self._phi_t, self.u_ps)
        if self._k < self._log.shape[0]:
            self._log[self._k] = self.theta
        self._k += 1
        if self.u_ns.shape != lam_ps.shape:
            self.u_ns = np.zeros_like(lam_ps, dtype=float)
        np.negative(lam_ps, out=self.u_ns)
        return self.u_ps, self.u_ns

    def diagnostics(self, steps: int) -> tuple[dict[str, np.ndarray], dict]:
        """Series ``theta`` (steps, 6, n); a summary with the initial and final FIR per DOF
        and its DC gain (the sum of the taps)."""
        n = min(steps, self._log.shape[0])
        log = self._log[:n]
        names = ("x", "y", "z", "roll", "pitch", "yaw")
        final = log[-1] if n else self.theta0
        summary = {
            "taps": int(self.params.taps), "tap_spacing": int(self.params.tap_spacing),
            "initial": {d: [float(v) for v in self.theta0[i]] for i, d in enumerate(names)},
            "final": {d: [float(v) for v in final[i]] for i, d in enumerate(names)},
            "dc_gain_final": {d: float(final[i].sum()) for i, d in enumerate(names)},
        }
        return {"theta": log.copy()}, summary
