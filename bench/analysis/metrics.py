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

The RTHS community's indices (:func:`community_indices`; each function's docstring
gives its formula, its source and where we differ from it): the vRTHS / maRTHS benchmarks'
std NRMS, peak error and tracking delay (:func:`std_nrms_percent`,
:func:`peak_error_percent`, :func:`benchmark_delay_steps`), the tracking indicator of Mercan
and Ricles (:func:`tracking_indicator_series`), the frequency evaluation index of Guo et al.
(:func:`frequency_evaluation_index`), the magnitude and phase errors of Sprague and Geers
(:func:`sprague_geers`), and unit-free aggregates that weigh each DOF equally
(:func:`unitless_aggregate`), beside the stacked "overall" values above, which add m^2 and
rad^2.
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


# -- the RTHS community's indices ---------------------------------------------------------------
#: Which signals the community's indices compare (merged into metrics.json "signals").
COMMUNITY_SIGNALS = {
    "benchmark_indices": "tracking: measured q_ps (noisy, filtered) against q_ns, std NRMS and "
                         "peak in %, delay in ms (vRTHS J1-J3, maRTHS J1-J3); truth: q_ns "
                         "against q_ref, std NRMS and peak in % (vRTHS J4-J9, maRTHS J7-J10)",
    "tracking_indicator": "q_ns (target) and measured q_ps (noisy, filtered): the area "
                          "enclosed in the (q_ns, q_ps) plane, Mercan and Ricles (2007), m^2 "
                          "(x, y, z) and rad^2; negative: q_ps lags (damping lost)",
    "fei": "q_ns (input) to measured q_ps (output): frequency evaluation index of Guo et al. "
           "(2014), amplitude, phase, equivalent frequency, delay",
    "sprague_geers": "q_ns against q_ref, the monolithic truth: magnitude M, phase P and "
                     "comprehensive C error of Sprague and Geers",
    "reference_error_unitless": "the per-DOF reference_error (q_ns vs q_ref, %): RMS over the "
                                "DOFs, each weighed equally, and the worst DOF",
    "J2_unitless": "the per-DOF J2 (q_ns vs measured q_ps, %): RMS over the DOFs, each weighed "
                   "equally, and the worst DOF",
    "J2_true_unitless": "the per-DOF J2_true (q_ns vs true q_ps_true, %): RMS over the DOFs, "
                        "each weighed equally, and the worst DOF",
}
WORST_DOF = "worst_dof"


def unitless_aggregate(per_dof: dict[str, float | None],
                       names: tuple[str, ...] = DOF_NAMES) -> dict[str, Any]:
    """{"overall": sqrt(mean_i v_i^2), "worst_dof": {"name", "value"}} of the DOFs in
    ``names`` that have a value (None entries are left out).

    Meant for per-DOF indices without a unit (percent, ratios) or with one unit for every DOF
    (ms): each DOF weighs the same, where an NRMS of the stacked record ("overall" of J2 and
    reference_error) adds m^2 and rad^2 and is dominated by the largest channels. The worst
    DOF is the one of largest |value| (its value keeps its sign). Both None without a value.
    """
    values = {n: float(per_dof[n]) for n in names
              if per_dof.get(n) is not None and np.isfinite(per_dof[n])}
    if not values:
        return {OVERALL: None, WORST_DOF: None}
    array = np.array(list(values.values()))
    worst = max(values, key=lambda n: abs(values[n]))
    return {OVERALL: float(np.sqrt(np.mean(array ** 2))),
            WORST_DOF: {"name": worst, "value": values[worst]}}


