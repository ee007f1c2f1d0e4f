"""A time-consistent, identified, adaptive regulation coordinator (``regulation_adaptive``).

The paper's reduced form (Sec. 5.2, N = 1, one prediction step dtp = n DT for both inputs)
predicts the PS force ``lam_PS`` at t + dtp (45 ms ahead) and hands it to the NS, which
applies it at t + DT (eq. (32)). This coordinator keeps the regulation residuals of eq. (19),

    y = [q_PS - q_NS;  qdot_PS - qdot_NS;  lam_PS + lam_NS],

but evaluates each channel at the instant its input takes effect (a multi-rate prediction):

* **NS interface force, one control step.** ``u_NS`` is reached by the NS at t_{k+1}
  (eq. (32)), so the force residual is taken at t_{k+1}:

      u_NS = -lam_PS(k+1),   lam_PS(k+1) = lam_PS(k) - s G a (w(k+1-D) - w(k-D))      (A1)

  with G (n_l, 6) the predictive cord gain of eq. (30) at the measured pose (n_l links), s
  the online
  stiffness factor (below) and w the TS model output (below) of the commands already sent.
  The paper predicts the same force over dtp = 45 ms (the "force lead").
* **Table command, over the transfer-system delay, per DOF.** The TS model of DOF i is a
  delay of D_i control steps followed by a first-order lag tau_i (the servo and the
  conditioning filter lumped; tau_i = 0 is a pure delay), from the command u(k) to the
  *measured* pose y:

      w_i(k) = w_i(k-1) + (1 - e_i) (u_i(k) - w_i(k-1)),  e_i = exp(-DT / tau_i),
      y_i(k + D_i) = a_i w_i(k),                                                     (A2)

  with a_i its gain (1 initially). The kinematic residual of DOF i is taken at t + D_i DT,
  where u(k) first acts; the command that zeroes it and its rate, for the NS trajectory
  q_NS(t), is the model inverse

      u_i(k) = (q_NS,i(t + D_i DT) + tau_i qdot_NS,i(t + D_i DT)) / a_i.             (A3)

  The pose and the load cells pass the same conditioning filter, so in the *measured* time
  of (A2) the measured force is consistent with the measured pose: when y tracks q_NS, the
  force (A1) is the one the cords exert at the NS's own pose.
* **NS prediction.** Over the delay the NS is predicted with its model linearized at the
  current state (eq. (35), ``xdot = At x + Bt lam + ct``) *coupled to the predictive cords*,
  lam_NS(s) = lam_NS(t) + s G (q(s) - q_NS(t)) (the NS will feel the PS that tracks it):
  ``xdot = Ac x + cc`` with Ac = At + s Bt [G 0], cc = ct + Bt (lam_NS - s G q_NS). Its exact
  solution is evaluated by the Taylor series of exp(Ac h) to order 6 (six matrix-vector
  products once, then a weighted sum per DOF with its own h = D_i DT; truncation
  (omega h)^7 / 7! < 2e-5 for the 2.2 Hz modes at h = 50 ms). The known external load
  is held at its current value over the prediction (as in eq. (35)).

Cost and bounds, N = 1 (``horizon`` 1, the default): with W = 0 and Q diagonal (positions
and forces weighted, velocities through (A3)) the problem is separable, its Hessian
diagonal, so the box-constrained minimiser of eq. (27) is the unconstrained one clipped to
the bounds, which is what any QP backend returns; none is called.

General horizon N > 1: the inputs z = [u_PS(k+j); u_NS(k+j)], j = 0..N-1, are stacked and
each residual is predicted with the same multi-rate models, shifted by j control steps:

* table, DOF i, at t + (D_i + j) DT (where u_i(k+j) first acts), in command space as in
  (A3): r_i(j) = a_i u_i(k+j) - p_i(j),

      p_i(j) = q_NS,i(t + (D_i + j) DT) + tau_i qdot_NS,i(t + (D_i + j) DT),           (A4)

  from the same coupled NS series (h = (D_i + j) DT);
* force at t_{k+1+j}: r(j) = u_NS(k+j) + lam_PS(k+1+j),

      lam_PS(k+1+j) = lam_PS(k) - s G a (w(k+1+j-D) - w(k-D)),                         (A5)

  w of commands already sent (for j <= D - 2, i.e. always for these delays; a later index
  is held at the last sent command's output w(k-1)).

The cost is eq. (27)'s with the eq. (19) weights and the increments of the inputs,

    J = sum_j [ Q |r_PS(j)|^2 + Q w_f |r_NS(j)|^2 + W |z(j) - z(j-1)|^2 ],            (A6)

z(-1) the inputs applied at k-1 (no increment term at the first step), subject to the same
box bounds as the regulation MPC (|u| <= bound_displacement, bound_rotation, bound_force).
It is a dense condensed QP in the (6 + n_l) N inputs (:func:`stacked_problem` gives it as least
squares |R z - b|^2, H = R^T R, g = -R^T b), scaled to |v| <= 1 on the box and max diag H =
1 as controllers/qp.py expects, solved by ``backend`` (daqp, osqp; closed_form = the
unconstrained solve clipped to the box). Only the first input is applied; a failed solve
keeps the clipped N = 1 inputs and counts in ``solver_failures``. With W = 0 the problem is
separable again and its first input is the N = 1 one; W > 0 couples the steps. The online
estimation is the same for every N.

Online adaptation (``adapt``), each estimate moving toward its target at a bounded rate:

* **delay** D_i: exponentially weighted (memory T) least-squares match of the measured pose
  increments to the delayed model-output increments, score(L) = 2 C_L - P_L with
  C_L = sum b^(k-j) dy(j) dw(j-L), P_L = sum b^(k-j) dw(j-L)^2, b = exp(-DT / T), for
  L within ``delay_range`` steps of the configured delay; the target is the vertex of the
  least-squares parabola through the score within ``PEAK_HALF_WIDTH`` steps of its
  maximum; D_i moves by at most ``delay_rate`` DT steps per control step.
* **gain** a_i: the least-squares gain of the same fit at the estimated delay, C_L / P_L
  (L the nearest lag), moved by at most ``gain_rate`` DT per step, kept in [GAIN_MIN,
  GAIN_MAX], starting one memory T after the delay estimates (and, like them, only while
  the fit is excited: C_L > MIN_CORRELATION sqrt(P_L sum b^(k-j) dy(j)^2));
* **stiffness** s (k seen at the load cells / k of the model): RLS with the same memory of
  dlam = -s G dq over a span of ``STIFFNESS_SPAN`` steps (both measured, both through the
  same filter): target = -sum(G dq . dlam) / sum |G dq|^2, moved by at most
  ``stiffness_rate`` DT per step, kept in [STIFFNESS_MIN, STIFFNESS_MAX], only while the
  numerator exceeds MIN_CORRELATION sqrt(sum |G dq|^2 sum |dlam|^2).

The delay and stiffness estimates start after ``adapt_start`` s. Where this departs from
the paper: (i) two prediction instants (DT for the force, D_i DT per DOF for the command)
instead of one dtp; (ii) a per-DOF delay-plus-lag TS model in measured time instead of one
pure delay n = 92;
(iii) the NS predicted coupled to its cords, by the exact (series) solution instead of one
Heun step; (iv) online estimates of D_i, a_i and k; (v) the horizon's residuals at
the multi-rate instants (A4)-(A5), not at multiples of dtp.

The compiled kernels read their settings by name from one numba structref
(:class:`AdaptiveConfiguration`, built from :func:`configuration_fields`) and keep the
estimates, ring buffers, work arrays, outputs and logs in another (:class:`AdaptiveState`:
the scalars of :func:`state_scalars` and the arrays of the one shape table
:func:`state_shapes`, shared with :attr:`RegulationAdaptive.arrays`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from controllers.base import CoordinatorBase, RunInfo
from controllers.params import link_count
from controllers.prediction import NQ, NX, fill_ns_continuous, ns_work_shape

__all__ = ["AdaptiveConfiguration", "AdaptiveParams", "AdaptiveState", "RegulationAdaptive",
           "configuration", "configuration_fields", "state_scalars", "state_shapes",
           "stacked_problem"]

#: Span of the stiffness estimate's increments, control steps (assumed: 8 ms, long against
#: the sensor noise, short against the 0.4-2.2 Hz motion).
STIFFNESS_SPAN = 16
#: Spare ring-buffer rows beyond the longest lag the fits read, control steps (assumed).
HISTORY_MARGIN = 4
#: Bounds of the stiffness factor s (assumed).
STIFFNESS_MIN = 0.2
STIFFNESS_MAX = 5.0
#: Half width of the least-squares parabola through the delay score, control steps (assumed:
#: the score of a 0.4-2.2 Hz motion is a parabola over +-8 steps = +-4 ms).
PEAK_HALF_WIDTH = 8
#: Excitation gate (assumed): an estimate moves only while its fit's normalized correlation,
#: C / sqrt(P sum dy^2) (delay, gain) or the same for the stiffness fit, exceeds this: the
#: model explains the measured increments better than their noise does.
MIN_CORRELATION = 0.5
#: Bounds of the TS gain estimate a_i (assumed).
GAIN_MIN = 0.5
GAIN_MAX = 2.0
#: Order of the Taylor series of exp(Ac h).
SERIES_ORDER = 6
#: Smallest delay the predictor supports: (A1) needs w(k + 1 - D) of a command already sent.
MIN_DELAY = 2.0


@dataclass(frozen=True)
class AdaptiveParams:
    """Settings of :class:`RegulationAdaptive` (SI units; the bench's ``controller.*``).

    ``n_links`` the specimen's links (G (n_links, 6), lam and u_NS (n_links,));
    ``delay_steps`` (6,) D_i, control steps (the initial model); ``lag`` (6,) tau_i, s;
    ``adapt`` estimate online; ``adapt_start`` s; ``memory`` T, s; ``delay_range`` steps
    searched either side of the initial delay; ``delay_rate`` steps/s; ``stiffness_rate``
    and ``gain_rate`` 1/s; bounds as in :class:`controllers.params.RegulationParams`;
    ``horizon`` N, ``backend`` closed_form | osqp | daqp | quadprog and the weights of the
    N > 1 problem (A6): Q = ``weight_state`` on the table residuals, ``weight_state *
    weight_force`` on the force residuals, W = ``weight_increment`` on input increments.
    """

    dt: float
    n_links: int
    delay_steps: tuple[float, ...] = (103.0, 97.0, 92.0, 84.0, 89.0, 90.0)
    lag: tuple[float, ...] = (0.0,) * 6
    adapt: bool = True
    adapt_start: float = 0.5
    memory: float = 1.0
    delay_range: int = 40
    delay_rate: float = 20.0
    stiffness_rate: float = 0.5
    gain_rate: float = 0.05
    bound_displacement: float = 0.2
    bound_rotation: float = 0.35
    bound_force: float = 2.0e4
    horizon: int = 1
    backend: str = "closed_form"
    weight_state: float = 1.0e6
    weight_force: float = 1.0
    weight_increment: float = 0.0


# -- the compiled kernels' configuration and state, by name ----------------------------------
@structref.register
class _AdaptiveConfigurationType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class AdaptiveConfiguration(structref.StructRefProxy):
    """The kernels' settings by name (:data:`CONFIGURATION_FIELDS`, from
    :func:`configuration`): ``time_step`` DT (s), ``adapt`` (bool), ``adapt_start`` (s),
    ``memory`` T (s), ``delay_range`` (int, control steps), ``delay_rate`` (control steps/s),
    ``stiffness_rate``, ``gain_rate`` (1/s), ``bound_displacement`` (m), ``bound_rotation``
    (rad), ``bound_force`` (N), ``horizon`` N (int), ``initial_delay`` (6,) D_i(0) (control
    steps), ``lag`` (6,) tau_i (s) and ``lag_decay`` (6,) e_i = exp(-DT / tau_i) of (A2)."""


CONFIGURATION_FIELDS = ("time_step", "adapt", "adapt_start", "memory", "delay_range",
                        "delay_rate", "stiffness_rate", "gain_rate", "bound_displacement",
                        "bound_rotation", "bound_force", "horizon", "initial_delay", "lag",
                        "lag_decay")
structref.define_proxy(AdaptiveConfiguration, _AdaptiveConfigurationType,
                       list(CONFIGURATION_FIELDS))


@structref.register
class _AdaptiveStateType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class AdaptiveState(structref.StructRefProxy):
    """The kernels' state by name: the scalars of :func:`state_scalars` (the step ``step``
    (int), the stiffness factor ``stiffness`` s and the sums of its fit), then the arrays of
    :func:`state_shapes` (estimates, ring buffers, fits, work, outputs and logs)."""

    def scalars(self) -> dict[str, object]:
        """The scalars' current values by name (the names of :func:`state_scalars`)."""
        return dict(zip(state_scalars(), _scalar_values(self)))


