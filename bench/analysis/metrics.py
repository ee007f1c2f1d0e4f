"""Coordination error indices of a hybrid test, paper eqs (36)-(38), and timing figures.

All indices are computed per channel (DOF x..yaw of q, load cell 1..4 of lambda) and
"overall", which stacks the channels:

- **J1** (eq. (36)), in control steps: the lag k in [-max_lag, max_lag] maximising the
  cross-correlation R(k) = sum_i q_NS[i] q_PS[i + k] of the raw signals (no mean removed,
  as printed). Sign: **positive when the PS lags the NS** (q_PS[i] = q_NS[i - d] gives
  J1 = d). Eq. (36) as printed correlates q_NS[i] with q_PS[i - k], whose maximiser is
  -d for that signal; we report the lag with the sign that reads "the PS is d steps late",
  like the identified delays of Table 4. Ties go to the lag nearest zero. A channel
  constant on either side has no defined lag and gives 0.
  *Overall J1*: the argmax of the sum over channels of R(k) normalised per channel by
  sqrt(sum q_NS^2 sum q_PS^2) (so channels in metres and radians weigh alike; each term
  lies in [-1, 1]); constant channels are left out. It is a compromise of the per-channel
  lags weighted by the sharpness of each correlation peak. Paper Table 5 reports a single
  figure (9) beside per-DOF lags 10, 4, 3, -9, -4, -1 without defining it; a figure that
  close to x's looks amplitude-weighted, which is what ``normalise_overall_j1=False``
  gives (R(k) of the raw stacked record, dominated by the largest channels).
- **J2** (eq. (37)), percent: sqrt(sum (q_NS - q_PS)^2 / sum q_NS^2) x 100.
- **J3** (eq. (38)), percent: sqrt(sum (lam_NS + lam_PS)^2 / sum lam_NS^2) x 100, on the
  total forces as printed (the pretension f0 dominates the denominator).
- **J3_dynamic**: eq. (38) on lam - lam[0] of each side (pretension removed).
- **reference_error**, percent: sqrt(sum (q_NS - q_ref)^2 / sum q_ref^2) x 100 against the
  plant's monolithic truth, over the samples both records have (an aborted run is shorter).

Indices that rank coordinators against the truth (on top of the paper's):

- **reference_error_rms**, SI (m for x, y, z; rad for roll, pitch, yaw): sqrt(mean (q_NS -
  q_ref)^2) per DOF; "translation" (m) and "rotation" (rad) are the RMS of the error vector's
  length, sqrt(mean |e|^2) over (x, y, z) and (roll, pitch, yaw) (no "overall": metres and
  radians do not add).
- **reference_error_peak**, SI: max |q_NS - q_ref| per DOF, max |e| for translation / rotation.
- **J2_true**, percent: eq. (37) on the true table pose q_PS_true (noise- and filter-free)
  instead of the measured one: what the coupling achieves, not what the sensors say.

A percentage against a signal that has not moved is meaningless (a run that aborts before the
load acts reads 1e5-1e12 %): reference_error and J2_true are None for every channel when the
record stops before ``load_onset`` (the load pulse's centre, :func:`bench.ns.loads.onset`), and
for a channel whose normalising RMS (of q_ref, resp. q_NS) over the record is below
:data:`NORMALISING_FLOOR`; ``null_reasons`` says why, per index and channel. ``signals`` names
the signals each index uses.

"Overall" J2/J3 sums numerators and denominators over the channels (NRMS of the stacked
record). A channel whose denominator is zero, or whose data are not finite, gets None
(JSON null) and is left out of "overall"; an "overall" with no channel left is None.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import signal

from bench.config import DOF_NAMES, DT

#: Half-width of the J1 lag search window, control steps (assumed; 146 ms, above the
#: largest identified delay of paper Table 4, 103 steps).
MAX_LAG_STEPS = 300
#: The control period as a deadline, microseconds (2048 Hz, paper Sec. 5.2: 488.3 us).
DEADLINE_US = DT * 1e6

OVERALL = "overall"
TRANSLATION, ROTATION = "translation", "rotation"
#: Smallest RMS of a normalising signal (m or rad) for which a percentage is reported (assumed:
#: 20 times below the pose noise of 2e-5 m, far above rounding; at rest before the load acts
#: the truth's z and yaw move by about 1e-9).
NORMALISING_FLOOR = 1e-6
#: Which signals each index compares (metrics.json "signals").
SIGNALS = {
    "J1": "q_ns vs measured q_ps (noisy, filtered), eq. (36)",
    "J2": "q_ns vs measured q_ps (noisy, filtered), eq. (37)",
    "J2_true": "q_ns vs true q_ps_true (noise- and filter-free table pose), eq. (37)",
    "J3": "lam_ns vs measured lam_ps (noisy, filtered), total force, eq. (38)",
    "J3_dynamic": "lam_ns - lam_ns[0] vs measured lam_ps - lam_ps[0], eq. (38)",
    "reference_error": "q_ns vs q_ref, the monolithic truth (twin for mujoco, reference for "
                       "ideal); NRMS, percent",
    "reference_error_rms": "q_ns vs q_ref; RMS in m (x, y, z, translation) and rad (roll, "
                           "pitch, yaw, rotation)",
    "reference_error_peak": "q_ns vs q_ref; max absolute error in m and rad",
}


def cross_correlation(q_ns: np.ndarray, q_ps: np.ndarray,
                      max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Lags k (2 max_lag + 1,) and R(k) = sum_i q_NS[i] q_PS[i + k] over the overlap.

    q_ns, q_ps: (T,) one channel. ``max_lag`` is clipped to T - 1.
    """
    n = len(q_ns)
    max_lag = int(min(max_lag, n - 1))
    full = signal.correlate(q_ps, q_ns, mode="full")
    lags = signal.correlation_lags(len(q_ps), n, mode="full")
    keep = np.abs(lags) <= max_lag
    return lags[keep], full[keep]


