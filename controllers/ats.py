"""Adaptive time series (ATS) compensation of the table command, per DOF (kind ``ats``).

Chae, Kazemibidokhti and Ricles (2013), "Adaptive time series compensator for delay
compensation of servo-hydraulic actuator systems for real-time hybrid simulation",
Earthquake Engng Struct. Dyn. 42(11), 1697-1715. The form and numbers below are those
shipped with OpenFresco (aschellenberg74/OpenFresco): the parameters in
``SRC/experimentalControl/Simulink/RTActualTestModels/SimulinkRT-MTS_469D/ATS_setup.m``
(the same numbers in four more of that folder's set-ups; the two SCRAMNetGT-MTS_469D ones
widen P_range to a0 in [0.7, 1.3], a1 in [0, 0.08] s and leave MRC undivided, and start a1
at 25 or 30 ms) and the block diagram of the "ATS compensator" subsystem of
``RT_TestMV_ATS.slx`` beside it, which is that of
``EXAMPLES/OneBayFrame/ControlSystem/HybridControllerD2D2.slx`` plus a 10-sample moving
average on its output; the moving average, a lab's addition, is left out here.
Re-implemented from that published form.

Per DOF i, with the target x_t = q_NS,i (the NS pose) and its rate and acceleration from
the NS integrator (the subsystem's manual switches are set to the NS-supplied target
velocity and acceleration; ``target_derivatives = "difference"`` takes backward
differences of x_t instead, the switches' other position), the table command is

    u_i(k) = a0 x_t(k) + a1 x_t'(k) + a2 x_t''(k).

The coefficients are the least-squares fit of the *command* to the *measured* response,
over a moving window:

    x_m = B(q_PS,i),  u_f = B(u_i),   B: 6th-order Butterworth, 20 Hz, analog, discretized
                                      with a zero-order hold (MATLAB ``c2d`` default),
    x_m' (k) = (x_m(k) - x_m(k-1)) / dt,  x_m'' likewise from x_m'  (Simulink Discrete
                                      Derivative blocks),
    rows j = k - Nl + m SN, m = 0 .. Nl/SN - 1 (tapped delays of Nl samples, oldest first,
                                      the current sample excluded, every SN-th kept),
    [a0 a1 a2] = argmin sum_j (u_f(j) - a0 x_m(j) - a1 x_m'(j) - a2 x_m''(j))^2,

solved from its 3 x 3 normal equations every control step. Adaptation starts the first
time |x_m(k)| exceeds a threshold and then stays on; a non-finite solution falls back to
the initial coefficients (as published); each coefficient then moves by at most its
maximum rate of change (MRC) per step and is clipped to its range (P_range).

Published numbers (ATS_setup.m at 1/2048 s, the bench's own control period, so no time
scale is converted): window tl = 1.0 s (Nl = 2048 steps), SN = 16 (128 rows), P_range
a0 in [0.9, 1.1], a1 in [0, 0.060] s, a2 in [0, 0.0032] s^2, MRC = [2, 0.05, 0.001] / 10
per step, initial a0 = 1, a1 = the expected delay ("a1 is about the same as the expected
time delay when a0 is close to 1"; shipped 0.020 s), a2 = a1^2 / 2, threshold 0.01 in =
2.54e-4 m for displacements and 0.002 deg = 3.49e-5 rad for rotations (the 5-DOF set-up
``SCRAMNetGT-xPCTarget-MTS_469D/ATS_setup.m``). The NS receives the measured force,
u_NS = -lam_PS (eq. (18)), as in the other baselines.

Two details of the implementation, not of the method: the Butterworth filter runs in
state-space form (the same transfer function as the shipped numerator/denominator, better
conditioned), from rest; a singular normal matrix counts as a non-finite solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.base import CoordinatorBase, RunInfo

__all__ = ["ATSCoordinator", "ATSParams", "ats_fit", "butterworth_zoh", "normal_solve3"]

#: DOFs of the table command.
NQ = 6
#: The three coefficients a0, a1, a2.
NA = 3


@dataclass(frozen=True)
class ATSParams:
    """ATS settings (ATS_setup.m); times in s, per-DOF tuples in the order x, y, z, roll,
    pitch, yaw.

    ``window`` Nl and ``skip`` SN in control steps; ``a_range`` ((lo, hi) of a0, a1 [s], a2
    [s^2]); ``rate_limit`` MRC per control step of a0, a1, a2; ``threshold`` (6,) |x_m| that
    starts adaptation (m, rad); ``initial_a1`` (6,) s, a0 = 1 and a2 = a1^2 / 2;
    ``filter_order`` and ``filter_cutoff`` (Hz) of the Butterworth filter;
    ``target_derivatives`` "ns" (the NS rate and acceleration) or "difference".
    """

    dt: float = 2.0 ** -11
    window: int = 2048
    skip: int = 16
    a_range: tuple[tuple[float, float], ...] = ((0.9, 1.1), (0.0, 0.060), (0.0, 0.0032))
    rate_limit: tuple[float, float, float] = (0.2, 0.005, 0.0001)
    threshold: tuple[float, ...] = (2.54e-4,) * 3 + (3.49e-5,) * 3
    initial_a1: tuple[float, ...] = (0.020,) * NQ
    filter_order: int = 6
    filter_cutoff: float = 20.0
    target_derivatives: str = "ns"

    def __post_init__(self) -> None:
        if self.window < NA * self.skip:
            raise ValueError(f"window ({self.window} steps) must hold at least {NA} rows of "
                             f"skip {self.skip}")
        if self.target_derivatives not in ("ns", "difference"):
            raise ValueError(f"target_derivatives must be ns or difference, got "
                             f"{self.target_derivatives!r}")
        if not 0 < self.filter_cutoff < 0.5 / self.dt:
            raise ValueError(f"filter_cutoff must be in (0, {0.5 / self.dt:g}) Hz")

    def initial_coefficients(self) -> np.ndarray:
        """(6, 3): a0 = 1, a1 = initial_a1, a2 = a1^2 / 2 per DOF (ATS_setup.m)."""
        a1 = np.asarray(self.initial_a1, dtype=float)
        return np.column_stack([np.ones(NQ), a1, 0.5 * a1 ** 2])


def butterworth_zoh(order: int, cutoff_hz: float, dt: float) -> tuple[np.ndarray, ...]:
    """(Ad (n, n), Bd (n,), C (n,)): the analog Butterworth low-pass of ``order`` and cutoff
    ``cutoff_hz`` (Hz), discretized with a zero-order hold over ``dt`` (s), as MATLAB's
    ``c2d(tf(butter(n, 2 pi fc, 's')), dt)``; D = 0 (strictly proper).

    The state-space form comes from the prototype normalized to 1 rad/s (coefficients of
    order one), time-scaled by w_c, then exp([[A dt, B dt], [0, 0]]).
    """
    from scipy import linalg, signal

    b, a = signal.butter(order, 1.0, analog=True)
    A, B, C, _ = signal.tf2ss(b, a)
    wc = 2.0 * np.pi * cutoff_hz
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = wc * A * dt
    aug[:n, n] = wc * B[:, 0] * dt
    e = linalg.expm(aug)
    return e[:n, :n].copy(), e[:n, n].copy(), C[0].astype(float).copy()


@njit(cache=True)
def normal_solve3(A, b, out) -> bool:
    """Solve the 3 x 3 system A x = b into ``out`` (Gaussian elimination, partial pivoting);
    False if A is singular to working precision or the result is not finite."""
    m = np.empty((3, 4))
    for r in range(3):
        for c in range(3):
            m[r, c] = A[r, c]
        m[r, 3] = b[r]
    scale = 0.0
    for r in range(3):
        for c in range(3):
            scale = max(scale, abs(m[r, c]))
    if not scale > 0.0:
        return False
    for c in range(3):
        p = c
        for r in range(c + 1, 3):
            if abs(m[r, c]) > abs(m[p, c]):
                p = r
        if abs(m[p, c]) <= 1e-14 * scale:
            return False
        if p != c:
            for j in range(4):
                m[c, j], m[p, j] = m[p, j], m[c, j]
        for r in range(c + 1, 3):
            f = m[r, c] / m[c, c]
            for j in range(c, 4):
                m[r, j] -= f * m[c, j]
    for r in range(2, -1, -1):
        s = m[r, 3]
        for j in range(r + 1, 3):
            s -= m[r, j] * out[j]
        out[r] = s / m[r, r]
    for r in range(3):
        if not np.isfinite(out[r]):
            return False
    return True


@njit(cache=True)
def ats_fit(hist_x, hist_v, hist_a, hist_u, head, window, skip, dof, normal, rhs, out) -> bool:
    """Least-squares a0..a2 of DOF ``dof`` over the window (see the module docstring).

    ``hist_*`` (window, 6) rings: row (k mod window) holds time k; at step k (before time k
    is written) the rows of times k - window + m skip are used. ``head`` = k mod window.
    ``normal`` (3, 3), ``rhs`` (3,) scratch; the solution goes to ``out`` (3,); False if the
    normal equations are singular or the solution is not finite.
    """
    for r in range(3):
        rhs[r] = 0.0
        for c in range(3):
            normal[r, c] = 0.0
    for m in range(window // skip):
        row = (head + m * skip) % window
        x0 = hist_x[row, dof]
        x1 = hist_v[row, dof]
        x2 = hist_a[row, dof]
        u = hist_u[row, dof]
        normal[0, 0] += x0 * x0
        normal[0, 1] += x0 * x1
        normal[0, 2] += x0 * x2
        normal[1, 1] += x1 * x1
        normal[1, 2] += x1 * x2
        normal[2, 2] += x2 * x2
        rhs[0] += x0 * u
        rhs[1] += x1 * u
        rhs[2] += x2 * u
    normal[1, 0] = normal[0, 1]
    normal[2, 0] = normal[0, 2]
    normal[2, 1] = normal[1, 2]
    return normal_solve3(normal, rhs, out)


@njit(cache=True)
def filter_step(Ad, Bd, C, state, u, tmp) -> float:
    """One sample through the ZOH filter: returns y(k) = C s(k), then s <- Ad s + Bd u(k)."""
    n = Ad.shape[0]
    y = 0.0
    for r in range(n):
        y += C[r] * state[r]
    for r in range(n):
        acc = Bd[r] * u
        for c in range(n):
            acc += Ad[r, c] * state[c]
        tmp[r] = acc
    for r in range(n):
        state[r] = tmp[r]
    return y


@njit(cache=True)
def ats_measure(k, inv_dt, q_ps, Ad, Bd, C, fx, xm_prev, vm_prev, hist_x, hist_v, hist_a,
                hist_u, window, skip, coef, coef0, a_lo, a_hi, mrc, threshold, triggered,
                normal, rhs, sol, tmp) -> None:
    """The measurement half of step k, every DOF: filter q_PS and take its differences, start
    adaptation past the threshold, update a0..a2 (fit, fallback, rate limit, range) from the
    window of times k - window .. k - skip, then write time k of the measured channel.

    ``fx`` (6, n) filter states; ``xm_prev``, ``vm_prev`` (6,) previous filtered pose and
    rate (backward differences from rest); ``coef`` (6, 3) updated in place, ``coef0`` the
    initial coefficients; ``triggered`` (6,) 0/1; ``tmp`` (n,) scratch; ``inv_dt`` 1/dt.
    """
    head = k % window
    for i in range(q_ps.shape[0]):
        xm = filter_step(Ad, Bd, C, fx[i], q_ps[i], tmp)
        vm = (xm - xm_prev[i]) * inv_dt
        am = (vm - vm_prev[i]) * inv_dt
        if abs(xm) > threshold[i]:
            triggered[i] = 1
        if triggered[i]:
            if not ats_fit(hist_x, hist_v, hist_a, hist_u, head, window, skip, i, normal, rhs,
                           sol):
                for j in range(3):
                    sol[j] = coef0[i, j]
            for j in range(3):
                d = sol[j] - coef[i, j]
                if abs(d) > mrc[j]:
                    sol[j] = coef[i, j] + (mrc[j] if d > 0.0 else -mrc[j])
                coef[i, j] = min(max(sol[j], a_lo[j]), a_hi[j])
        hist_x[head, i] = xm
        hist_v[head, i] = vm
        hist_a[head, i] = am
        xm_prev[i] = xm
        vm_prev[i] = vm


@njit(cache=True)
def ats_command(coef, q_t, v_t, acc_t, u_out) -> None:
    """u_out[i] = a0 x_t + a1 x_t' + a2 x_t'' per DOF."""
    for i in range(q_t.shape[0]):
        u_out[i] = coef[i, 0] * q_t[i] + coef[i, 1] * v_t[i] + coef[i, 2] * acc_t[i]