def state_scalars() -> dict[str, object]:
    """Name -> initial value of every scalar of the state: ``step`` k (int), ``stiffness`` s,
    and the stiffness fit's exponentially weighted sums ``stiffness_numerator``
    -sum G dq . dlam, ``stiffness_denominator`` sum |G dq|^2 and ``force_increment_power``
    sum |dlam|^2 (N^2)."""
    return {"step": 0, "stiffness": 1.0, "stiffness_numerator": 0.0,
            "stiffness_denominator": 0.0, "force_increment_power": 0.0}


def state_shapes(history_rows: int, lags: int, horizon: int, log_steps: int, n_links: int
                 ) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every state array (the one table of its layout) for ring buffers of
    ``history_rows``, ``lags`` = 2 delay_range + 1 candidate delays, horizon N, logs of
    ``log_steps`` rows and ``n_links`` links.

    Estimates ``delay`` D_i, ``gain`` a_i and ``pose_increment_power`` sum b^(k-j) dy(j)^2
    (6,); ring buffers ``command_output_history`` w (A2), ``pose_history`` y,
    ``force_history`` lam_PS; the delay fit's ``correlation`` C_L and ``power`` P_L (6, lags);
    work: the continuous NS model ``at``, ``bt``, ``ct`` and its scratch ``ns_work``, the
    coupled model ``ac``, ``cc`` and the ``series`` of its derivatives; outputs ``u_ps``,
    ``u_ns`` (n_links,), the stacked predictions ``target_ps`` (N, 6) p_i(j) of (A4) and
    ``target_ns`` (N, n_links) lam_PS(k+1+j) of (A5); logs ``log_delay``, ``log_gain``,
    ``log_stiffness``.
    """
    return {"delay": (NQ,), "gain": (NQ,), "pose_increment_power": (NQ,),
            "command_output_history": (history_rows, NQ), "pose_history": (history_rows, NQ),
            "force_history": (history_rows, n_links), "correlation": (NQ, lags),
            "power": (NQ, lags), "at": (NX, NX), "bt": (NX, n_links), "ct": (NX,),
            "ns_work": ns_work_shape(n_links), "ac": (NX, NX), "cc": (NX,),
            "series": (SERIES_ORDER + 1, NX), "u_ps": (NQ,), "u_ns": (n_links,),
            "target_ps": (horizon, NQ), "target_ns": (horizon, n_links),
            "log_delay": (log_steps, NQ), "log_gain": (log_steps, NQ),
            "log_stiffness": (log_steps,)}


STATE_FIELDS = tuple(state_scalars()) + tuple(state_shapes(1, 1, 1, 0, 1))
structref.define_proxy(AdaptiveState, _AdaptiveStateType, list(STATE_FIELDS))

@njit(cache=True)
def _new_configuration(*fields):
    return AdaptiveConfiguration(*fields)


@njit(cache=True)
def _new_state(*fields):
    return AdaptiveState(*fields)


@njit(cache=True)
def _scalar_values(st):
    return (st.step, st.stiffness, st.stiffness_numerator, st.stiffness_denominator,
            st.force_increment_power)


def configuration_fields(p: AdaptiveParams) -> dict[str, object]:
    """The kernels' settings of ``p`` by name (:data:`CONFIGURATION_FIELDS`)."""
    return {"time_step": float(p.dt), "adapt": bool(p.adapt),
            "adapt_start": float(p.adapt_start), "memory": float(p.memory),
            "delay_range": int(p.delay_range), "delay_rate": float(p.delay_rate),
            "stiffness_rate": float(p.stiffness_rate), "gain_rate": float(p.gain_rate),
            "bound_displacement": float(p.bound_displacement),
            "bound_rotation": float(p.bound_rotation), "bound_force": float(p.bound_force),
            "horizon": int(p.horizon), "initial_delay": np.array(p.delay_steps, dtype=float),
            "lag": np.array(p.lag, dtype=float),
            "lag_decay": np.array([math.exp(-p.dt / t) if t > 0 else 0.0 for t in p.lag])}