def _argmax_nearest_zero(lags: np.ndarray, values: np.ndarray) -> int:
    best = values.max()
    candidates = lags[values == best]
    return int(candidates[np.argmin(np.abs(candidates))])


def _usable(*channels: np.ndarray) -> bool:
    return all(np.all(np.isfinite(c)) for c in channels)


def lag_steps(q_ns: np.ndarray, q_ps: np.ndarray, max_lag: int = MAX_LAG_STEPS) -> int | None:
    """J1 of one channel (T,), eq. (36): positive when q_PS lags q_NS; None if not finite."""
    if not _usable(q_ns, q_ps):
        return None
    if len(q_ns) == 0 or np.ptp(q_ns) == 0 or np.ptp(q_ps) == 0:
        return 0
    lags, r = cross_correlation(q_ns, q_ps, max_lag)
    return _argmax_nearest_zero(lags, r)


def overall_lag_steps(q_ns: np.ndarray, q_ps: np.ndarray, max_lag: int = MAX_LAG_STEPS,
                      normalise: bool = True) -> int:
    """Overall J1 of (T, C) records: argmax of the sum of the channels' R(k).

    With ``normalise`` (the default) each R(k) is divided by sqrt(sum q_NS^2 sum q_PS^2),
    so the result is a compromise of the per-channel lags weighted by how sharp each
    channel's correlation peak is, independent of units. Without it the raw R(k) are
    summed (the correlation of the stacked record, like "overall" J2): the channels of
    largest amplitude dominate.
    """
    total = None
    lags = None
    for c in range(q_ns.shape[1]):
        a, b = q_ns[:, c], q_ps[:, c]
        if not _usable(a, b) or len(a) == 0 or np.ptp(a) == 0 or np.ptp(b) == 0:
            continue
        lags, r = cross_correlation(a, b, max_lag)
        if normalise:
            r = r / np.sqrt(np.dot(a, a) * np.dot(b, b))
        total = r if total is None else total + r
    if total is None:
        return 0
    return _argmax_nearest_zero(lags, total)


def _nrms_parts(error: np.ndarray, scale: np.ndarray) -> tuple[float, float] | None:
    """(sum error^2, sum scale^2) of one channel, or None when degenerate or not finite."""
    num = float(np.dot(error, error))
    den = float(np.dot(scale, scale))
    if not (np.isfinite(num) and np.isfinite(den)) or den == 0.0:
        return None
    return num, den