@njit(cache=True)
def ats_record(k, u, Ad, Bd, C, fu, hist_u, window, tmp) -> None:
    """The command half of step k: time k of the filtered command (inputs up to k - 1) into
    its ring, then the command u(k) into the filter state ``fu`` (6, n)."""
    head = k % window
    for i in range(u.shape[0]):
        hist_u[head, i] = filter_step(Ad, Bd, C, fu[i], u[i], tmp)


class ATSCoordinator(CoordinatorBase):
    """Adaptive time series compensation per DOF (module docstring); u_NS = -lam_PS.

    ``coef`` (6, 3) the current a0, a1, a2 per DOF; ``step`` returns internal buffers.
    ``delay_steps`` (control steps, per DOF) sets the initial a1 = delay dt when
    ``initial_a1`` is None (ATS_setup.m: a1 about the expected delay); :meth:`bind` takes
    the run's configured delays.
    """

    def __init__(self, params: ATSParams, delay_steps=None) -> None:
        self.params = params
        self._delay_rule = delay_steps is not None
        if self._delay_rule:
            self._set_initial(delay_steps)
        else:
            self.coef0 = params.initial_coefficients()
        p = params
        self.Ad, self.Bd, self.C = butterworth_zoh(p.filter_order, p.filter_cutoff, p.dt)
        n = self.Ad.shape[0]
        self.fx = np.zeros((NQ, n))
        self.fu = np.zeros((NQ, n))
        self.xm_prev = np.zeros(NQ)
        self.vm_prev = np.zeros(NQ)
        self.hist = np.zeros((4, p.window, NQ))       # x_m, x_m', x_m'', u_f
        self.coef = self.coef0.copy()
        self.a_lo = np.array([r[0] for r in p.a_range], dtype=float)
        self.a_hi = np.array([r[1] for r in p.a_range], dtype=float)
        self.mrc = np.asarray(p.rate_limit, dtype=float)
        self.threshold = np.asarray(p.threshold, dtype=float)
        self.triggered = np.zeros(NQ, dtype=np.int64)
        self._normal, self._rhs, self._sol = np.zeros((3, 3)), np.zeros(3), np.zeros(3)
        self._tmp = np.zeros(n)
        self._vt, self._at = np.zeros(NQ), np.zeros(NQ)
        self._qt_prev, self._vt_prev = np.zeros(NQ), np.zeros(NQ)
        self.u_ps = np.zeros(NQ)
        self.u_ns = np.zeros(0)
        self._log = np.zeros((0, NQ, NA))
        self.info = None
        self.reset()

    def _set_initial(self, delay_steps) -> None:
        a1 = np.asarray(delay_steps, dtype=float) * self.params.dt
        self.coef0 = np.column_stack([np.ones(NQ), a1, 0.5 * a1 ** 2])

    def bind(self, info: RunInfo) -> None:
        self.info = info
        if self._delay_rule:
            self._set_initial(info.delay_steps)
        self._log = np.zeros((info.steps, NQ, NA))

    def reset(self) -> None:
        self.fx[:] = 0.0
        self.fu[:] = 0.0
        self.xm_prev[:] = 0.0
        self.vm_prev[:] = 0.0
        self.hist[:] = 0.0
        self.coef[:] = self.coef0
        self.triggered[:] = 0
        self._qt_prev[:] = 0.0
        self._vt_prev[:] = 0.0
        self._k = 0
        self.reset_outputs()

    def _target_derivatives(self, q_ns, qd_ns):
        if self.params.target_derivatives == "ns":
            self._vt[:] = qd_ns
            clock = None if self.info is None else self.info.clock
            if clock is None:
                self._at[:] = 0.0
            else:
                self._at[:] = clock.qdd_ns
        else:  # backward differences of the target (Discrete Derivative blocks, from rest)
            inv = 1.0 / self.params.dt
            np.subtract(q_ns, self._qt_prev, out=self._vt)
            self._vt *= inv
            np.subtract(self._vt, self._vt_prev, out=self._at)
            self._at *= inv
            self._qt_prev[:] = q_ns
            self._vt_prev[:] = self._vt
        return self._vt, self._at

    def _measure(self, q_ps) -> None:
        p, h = self.params, self.hist
        ats_measure(self._k, 1.0 / p.dt, q_ps, self.Ad, self.Bd, self.C, self.fx, self.xm_prev,
                    self.vm_prev, h[0], h[1], h[2], h[3], p.window, p.skip, self.coef,
                    self.coef0, self.a_lo, self.a_hi, self.mrc, self.threshold, self.triggered,
                    self._normal, self._rhs, self._sol, self._tmp)

    def _record(self, u) -> None:
        ats_record(self._k, u, self.Ad, self.Bd, self.C, self.fu, self.hist[3],
                   self.params.window, self._tmp)
        if self._k < self._log.shape[0]:
            self._log[self._k] = self.coef
        self._k += 1

    def observe(self, q_ps: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of the identification alone: the measured pose q_PS (6,) and the command
        u (6,) that was sent at this step (instead of the coordinator's own); returns the
        coefficients (6, 3) after the update. For tests and offline identification."""
        self._measure(np.asarray(q_ps, dtype=float))
        self._record(np.asarray(u, dtype=float))
        return self.coef

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        self._measure(q_ps)
        v_t, a_t = self._target_derivatives(q_ns, qd_ns)
        ats_command(self.coef, q_ns, v_t, a_t, self.u_ps)
        self._record(self.u_ps)
        if self.u_ns.shape != lam_ps.shape:
            self.u_ns = np.zeros_like(lam_ps, dtype=float)
        np.negative(lam_ps, out=self.u_ns)
        return self.u_ps, self.u_ns

    def diagnostics(self, steps: int) -> tuple[dict[str, np.ndarray], dict]:
        """Series ``a0``, ``a1`` (s), ``a2`` (s^2), each (steps, 6); a summary with the
        initial and final coefficients per DOF and whether adaptation started."""
        n = min(steps, self._log.shape[0])
        log = self._log[:n]
        names = ("x", "y", "z", "roll", "pitch", "yaw")
        final = log[-1] if n else self.coef0
        summary = {
            "initial": {d: [float(v) for v in self.coef0[i]] for i, d in enumerate(names)},
            "final": {d: [float(v) for v in final[i]] for i, d in enumerate(names)},
            "adapting": {d: bool(self.triggered[i]) for i, d in enumerate(names)},
        }
        return {"a0": log[:, :, 0].copy(), "a1": log[:, :, 1].copy(),
                "a2": log[:, :, 2].copy()}, summary