def configuration(p: AdaptiveParams) -> AdaptiveConfiguration:
    """The kernels' settings (:class:`AdaptiveConfiguration`) of ``p``."""
    fields = configuration_fields(p)
    return _new_configuration(*(fields[name] for name in CONFIGURATION_FIELDS))


def _state(scalars: dict[str, object], arrays: dict[str, np.ndarray]) -> AdaptiveState:
    """The state structref of ``scalars`` and ``arrays`` (shared, not copied), by name."""
    fields = {**scalars, **arrays}
    return _new_state(*(fields[name] for name in STATE_FIELDS))


@njit(cache=True)
def reset_state(par, st) -> None:
    """The estimates of ``st`` to the initial model of ``par`` (D_i(0), a_i = 1, s = 1), the
    step and the fits' sums to 0, the ring buffers, outputs and logs to zero (the work
    arrays and the predictions are written before they are read)."""
    st.step = 0
    st.stiffness = 1.0
    st.stiffness_numerator = 0.0
    st.stiffness_denominator = 0.0
    st.force_increment_power = 0.0
    st.delay[:] = par.initial_delay
    st.gain.fill(1.0)
    st.pose_increment_power.fill(0.0)
    st.command_output_history.fill(0.0)
    st.pose_history.fill(0.0)
    st.force_history.fill(0.0)
    st.correlation.fill(0.0)
    st.power.fill(0.0)
    st.u_ps.fill(0.0)
    st.u_ns.fill(0.0)
    st.log_delay.fill(0.0)
    st.log_gain.fill(0.0)
    st.log_stiffness.fill(0.0)