def nrms_percent(error: np.ndarray, scale: np.ndarray,
                 names: tuple[str, ...]) -> dict[str, float | None]:
    """100 sqrt(sum error^2 / sum scale^2) per column of (T, C) arrays and "overall"."""
    out: dict[str, float | None] = {}
    num_total = den_total = 0.0
    any_channel = False
    for c, name in enumerate(names):
        parts = _nrms_parts(error[:, c], scale[:, c])
        if parts is None:
            out[name] = None
            continue
        num, den = parts
        out[name] = 100.0 * float(np.sqrt(num / den))
        num_total += num
        den_total += den
        any_channel = True
    out[OVERALL] = 100.0 * float(np.sqrt(num_total / den_total)) if any_channel else None
    return out


def _dof_unit(name: str) -> str:
    return "m" if name in DOF_NAMES[:3] else "rad"


def rms_and_peak(error: np.ndarray) -> tuple[dict[str, float | None], dict[str, float | None]]:
    """RMS and peak of a pose error (T, 6) per DOF and for translation / rotation, SI units.

    Every entry is None for an empty or non-finite record.
    """
    error = np.asarray(error, dtype=float)
    keys = (*DOF_NAMES, TRANSLATION, ROTATION)
    if len(error) == 0 or not np.all(np.isfinite(error)):
        return {k: None for k in keys}, {k: None for k in keys}
    rms = {name: float(np.sqrt(np.mean(error[:, c] ** 2))) for c, name in enumerate(DOF_NAMES)}
    peak = {name: float(np.max(np.abs(error[:, c]))) for c, name in enumerate(DOF_NAMES)}
    for key, part in ((TRANSLATION, error[:, :3]), (ROTATION, error[:, 3:])):
        length2 = np.sum(part * part, axis=1)
        rms[key] = float(np.sqrt(np.mean(length2)))
        peak[key] = float(np.sqrt(np.max(length2)))
    return rms, peak


def guarded_nrms(error: np.ndarray, scale: np.ndarray, t_end: float | None,
                 load_onset: float | None, what: str,
                 floor: float = NORMALISING_FLOOR
                 ) -> tuple[dict[str, float | None], dict[str, str]]:
    """:func:`nrms_percent` of pose records (T, 6), with None where a percentage means nothing.

    Returns (values, reasons): every channel None when the record ends (``t_end``, s) before
    ``load_onset`` (s); else a channel None when the RMS of ``scale`` (``what``, named in the
    reason) is below ``floor`` (m or rad). "overall" stacks the channels left.
    """
    names = DOF_NAMES
    reasons: dict[str, str] = {}
    if load_onset is not None and (t_end is None or t_end < load_onset):
        stop = "before the first step" if t_end is None else f"at t = {t_end:.4g} s"
        reason = f"the run stopped {stop}, before the load acts (t = {load_onset:g} s)"
        return ({n: None for n in (*names, OVERALL)},
                {n: reason for n in (*names, OVERALL)})
    keep = []
    for c, name in enumerate(names):
        rms = float(np.sqrt(np.mean(scale[:, c] ** 2))) if len(scale) else 0.0
        if not rms >= floor:
            reasons[name] = (f"the RMS of {what} over the completed steps, {rms:.3g} "
                             f"{_dof_unit(name)}, is below the floor {floor:g}")
        else:
            keep.append(c)
    values = nrms_percent(error[:, keep], scale[:, keep], tuple(names[c] for c in keep))
    out = {name: values.get(name) for name in names}
    out[OVERALL] = values[OVERALL]
    if out[OVERALL] is None and OVERALL not in reasons and not keep:
        reasons[OVERALL] = "no channel left"
    return out, reasons


def _check(name: str, array: np.ndarray | None, width: int, length: int | None) -> np.ndarray:
    a = np.asarray(array, dtype=float)
    if a.ndim != 2 or a.shape[1] != width or (length is not None and a.shape[0] != length):
        want = f"({length if length is not None else 'T'}, {width})"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    return a