def std_nrms_percent(error: np.ndarray, scale: np.ndarray) -> float | None:
    """100 std(error) / std(scale) of one channel (T,), the benchmarks' NRMS with the mean
    removed; None when std(scale) is 0 or the data are not finite.

    Silva et al. (2020), vRTHS benchmark J2, J4, J6, J7 (lihongweiseu/RTHS_benchmark_SMC,
    ``F4_evaluation.m``: ``std(x - Num_resp) / std(Num_resp)``) and Condori Uribe et al.
    (2023), maRTHS J2, J5, J7, J8 (FermandoisLab/maRTHS-bmk-RoDeAC,
    ``Support_files/S5_Evaluation.m``). MATLAB's ``std`` divides by T - 1 in numerator and
    denominator alike: the ratio is the same as with T.
    """
    error, scale = np.asarray(error, dtype=float), np.asarray(scale, dtype=float)
    if len(scale) < 2 or not _usable(error, scale):
        return None
    den = float(np.std(scale))
    return 100.0 * float(np.std(error)) / den if den > 0.0 else None


def peak_error_percent(error: np.ndarray, scale: np.ndarray) -> float | None:
    """100 max|error| / max|scale| of one channel (T,), the benchmarks' normalized peak error
    (vRTHS J3, J5, J8, J9; maRTHS J3, J6, J9, J10; same files as :func:`std_nrms_percent`);
    None when max|scale| is 0, the record is empty or not finite."""
    error, scale = np.asarray(error, dtype=float), np.asarray(scale, dtype=float)
    if len(scale) == 0 or not _usable(error, scale):
        return None
    den = float(np.max(np.abs(scale)))
    return 100.0 * float(np.max(np.abs(error))) / den if den > 0.0 else None