@njit(cache=True, nogil=True)
def _toward(value: float, target: float, step_max: float) -> float:
    """``value`` moved towards ``target`` by at most ``step_max``: a bounded adaptation rate."""
    if target > value + step_max:
        return value + step_max
    if target < value - step_max:
        return value - step_max
    return target


@njit(cache=True)
def _interp(hist: np.ndarray, col: int, pos: float, size: int) -> float:
    """hist[pos, col] at a fractional (non-negative) step index, ring buffer of ``size``."""
    i0 = math.floor(pos)
    frac = pos - i0
    a = hist[int(i0) % size, col]
    b = hist[(int(i0) + 1) % size, col]
    return a + frac * (b - a)


@njit(cache=True)
def _record_row(u_ps, lag_e, hist_w, row) -> None:
    """The TS model output (A2) of the command ``u_ps`` into row ``row`` of ``hist_w``."""
    size = hist_w.shape[0]
    for i in range(NQ):
        prev = hist_w[(row - 1) % size, i]
        hist_w[row, i] = prev + (1.0 - lag_e[i]) * (u_ps[i] - prev)


@njit(cache=True)
def record_command(par, st) -> None:
    """The TS model output (A2) of the command ``st.u_ps`` of the last completed step,
    ``st.step - 1``, into ``st.command_output_history`` (N > 1: the command is the QP's)."""
    hist_w = st.command_output_history
    _record_row(st.u_ps, par.lag_decay, hist_w, (st.step - 1) % hist_w.shape[0])