def compute_metrics(t: np.ndarray, q_ns: np.ndarray, q_ps: np.ndarray, lam_ns: np.ndarray,
                    lam_ps: np.ndarray, q_ref: np.ndarray | None = None,
                    max_lag: int = MAX_LAG_STEPS,
                    normalise_overall_j1: bool = True, q_ps_true: np.ndarray | None = None,
                    load_onset: float | None = None,
                    cell_names: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """The indices of the module docstring (docs/design.md §3): {"J1", "J2", "J3", "J3_dynamic",
    "reference_error", "reference_error_rms", "reference_error_peak", "J2_true",
    "null_reasons", "signals"}.

    t: (T,) s; q_ns, q_ps: (T, 6) m/rad; lam_ns, lam_ps: (T, n_links) N with the paper's signs
    (lam_ns + lam_ps = 0 at equilibrium); q_ref: (T_ref, 6) or None (then every
    reference_error entry is None); q_ps_true: (T, 6) the true table pose or None (then
    J2_true is None). J1 in steps (int), J2, J3, reference_error in percent (float), the
    reference_error_rms / _peak in m and rad. ``max_lag``: half-width of the J1 search,
    steps; ``normalise_overall_j1``: see :func:`overall_lag_steps`; ``load_onset`` (s): see
    :func:`guarded_nrms` (None: only the floor applies); ``cell_names``: the load cells'
    names, the keys of J3 (``scenario.links.cell_names``; None: "1".."n_links").
    """
    length = len(np.asarray(t))
    q_ns = _check("q_ns", q_ns, len(DOF_NAMES), length)
    q_ps = _check("q_ps", q_ps, len(DOF_NAMES), length)
    cells = tuple(cell_names) if cell_names is not None else tuple(
        str(i + 1) for i in range(np.shape(lam_ns)[1] if np.ndim(lam_ns) == 2 else 0))
    lam_ns = _check("lam_ns", lam_ns, len(cells), length)
    lam_ps = _check("lam_ps", lam_ps, len(cells), length)

    j1: dict[str, int | None] = {name: lag_steps(q_ns[:, c], q_ps[:, c], max_lag)
                                 for c, name in enumerate(DOF_NAMES)}
    j1[OVERALL] = overall_lag_steps(q_ns, q_ps, max_lag, normalise_overall_j1)

    if length:
        dyn_ns = lam_ns - lam_ns[0]
        dyn_ps = lam_ps - lam_ps[0]
    else:
        dyn_ns = dyn_ps = lam_ns
    t_end = float(np.asarray(t)[-1]) if length else None
    nulls: dict[str, dict[str, str]] = {}
    none_pose = {name: None for name in (*DOF_NAMES, OVERALL)}
    none_abs = {name: None for name in (*DOF_NAMES, TRANSLATION, ROTATION)}
    if q_ref is None:
        reference, rms, peak = dict(none_pose), dict(none_abs), dict(none_abs)
        nulls["reference_error"] = {OVERALL: "no monolithic truth (run.compare_reference "
                                             "off, or a plant without one)"}
    else:
        q_ref = _check("q_ref", q_ref, len(DOF_NAMES), None)
        common = min(length, len(q_ref))
        error = q_ns[:common] - q_ref[:common]
        t_common = float(np.asarray(t)[common - 1]) if common else None
        reference, nulls["reference_error"] = guarded_nrms(
            error, q_ref[:common], t_common, load_onset, "the truth q_ref")
        rms, peak = rms_and_peak(error)
    if q_ps_true is None:
        j2_true = dict(none_pose)
        nulls["J2_true"] = {OVERALL: "no true table pose recorded"}
    else:
        q_ps_true = _check("q_ps_true", q_ps_true, len(DOF_NAMES), length)
        j2_true, nulls["J2_true"] = guarded_nrms(q_ns - q_ps_true, q_ns, t_end, load_onset,
                                                 "q_ns")
    return {
        "J1": j1,
        "J2": nrms_percent(q_ns - q_ps, q_ns, DOF_NAMES),
        "J3": nrms_percent(lam_ns + lam_ps, lam_ns, cells),
        "J3_dynamic": nrms_percent(dyn_ns + dyn_ps, dyn_ns, cells),
        "reference_error": reference,
        "reference_error_rms": rms,
        "reference_error_peak": peak,
        "J2_true": j2_true,
        "null_reasons": {k: v for k, v in nulls.items() if v},
        "signals": dict(SIGNALS),
    }


def timing_summary(controller_time_us: np.ndarray,
                   deadline_us: float = DEADLINE_US) -> tuple[dict[str, float | None], int]:
    """({"median", "p99", "max"} in microseconds, number of steps over ``deadline_us``).

    controller_time_us: (T,) the controller's evaluation time of every step.
    """
    times = np.asarray(controller_time_us, dtype=float)
    times = times[np.isfinite(times)]
    if times.size == 0:
        return {"median": None, "p99": None, "max": None}, 0
    summary = {"median": float(np.median(times)), "p99": float(np.percentile(times, 99)),
               "max": float(times.max())}
    return summary, int(np.count_nonzero(times > deadline_us))