def pearson_lags(target: np.ndarray, measured: np.ndarray,
                 max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Lags k (K,) and the correlation coefficient of target[i] with measured[i + k] over the
    overlap of each lag (the mean and spread of the overlapping parts removed, as MATLAB's
    ``corr`` of the vRTHS benchmark's ``F4_evaluation.m``). |k| <= min(max_lag, T // 2), so
    that every overlap keeps half the record. A lag whose overlap is constant gives NaN.

    O(T log T): the lagged products through one FFT correlation, the overlaps' sums and sums
    of squares from cumulative sums. Both signals lose their record mean first (the
    coefficient does not change; the cumulative sums lose less to rounding).
    """
    x = np.asarray(target, dtype=float)
    y = np.asarray(measured, dtype=float)
    n = len(x)
    x = x - x.mean()
    y = y - y.mean()
    limit = int(min(max_lag, n // 2))
    full = signal.correlate(y, x, mode="full")  # full[j] = sum_i x[i] y[i + lag_j]
    all_lags = signal.correlation_lags(n, n, mode="full")
    keep = np.abs(all_lags) <= limit
    lags, sxy = all_lags[keep], full[keep]
    cx = np.concatenate(([0.0], np.cumsum(x)))
    cxx = np.concatenate(([0.0], np.cumsum(x * x)))
    cy = np.concatenate(([0.0], np.cumsum(y)))
    cyy = np.concatenate(([0.0], np.cumsum(y * y)))
    x0 = np.maximum(0, -lags)  # x[x0:x1] pairs with y[y0:y1]
    x1 = np.minimum(n, n - lags)
    y0, y1 = x0 + lags, x1 + lags
    m = (x1 - x0).astype(float)
    sx, sy = cx[x1] - cx[x0], cy[y1] - cy[y0]
    vx = (cxx[x1] - cxx[x0]) - sx * sx / m
    vy = (cyy[y1] - cyy[y0]) - sy * sy / m
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (sxy - sx * sy / m) / np.sqrt(vx * vy)
    r[~((vx > 0) & (vy > 0))] = np.nan
    return lags, r


def benchmark_delay_steps(target: np.ndarray, measured: np.ndarray,
                          max_lag: int = MAX_LAG_STEPS) -> int | None:
    """The tracking delay of one channel (T,), in control steps: the lag k maximising the
    correlation coefficient of target[i] and measured[i + k] (:func:`pearson_lags`).
    **Positive when measured lags target** (measured[i] = target[i - d] gives d), as vRTHS
    J1. Ties go to the lag nearest zero. None for a record shorter than 4 samples, data
    that are not finite or a channel without a defined coefficient at any lag.

    Silva et al. (2020) vRTHS J1 (``F4_evaluation.m``: ``corr(x(jj:end), Num_resp(1:end-jj+1))``
    for jj = 1..50, delay (I - 1) dt) and maRTHS J1 (``S5_Evaluation.m``: MATLAB's
    ``finddelay``, the raw normalised cross-correlation over every lag). We follow vRTHS's
    coefficient, but search k in [-max_lag, max_lag] (300 steps, 146 ms: the delays here are
    ~45 ms, beyond vRTHS's 49 steps of 1/4096 s = 12 ms), and negative lags too, so that an
    over-compensating coordinator (the PS ahead of the NS) reads as a negative delay
    instead of 0.
    """
    x, y = np.asarray(target, dtype=float), np.asarray(measured, dtype=float)
    if len(x) < 4 or not _usable(x, y):
        return None
    lags, r = pearson_lags(x, y, max_lag)
    if not np.any(np.isfinite(r)):
        return None
    return _argmax_nearest_zero(lags, np.where(np.isfinite(r), r, -np.inf))


def tracking_indicator_series(target: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """The tracking indicator TI over time, (T, C) for (T, C) records (or (T,) for (T,)),
    in the unit of target x measured (m^2 for x, y, z; rad^2 for roll, pitch, yaw).

    Mercan and Ricles (2007, Earthquake Engng Struct. Dyn. 36, 1523-1543), as coded in
    OpenFresco (aschellenberg74/OpenFresco, ``EXAMPLES/OneBayFrame/ControlSystem/
    plotOutputSimulink.m``) with x = target, y = measured::

        A(k)  = sum_{i<k} (y[i+1] + y[i]) / 2 (x[i+1] - x[i])      (trapezoidal int y dx)
        TA(k) = sum_{i<k} (x[i+1] + x[i]) / 2 (y[i+1] - y[i])      (trapezoidal int x dy)
        TI(k) = (A(k) - TA(k)) / 2,   TI(0) = 0

    that is minus the signed (counter-clockwise positive) area swept in the (x, y) plane.
    Sign: **negative when measured lags target** (x = a sin wt, y = a sin(wt - phi) gives
    -pi a^2 sin(phi) per cycle): a lag acts as negative damping, the test loses damping;
    positive when measured leads (over-compensation adds damping). OpenFresco samples only
    the steps where a new target is reached; here every control step is one.
    """
    x = np.asarray(target, dtype=float)
    y = np.asarray(measured, dtype=float)
    out = np.zeros(x.shape)
    if len(x) < 2:
        return out
    a = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x, axis=0), axis=0)
    ta = np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(y, axis=0), axis=0)
    out[1:] = 0.5 * (a - ta)
    return out


def frequency_evaluation_index(target: np.ndarray, measured: np.ndarray,
                               rate_hz: float = 1.0 / DT) -> dict[str, float | None]:
    """{"amplitude", "phase_rad", "frequency_hz", "delay_ms"} of one channel (T,): the
    frequency evaluation index (FEI) of Guo, Chen, Xu and Sanchez (2014, Smart Mater. Struct.
    23, 045042), as coded in FermandoisLab/RobustAMBCvRTHS, ``2. AMB_NonLinear/
    Freq_Resp_Tong.m``. With I_k, O_k the one-sided FFTs of target (input) and measured
    (output), bins k = 0 .. ceil(T/2) - 1, every bin but the first and the last doubled::

        FEI  = sum_k O_k |I_k|^2 / I_k / sum_k |I_k|^2  (= sum O_k conj(I_k) / sum |I_k|^2)
        f_eq = sum_k f_k |I_k|^2 / sum_k |I_k|^2
        amplitude = |FEI|,  phase = arg FEI,  delay = -phase / (2 pi f_eq)

    (a pure gain G and delay tau on a sine of frequency f: amplitude G, phase -2 pi f tau,
    f_eq = f, delay tau). Where we differ: O_k conj(I_k) instead of O_k |I_k|^2 / I_k (the
    same number, without the NaN of a bin where I_k = 0), and the phase by atan2 in
    (-pi, pi] instead of ``atan(imag / real)``, which folds phases beyond +-90 degrees (a
    real part < 0) onto the wrong half-plane. All None for fewer than 4 samples, data that
    are not finite or a target without spectrum; delay None when f_eq = 0.
    """
    x, y = np.asarray(target, dtype=float), np.asarray(measured, dtype=float)
    none = {"amplitude": None, "phase_rad": None, "frequency_hz": None, "delay_ms": None}
    n = len(x)
    if n < 4 or not _usable(x, y):
        return none
    bins = -(-n // 2)  # ceil(T / 2), as the source
    spec_in = np.fft.fft(x)[:bins]
    spec_out = np.fft.fft(y)[:bins]
    spec_in[1:-1] *= 2.0
    spec_out[1:-1] *= 2.0
    freqs = rate_hz * np.arange(bins) / n
    power = np.abs(spec_in) ** 2
    total = float(power.sum())
    if not total > 0.0:
        return none
    fei = complex(np.sum(spec_out * np.conj(spec_in)) / total)
    f_eq = float(np.sum(power * freqs) / total)
    phase = float(np.arctan2(fei.imag, fei.real))
    delay = -phase / (2.0 * np.pi * f_eq) * 1e3 if f_eq > 0.0 else None
    return {"amplitude": abs(fei), "phase_rad": phase, "frequency_hz": f_eq, "delay_ms": delay}


def sprague_geers(computed: np.ndarray, measured: np.ndarray) -> dict[str, float | None]:
    """{"M", "P", "C"} of one channel (T,): the magnitude, phase and comprehensive error of
    Sprague and Geers (Int. J. Numer. Meth. Engng 60 (2004) 2467-2499; the form compared in
    Schwer, Engineering with Computers 23 (2007) 295-309), of a ``computed`` response against
    a ``measured`` (trusted) one, here q_ns against the monolithic truth q_ref::

        psi_cc = int c^2 dt,  psi_mm = int m^2 dt,  psi_cm = int c m dt
        M = sqrt(psi_cc / psi_mm) - 1
        P = arccos(psi_cm / sqrt(psi_cc psi_mm)) / pi
        C = sqrt(M^2 + P^2)

    The integrals are sums over the samples (the step cancels in every ratio). M is signed
    (< 0 an amplitude deficit, c = s m gives M = s - 1 and P = 0) and blind to a time shift;
    P in [0, 1] is blind to a scale (a shift tau of a sine of angular frequency w, whole
    cycles: P = w tau / pi for w tau <= pi). The cosine is clipped to [-1, 1] against
    rounding. All None when either record has no energy, is empty or not finite.
    """
    c, m = np.asarray(computed, dtype=float), np.asarray(measured, dtype=float)
    none = {"M": None, "P": None, "C": None}
    if len(m) == 0 or not _usable(c, m):
        return none
    psi_cc, psi_mm, psi_cm = float(np.dot(c, c)), float(np.dot(m, m)), float(np.dot(c, m))
    if not (psi_cc > 0.0 and psi_mm > 0.0):
        return none
    mag = float(np.sqrt(psi_cc / psi_mm) - 1.0)
    phase = float(np.arccos(np.clip(psi_cm / np.sqrt(psi_cc * psi_mm), -1.0, 1.0)) / np.pi)
    return {"M": mag, "P": phase, "C": float(np.hypot(mag, phase))}


def _defined_channels(scale: np.ndarray, t_end: float | None, load_onset: float | None,
                      what: str, floor: float = NORMALISING_FLOOR
                      ) -> tuple[list[int], dict[str, str]]:
    """The DOFs whose normalising signal ``scale`` (T, 6) has a std >= ``floor`` over a record
    that reaches ``load_onset``, and the reasons of the others (as :func:`guarded_nrms`)."""
    if load_onset is not None and (t_end is None or t_end < load_onset):
        stop = "before the first step" if t_end is None else f"at t = {t_end:.4g} s"
        reason = f"the run stopped {stop}, before the load acts (t = {load_onset:g} s)"
        return [], {OVERALL: reason}
    if len(scale) < 4:
        return [], {OVERALL: f"{len(scale)} samples, fewer than 4"}
    keep, reasons = [], {}
    for c, name in enumerate(DOF_NAMES):
        spread = float(np.std(scale[:, c]))
        if spread >= floor:
            keep.append(c)
        else:
            reasons[name] = (f"the std of {what} over the completed steps, {spread:.3g} "
                             f"{_dof_unit(name)}, is below the floor {floor:g}")
    return keep, reasons


def _per_dof(keep: list[int], value) -> dict[str, Any]:
    return {name: (value(c) if c in keep else None) for c, name in enumerate(DOF_NAMES)}


def _with_aggregate(per_dof: dict[str, Any]) -> dict[str, Any]:
    return {**per_dof, **unitless_aggregate(per_dof)}


def community_indices(t: np.ndarray, q_ns: np.ndarray, q_ps: np.ndarray | None,
                      q_ref: np.ndarray | None = None, load_onset: float | None = None,
                      per_dof: dict[str, dict[str, float | None]] | None = None,
                      max_lag: int = MAX_LAG_STEPS, dt: float = DT
                      ) -> tuple[dict[str, Any], dict[str, dict[str, str]], np.ndarray | None]:
    """The RTHS community's indices of a run (docs/design.md §3), per DOF:
    (scores, null reasons, the tracking indicator over time (T, 6), None without q_ps).

    t: (T,) s; q_ns, q_ps (measured): (T, 6), q_ps None for a monolithic run (the tracking
    indices then None); q_ref: (T_ref, 6) the monolithic truth or None (the truth's indices
    then None), compared over the samples both records have;
    ``per_dof``: {index: {DOF: percent}} of the existing indices to aggregate without units
    (``reference_error``, ``J2``, ``J2_true``), each giving ``<index>_unitless``.

    scores:
    - ``benchmark_indices``: {"tracking": {"nrms_std", "peak", "delay_ms"}, "truth":
      {"nrms_std", "peak"}}, each per DOF (:func:`std_nrms_percent`,
      :func:`peak_error_percent`, :func:`benchmark_delay_steps` x dt in ms) with "overall"
      and "worst_dof" (:func:`unitless_aggregate`); tracking: q_ps against q_ns, truth: q_ns
      against q_ref.
    - ``tracking_indicator``: per DOF, the final value of :func:`tracking_indicator_series`
      (q_ns target, q_ps measured), m^2 / rad^2.
    - ``fei``: per DOF, :func:`frequency_evaluation_index` of q_ns (input) to q_ps (output).
    - ``sprague_geers``: per DOF, :func:`sprague_geers` of q_ns against q_ref; "overall"
      {"M", "P", "C"} the RMS over the DOFs of each, "worst_dof" by C.
    - ``<index>_unitless`` for each index of ``per_dof``.

    A percentage or ratio whose normaliser has not moved is None, with the reason: the
    record stops before ``load_onset`` (s), or the std of the normaliser (q_ns for tracking
    and FEI, q_ref for the truth) is below :data:`NORMALISING_FLOOR`. The tracking indicator
    is an area, not a ratio: defined for any finite record of 2 samples or more. Cost
    O(T log T) per DOF.
    """
    length = len(np.asarray(t))
    q_ns = _check("q_ns", q_ns, len(DOF_NAMES), length)
    t_end = float(np.asarray(t)[-1]) if length else None
    nulls: dict[str, dict[str, str]] = {}
    monolithic = q_ps is None
    if monolithic:  # nothing tracks
        keep, nulls["benchmark_indices.tracking"] = [], {OVERALL: "no PS (a monolithic run)"}
        q_ps = np.full_like(q_ns, np.nan)
    else:
        q_ps = _check("q_ps", q_ps, len(DOF_NAMES), length)
        keep, nulls["benchmark_indices.tracking"] = _defined_channels(q_ns, t_end, load_onset,
                                                                      "q_ns")
    error = q_ps - q_ns

    def delay_ms(c: int) -> float | None:
        lag = benchmark_delay_steps(q_ns[:, c], q_ps[:, c], max_lag)
        return None if lag is None else lag * dt * 1e3

    tracking = {
        "nrms_std": _with_aggregate(_per_dof(keep, lambda c: std_nrms_percent(error[:, c],
                                                                               q_ns[:, c]))),
        "peak": _with_aggregate(_per_dof(keep, lambda c: peak_error_percent(error[:, c],
                                                                            q_ns[:, c]))),
        "delay_ms": _with_aggregate(_per_dof(keep, delay_ms)),
    }
    none_fei = frequency_evaluation_index(np.zeros(0), np.zeros(0))
    fei = {name: (frequency_evaluation_index(q_ns[:, c], q_ps[:, c], 1.0 / dt) if c in keep
                  else dict(none_fei)) for c, name in enumerate(DOF_NAMES)}
    nulls["fei"] = dict(nulls["benchmark_indices.tracking"])

    finite = length >= 2 and _usable(q_ns, q_ps)
    ti_series = (tracking_indicator_series(q_ns, q_ps) if finite
                 else np.zeros((length, len(DOF_NAMES))))
    ti = {name: (float(ti_series[-1, c]) if finite else None)
          for c, name in enumerate(DOF_NAMES)}
    if not finite:
        nulls["tracking_indicator"] = {OVERALL: nulls["benchmark_indices.tracking"].get(
            OVERALL, "fewer than 2 samples, or data not finite")}

    none_sg = {"M": None, "P": None, "C": None}
    if q_ref is None:
        truth = {"nrms_std": _with_aggregate(_per_dof([], None)),
                 "peak": _with_aggregate(_per_dof([], None))}
        sg: dict[str, Any] = {name: dict(none_sg) for name in DOF_NAMES}
        nulls["benchmark_indices.truth"] = {OVERALL: "no monolithic truth (run.compare_reference "
                                                     "off, or a plant without one)"}
    else:
        q_ref = _check("q_ref", q_ref, len(DOF_NAMES), None)
        common = min(length, len(q_ref))
        ref, ns = q_ref[:common], q_ns[:common]
        t_common = float(np.asarray(t)[common - 1]) if common else None
        keep_ref, nulls["benchmark_indices.truth"] = _defined_channels(
            ref, t_common, load_onset, "the truth q_ref")
        truth = {
            "nrms_std": _with_aggregate(_per_dof(keep_ref, lambda c: std_nrms_percent(
                ns[:, c] - ref[:, c], ref[:, c]))),
            "peak": _with_aggregate(_per_dof(keep_ref, lambda c: peak_error_percent(
                ns[:, c] - ref[:, c], ref[:, c]))),
        }
        sg = {name: (sprague_geers(ns[:, c], ref[:, c]) if c in keep_ref else dict(none_sg))
              for c, name in enumerate(DOF_NAMES)}
    nulls["sprague_geers"] = dict(nulls["benchmark_indices.truth"])
    sg[OVERALL] = {k: unitless_aggregate({n: sg[n][k] for n in DOF_NAMES})[OVERALL]
                   for k in ("M", "P", "C")}
    sg[WORST_DOF] = unitless_aggregate({n: sg[n]["C"] for n in DOF_NAMES})[WORST_DOF]

    scores: dict[str, Any] = {
        "benchmark_indices": {"tracking": tracking, "truth": truth},
        "tracking_indicator": ti,
        "fei": fei,
        "sprague_geers": sg,
    }
    for index, values in (per_dof or {}).items():
        scores[f"{index}_unitless"] = unitless_aggregate(values or {})
    return scores, {k: v for k, v in nulls.items() if v}, (None if monolithic else ti_series)