@njit(cache=True)
def adaptive_step(q_ps, lam_ps, q_ns, qd_ns, lam_ns, m, f, j, k_ns, c_ns, g_ps, par,
                  st) -> bool:
    """One control step (equations in the module docstring); False if M is not SPD.

    Measurements and NS terms as :meth:`RegulationAdaptive.step`, ``g_ps`` (n_l, 6) G (n_l
    the length of ``st.u_ns``; the caller checks that every input has it); the
    settings ``par`` (:class:`AdaptiveConfiguration`) and the state ``st``
    (:class:`AdaptiveState`), updated in place: the estimates, the ring buffers at row k, the
    outputs ``u_ps``, ``u_ns``, ``target_ps``, ``target_ns`` and row k of the logs. With
    ``par.horizon`` > 1 the TS model output of this command, (A2), is left to
    :func:`record_command` (the command is the QP's).
    """
    dt = par.time_step
    delay0 = par.initial_delay
    lag = par.lag
    delay = st.delay
    gain = st.gain
    pose_power = st.pose_increment_power
    hist_w = st.command_output_history
    hist_y = st.pose_history
    hist_lam = st.force_history
    corr = st.correlation
    power = st.power
    at = st.at
    bt = st.bt
    ct = st.ct
    ac = st.ac
    cc = st.cc
    series = st.series
    u_ps = st.u_ps
    u_ns = st.u_ns
    target_ps = st.target_ps
    target_ns = st.target_ns
    log_stiff = st.log_stiffness
    n_lam = u_ns.shape[0]
    k = st.step
    size = hist_w.shape[0]
    row = k % size
    for i in range(NQ):
        hist_y[row, i] = q_ps[i]
    for r in range(n_lam):
        hist_lam[row, r] = lam_ps[r]
    s = st.stiffness
    # -- online estimates ----------------------------------------------------------------
    if par.adapt and k >= 1:
        beta = math.exp(-dt / par.memory)
        n_l = corr.shape[1]
        rng = par.delay_range
        active = k * dt >= par.adapt_start
        for i in range(NQ):
            dy = q_ps[i] - hist_y[(row - 1) % size, i]
            pose_power[i] = beta * pose_power[i] + dy * dy
            base = int(delay0[i]) - rng
            best = -1
            best_v = -1e300
            for li in range(n_l):
                lag_l = base + li
                if lag_l < 1 or lag_l > k:
                    corr[i, li] *= beta
                    power[i, li] *= beta
                    continue
                dw = hist_w[(k - lag_l) % size, i] - hist_w[(k - lag_l - 1) % size, i]
                corr[i, li] = beta * corr[i, li] + dy * dw
                power[i, li] = beta * power[i, li] + dw * dw
                v = 2.0 * corr[i, li] - power[i, li]
                if power[i, li] > 0.0 and v > best_v:
                    best_v = v
                    best = li
            if (active and best >= PEAK_HALF_WIDTH and best < n_l - PEAK_HALF_WIDTH
                    and corr[i, best] > MIN_CORRELATION * math.sqrt(power[i, best]
                                                                    * pose_power[i])):
                # least-squares parabola through the score at best +- PEAK_HALF_WIDTH
                s0 = 0.0
                s1 = 0.0
                s2 = 0.0
                for o in range(-PEAK_HALF_WIDTH, PEAK_HALF_WIDTH + 1):
                    v = 2.0 * corr[i, best + o] - power[i, best + o]
                    s0 += v
                    s1 += o * v
                    s2 += o * o * v
                n_p = 2 * PEAK_HALF_WIDTH + 1
                m2 = PEAK_HALF_WIDTH * (PEAK_HALF_WIDTH + 1) * n_p / 3.0       # sum o^2
                m4 = m2 * (3.0 * PEAK_HALF_WIDTH * (PEAK_HALF_WIDTH + 1) - 1.0) / 5.0
                curv = (n_p * s2 - m2 * s0) / (n_p * m4 - m2 * m2)
                slope = s1 / m2
                off = 0.0
                if curv < 0.0:
                    off = min(float(PEAK_HALF_WIDTH), max(-float(PEAK_HALF_WIDTH),
                                                          -0.5 * slope / curv))
                target = base + best + off
                delay[i] = max(MIN_DELAY, _toward(delay[i], target, par.delay_rate * dt))
                # gain: least-squares dy = a dw(L) at the estimated delay (the nearer lag)
                li = int(round(delay[i])) - base
                if (0 <= li < n_l and power[i, li] > 0.0
                        and k * dt >= par.adapt_start + par.memory):
                    target = min(GAIN_MAX, max(GAIN_MIN, corr[i, li] / power[i, li]))
                    gain[i] = _toward(gain[i], target, par.gain_rate * dt)
        if k >= STIFFNESS_SPAN:
            old = (k - STIFFNESS_SPAN) % size
            num = 0.0
            lam2 = 0.0
            den = 0.0
            for r in range(n_lam):
                gq = 0.0
                for c in range(NQ):
                    gq += g_ps[r, c] * (q_ps[c] - hist_y[old, c])
                dl = lam_ps[r] - hist_lam[old, r]
                num -= gq * dl
                den += gq * gq
                lam2 += dl * dl
            num_sum = beta * st.stiffness_numerator + num
            den_sum = beta * st.stiffness_denominator + den
            lam2_sum = beta * st.force_increment_power + lam2
            st.stiffness_numerator = num_sum
            st.stiffness_denominator = den_sum
            st.force_increment_power = lam2_sum
            if active and num_sum > MIN_CORRELATION * math.sqrt(den_sum * lam2_sum):
                target = num_sum / den_sum
                target = min(STIFFNESS_MAX, max(STIFFNESS_MIN, target))
                s = _toward(s, target, par.stiffness_rate * dt)
                st.stiffness = s
    # -- NS predicted over each DOF's delay, coupled to the predictive cords --------------
    if not fill_ns_continuous(m, f, j, k_ns, c_ns, q_ns, qd_ns, at, bt, ct, st.ns_work):
        return False
    x = series[0]
    for i in range(NQ):
        x[i] = q_ns[i]
        x[NQ + i] = qd_ns[i]
    for r in range(NX):              # Ac = At + s Bt [G 0], cc = ct + Bt (lam_NS - s G q_NS)
        for c in range(NX):
            ac[r, c] = at[r, c]
        v = ct[r]
        for p in range(n_lam):
            v += bt[r, p] * lam_ns[p]
        cc[r] = v
    for r in range(NQ, NX):
        for c in range(NQ):
            v = 0.0
            for p in range(n_lam):
                v += bt[r, p] * g_ps[p, c]
            ac[r, c] += s * v
            cc[r] -= s * v * q_ns[c]
    for n in range(1, SERIES_ORDER + 1):   # series[n] = d^n x / dt^n at t
        prev = series[n - 1]
        cur = series[n]
        for r in range(NX):
            v = cc[r] if n == 1 else 0.0
            for c in range(NX):
                v += ac[r, c] * prev[c]
            cur[r] = v
    lim_d = par.bound_displacement
    lim_r = par.bound_rotation
    lim_f = par.bound_force
    n_h = target_ps.shape[0]
    for i in range(NQ):
        for jj in range(n_h):
            h = (delay[i] + jj) * dt
            q = 0.0
            qd = 0.0
            fac = 1.0
            for n in range(SERIES_ORDER + 1):
                if n > 0:
                    fac *= h / n
                q += fac * series[n, i]
                qd += fac * series[n, NQ + i]
            p = q + lag[i] * qd                      # (A4)
            target_ps[jj, i] = p
            if jj == 0:
                u = p / gain[i]                      # (A3)
                lim = lim_d if i < 3 else lim_r
                u_ps[i] = min(lim, max(-lim, u))
    # -- NS interface force at t_{k+1+j}, (A1) and (A5) ----------------------------------
    for r in range(n_lam):
        for jj in range(n_h):
            v = lam_ps[r]
            for c in range(NQ):
                pos0 = k + 1.0 - max(MIN_DELAY, delay[c])
                pos = min(pos0 + jj, k - 1.0)        # not yet sent: held at the last sent
                inc = (_interp(hist_w, c, pos + size, size)
                       - _interp(hist_w, c, pos0 - 1.0 + size, size))
                v -= s * g_ps[r, c] * gain[c] * inc
            target_ns[jj, r] = v
            if jj == 0:
                u_ns[r] = min(lim_f, max(-lim_f, -v))
    # -- the TS model's output of this command, (A2), and the logs -----------------------
    if par.horizon == 1:
        _record_row(u_ps, par.lag_decay, hist_w, row)
    if k < log_stiff.shape[0]:
        log_delay = st.log_delay
        log_gain = st.log_gain
        for i in range(NQ):
            log_delay[k, i] = delay[i]
            log_gain[k, i] = gain[i]
        log_stiff[k] = s
    st.step = k + 1
    return True


def stacked_problem(target_ps: np.ndarray, target_ns: np.ndarray, gain: np.ndarray,
                    u_prev: np.ndarray | None, params: AdaptiveParams
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The N-step problem (A6) as weighted least squares, minimize |R z - b|^2, z the stacked
    inputs [u_PS(k+j) (6), u_NS(k+j) (n_l)] for j = 0..N-1 (SI units), n_l links.

    ``target_ps`` (N, 6) p_i(j) of (A4), ``target_ns`` (N, n_l) lam_PS(k+1+j) of (A5),
    ``gain`` (6,) a_i, ``u_prev`` (6 + n_l,) the inputs applied at k-1 (None: no increment
    penalty on j = 0). Returns R (rows, (6 + n_l) N), b (rows,).
    """
    n_h = target_ps.shape[0]
    n_lam = target_ns.shape[1]
    nu = NQ + n_lam
    wq = math.sqrt(params.weight_state)
    wf = math.sqrt(params.weight_state * params.weight_force)
    ww = math.sqrt(params.weight_increment)
    rows_r, rows_b = [], []
    for jj in range(n_h):
        block = np.zeros((nu, nu * n_h))
        block[:NQ, jj * nu:jj * nu + NQ] = np.diag(wq * gain)
        block[NQ:, jj * nu + NQ:(jj + 1) * nu] = wf * np.eye(n_lam)
        rows_r.append(block)
        rows_b.append(np.concatenate([wq * target_ps[jj], -wf * target_ns[jj]]))
    if ww > 0.0:
        for jj in range(n_h):
            if jj == 0 and u_prev is None:
                continue
            block = np.zeros((nu, nu * n_h))
            block[:, jj * nu:(jj + 1) * nu] = ww * np.eye(nu)
            if jj > 0:
                block[:, (jj - 1) * nu:jj * nu] = -ww * np.eye(nu)
                rows_b.append(np.zeros(nu))
            else:
                rows_b.append(ww * u_prev)
            rows_r.append(block)
    return np.vstack(rows_r), np.concatenate(rows_b)


def _history_size(params: AdaptiveParams) -> int:
    """Ring-buffer rows: a power of two above the longest delay searched plus a margin."""
    longest = max(params.delay_steps) + params.delay_range + STIFFNESS_SPAN + HISTORY_MARGIN
    return 1 << int(math.ceil(math.log2(longest)))


class RegulationAdaptive(CoordinatorBase):
    """The multi-rate, identified, adaptive regulation coordinator (module docstring).

    ``step`` returns internal buffers (u_ps (6,) m / rad, u_ns (n_links,) N). ``delay`` (6,)
    and
    ``stiffness`` are the current estimates; ``solution`` the last input scaled by the box
    bounds (|v| = 1 on a bound). :meth:`diagnostics` returns their histories. The compiled
    kernels read the settings from ``configuration`` (:class:`AdaptiveConfiguration`) and
    keep their state in ``state`` (:class:`AdaptiveState`, whose arrays ``arrays`` holds
    by name).
    """

    def __init__(self, params: AdaptiveParams) -> None:
        if len(params.delay_steps) != NQ or len(params.lag) != NQ:
            raise ValueError("delay_steps and lag need one value per DOF")
        if min(params.delay_steps) < MIN_DELAY:
            raise ValueError(f"every delay must be at least {MIN_DELAY:g} control steps")
        if params.horizon < 1:
            raise ValueError("horizon must be at least 1")
        self.params = params
        p = params
        self.n_links = n = link_count(p.n_links)
        self.configuration = configuration(p)
        self._delay0 = np.array(p.delay_steps, dtype=float)
        self._lag = np.array(p.lag, dtype=float)
        self._scale = np.array([p.bound_displacement] * 3 + [p.bound_rotation] * 3
                               + [p.bound_force] * n)
        shapes = state_shapes(_history_size(p), 2 * p.delay_range + 1, p.horizon, 0, n)
        self.arrays = {name: np.zeros(shape) for name, shape in shapes.items()}
        self.state = _state(state_scalars(), self.arrays)
        self.delay = self.arrays["delay"]
        self.gain = self.arrays["gain"]
        self.u_ps = self.arrays["u_ps"]
        self.u_ns = self.arrays["u_ns"]
        self._target_ps = self.arrays["target_ps"]
        self._target_ns = self.arrays["target_ns"]
        self.solution = np.zeros(NQ + n)
        self._u_prev = np.zeros(NQ + n)
        self._has_prev = False
        # N > 1: the QP in scaled inputs v = z / bound (|v| <= 1 on the box, as qp.py expects)
        self._scale_h = np.tile(self._scale, p.horizon)
        self._ones = np.ones(self._scale_h.shape[0])
        self._qp = None
        if p.horizon > 1 and p.backend != "closed_form":
            from controllers.qp import make_backend

            self._qp = make_backend(p.backend)
        self.reset()

    def bind(self, info: RunInfo) -> None:
        self.info = info
        for name, shape in state_shapes(1, 1, 1, info.steps + 1, self.n_links).items():
            if name.startswith("log_"):
                self.arrays[name] = np.zeros(shape)
        self.state = _state(self.state.scalars(), self.arrays)

    @property
    def stiffness(self) -> float:
        """Current estimate of k seen at the load cells / k of the predictive model."""
        return float(self.state.scalars()["stiffness"])

    def reset(self) -> None:
        reset_state(self.configuration, self.state)
        self.solution[:] = 0.0
        self._has_prev = False
        self.solver_failures = 0
        self.last_status = "solved"

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        """returns (u_ps (6,), u_ns (n_links,)) — internal buffers; ValueError unless G and J
        are (n_links, 6) and lam_ps, lam_ns (n_links,) (the compiled step does not check
        bounds)."""
        m, f, j, k_ns, c_ns = ns_terms
        n = self.n_links
        if (np.shape(G) != (n, NQ) or np.shape(j) != (n, NQ) or np.shape(lam_ps) != (n,)
                or np.shape(lam_ns) != (n,)):
            raise ValueError(f"RegulationAdaptive is built for {n} links: G and J must be "
                             f"({n}, 6), lam_ps and lam_ns ({n},)")
        ok = adaptive_step(q_ps, lam_ps, q_ns, qd_ns, lam_ns, m, f, j, k_ns, c_ns, G,
                           self.configuration, self.state)
        if not ok:
            self.solver_failures += 1
            self.last_status = "NS mass matrix not positive definite"
            return self.u_ps, self.u_ns
        self.last_status = "solved"
        if self.params.horizon > 1:
            self._solve_horizon()
            record_command(self.configuration, self.state)
            self._u_prev[:NQ] = self.u_ps
            self._u_prev[NQ:] = self.u_ns
            self._has_prev = True
        self.solution[:NQ] = self.u_ps
        self.solution[NQ:] = self.u_ns
        self.solution /= self._scale
        return self.u_ps, self.u_ns

    def _solve_horizon(self) -> None:
        """(A6) over N steps; the first input into u_ps, u_ns. On a failed solve the clipped
        N = 1 inputs the kernel left there stay (counted in ``solver_failures``)."""
        r, b = stacked_problem(self._target_ps, self._target_ns, self.gain,
                               self._u_prev if self._has_prev else None, self.params)
        rs = r * self._scale_h                         # z = scale v
        h = rs.T @ rs
        g = -(rs.T @ b)
        norm = float(np.max(np.diag(h)))
        h /= norm
        g /= norm
        if self._qp is None:                           # closed form: unconstrained, clipped
            try:
                v = np.clip(np.linalg.solve(h, -g), -1.0, 1.0)
            except np.linalg.LinAlgError:
                self.solver_failures += 1
                self.last_status = "singular Hessian"
                return
        else:
            v, status = self._qp.solve(h, g, -self._ones, self._ones)
            if status != 0 or not np.all(np.isfinite(v)):
                self.solver_failures += 1
                self.last_status = f"QP {getattr(status, 'name', status)}"
                return
            v = np.clip(v, -1.0, 1.0)                  # solver tolerance on the box
        nu = NQ + self.n_links
        self.u_ps[:] = v[:NQ] * self._scale[:NQ]
        self.u_ns[:] = v[NQ:nu] * self._scale[NQ:]

    def diagnostics(self, steps: int) -> tuple[dict[str, np.ndarray], dict]:
        """Series ``delay_steps`` (steps, 6) and ``stiffness_factor`` (steps,); a summary with
        the initial and final estimates and the adaptation settings."""
        logs = self.arrays
        n = min(steps, logs["log_stiffness"].shape[0])
        delay = logs["log_delay"][:n].copy()
        gain = logs["log_gain"][:n].copy()
        stiff = logs["log_stiffness"][:n].copy()
        names = ("x", "y", "z", "roll", "pitch", "yaw")
        summary = {
            "adapt": bool(self.params.adapt),
            "delay_initial_steps": dict(zip(names, map(float, self._delay0))),
            "delay_final_steps": dict(zip(names, (float(v) for v in
                                                  (delay[-1] if n else self._delay0)))),
            "lag_s": dict(zip(names, map(float, self._lag))),
            "gain_final": dict(zip(names, (float(v) for v in (gain[-1] if n else np.ones(NQ))))),
            "stiffness_factor_final": float(stiff[-1]) if n else 1.0,
        }
        return {"delay_steps": delay, "ts_gain": gain, "stiffness_factor": stiff}, summary
