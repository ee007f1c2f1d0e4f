"""The RTHS community's indices (bench/analysis/metrics.py, issue 22) against independent oracles.

Oracles: cases computed by hand (a square traversed clockwise, a scaled or shifted copy of a
sine, a known gain and delay on a sine and a multisine whose spectrum is known in closed
form), numpy's ``corrcoef`` on the overlap of each lag, and the closed-form per-step area of
a lagging sine. Every record holds whole cycles of its sines (2 s at 2048 Hz), so a
discrete Fourier transform has no leakage. Floating-point identities are bounded by a few
ulps of the size of what is rounded (EPS); pytest.approx is given abs=0 where values are small.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from bench import scenarios
from bench.analysis import metrics
from bench.app import runner, sweeps
from bench.config import DOF_NAMES, DT

EPS = np.finfo(float).eps
T = 4096  # 2 s: whole cycles of every frequency below (multiples of 0.5 Hz)
TIME = np.arange(T) * DT
#: A multisine on whole cycles: (frequency Hz, amplitude, phase rad), assumed test values.
MULTISINE = ((1.5, 1.0, 0.3), (4.0, 0.5, 1.1), (9.5, 0.25, 2.0))
NEW_KEYS = ("benchmark_indices", "tracking_indicator", "fei", "sprague_geers",
            "reference_error_unitless")


def _multisine(t: np.ndarray, scale: float = 1.0) -> np.ndarray:
    return scale * sum(a * np.sin(2 * np.pi * f * t + p) for f, a, p in MULTISINE)


def _sine(t: np.ndarray, f: float = 2.0, a: float = 1.0) -> np.ndarray:
    return a * np.sin(2 * np.pi * f * t)


# -- the benchmarks' std NRMS, peak and delay -------------------------------------------------
def test_std_nrms_and_peak_by_hand():
    scale = np.array([1.0, -1.0, 1.0, -1.0])  # mean 0, std 1, peak 1
    error = np.array([0.5, 0.5, -0.5, -0.5])  # mean 0, std 0.5, peak 0.5
    assert metrics.std_nrms_percent(error, scale) == 50.0  # measured: exact
    assert metrics.peak_error_percent(error, scale) == 50.0
    # the mean is removed: a constant offset of the error leaves the std NRMS unchanged
    assert metrics.std_nrms_percent(error + 3.0, scale) == 50.0
    # a scaled copy (measured = 0.7 target): |0.7 - 1| x 100 % for both
    q = _multisine(TIME)
    # measured: 1.1e-14 % (rounding of 0.7 q - q, a few ulps of 30)
    assert metrics.std_nrms_percent(0.7 * q - q, q) == pytest.approx(30.0, rel=8 * EPS)
    assert metrics.peak_error_percent(0.7 * q - q, q) == pytest.approx(30.0, rel=8 * EPS)
    assert metrics.std_nrms_percent(error, np.ones(4)) is None  # a normaliser that never moves
    assert metrics.peak_error_percent(error, np.zeros(4)) is None


def test_pearson_lags_match_corrcoef_on_each_overlap():
    x = _multisine(TIME)
    y = 0.8 * _multisine(TIME - 37 * DT) + 0.3
    lags, r = metrics.pearson_lags(x, y, 300)
    assert lags[0] == -300 and lags[-1] == 300
    for k in (-300, -50, 0, 13, 37, 150, 300):
        a, b = (x[: T - k], y[k:]) if k >= 0 else (x[-k:], y[: T + k])
        # measured: at most 4.4e-16 (cumulative sums against corrcoef's two-pass sums)
        assert r[lags == k][0] == pytest.approx(np.corrcoef(a, b)[0, 1], abs=1e-13)


@pytest.mark.parametrize("steps", [0, 5, 20, 92, -7, 150])
def test_tracking_delay_of_a_delayed_scaled_multisine(steps):
    """measured[i] = 0.8 target[i - d] (evaluated at shifted times, not rolled): the lag of
    the largest correlation coefficient is d, positive when the measured signal lags."""
    target = _multisine(TIME)
    measured = 0.8 * _multisine(TIME - steps * DT)
    assert metrics.benchmark_delay_steps(target, measured) == steps  # measured: exact
    assert metrics.benchmark_delay_steps(target[:3], measured[:3]) is None
    assert metrics.benchmark_delay_steps(np.ones(T), measured) is None  # constant target


# -- the tracking indicator -------------------------------------------------------------------
def test_tracking_indicator_of_a_square_traversed_clockwise_is_its_area():
    """(x, y) = (0,0) -> (0,1) -> (1,1) -> (1,0) -> (0,0): clockwise, area 1. By hand with
    TI(k+1) - TI(k) = (x[k+1] y[k] - x[k] y[k+1]) / 2: 0, 1/2, 1/2, 0."""
    x = np.array([0.0, 0.0, 1.0, 1.0, 0.0])
    y = np.array([0.0, 1.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(metrics.tracking_indicator_series(x, y),
                                  [0.0, 0.0, 0.5, 1.0, 1.0])
    # counter-clockwise (swap the roles) gives minus the area
    assert metrics.tracking_indicator_series(y, x)[-1] == -1.0


@pytest.mark.parametrize("phi", [0.3, -0.3])
def test_tracking_indicator_of_a_lagging_sine_is_negative(phi):
    """x = a sin(w t), y = b sin(w t - phi). Per step of angle h = w dt the trapezoidal
    increment is -(a b / 2) sin(h) sin(phi) exactly (product-to-sum identities), so after
    T - 1 steps TI = -(a b / 2) (T - 1) sin(h) sin(phi); the continuous area of n cycles is
    -n pi a b sin(phi). A lag (phi > 0) gives TI < 0: the source's "damping lost"."""
    a, b, f = 0.01, 0.008, 2.0
    h = 2 * np.pi * f * DT
    x, y = _sine(TIME, f, a), b * np.sin(2 * np.pi * f * TIME - phi)
    ti = metrics.tracking_indicator_series(x, y)[-1]
    exact = -0.5 * a * b * (T - 1) * np.sin(h) * np.sin(phi)
    assert ti == pytest.approx(exact, rel=1e-12)  # measured: 1.8e-15 relative
    cycles = T * DT * f
    continuous = -cycles * np.pi * a * b * np.sin(phi)
    # (T - 1) / T and sin(h) / h: 2.4e-4 and 6e-6 below the continuous area; measured 2.5e-4
    assert ti == pytest.approx(continuous, rel=3e-4)
    assert np.sign(ti) == -np.sign(phi)


def test_tracking_indicator_keeps_the_shape_of_its_input():
    q = np.stack([_sine(TIME, 0.5 * (c + 1)) for c in range(6)], axis=1)
    series = metrics.tracking_indicator_series(q, np.roll(q, 3, axis=0))
    assert series.shape == (T, 6) and np.all(series[0] == 0.0)
    assert metrics.tracking_indicator_series(np.zeros((0, 6)), np.zeros((0, 6))).shape == (0, 6)


# -- FEI ---------------------------------------------------------------------------------------
def test_fei_of_a_known_gain_and_delay_on_a_sine():
    """y = G x(t - tau) on one spectral line f: FEI = G exp(-i 2 pi f tau), f_eq = f, delay tau
    (20 ms, 40.96 steps: not a whole number of steps)."""
    gain, tau, f = 0.8, 0.02, 2.0
    r = metrics.frequency_evaluation_index(_sine(TIME, f), gain * _sine(TIME - tau, f))
    # measured: 1.1e-16, 1.7e-16, 0, 1.4e-14 ms (leakage-free: whole cycles)
    assert r["amplitude"] == pytest.approx(gain, abs=1e-12)
    assert r["phase_rad"] == pytest.approx(-2 * np.pi * f * tau, abs=1e-12)
    assert r["frequency_hz"] == pytest.approx(f, abs=1e-12)
    assert r["delay_ms"] == pytest.approx(1e3 * tau, abs=1e-9)


def test_fei_beyond_ninety_degrees_keeps_its_half_plane():
    """A phase of -2 rad (beyond -pi/2): atan2 keeps it, where the source's atan(imag / real)
    would read -2 + pi = 1.14 rad, a lead."""
    f = 2.0
    tau = 2.0 / (2 * np.pi * f)
    r = metrics.frequency_evaluation_index(_sine(TIME, f), 0.5 * _sine(TIME - tau, f))
    assert r["phase_rad"] == pytest.approx(-2.0, abs=1e-12)  # measured: 2.2e-16
    assert r["delay_ms"] == pytest.approx(1e3 * tau, abs=1e-9)  # measured: 2.8e-14


def test_fei_of_a_known_gain_and_delay_on_a_multisine():
    """Lines of amplitude a_k at f_k weigh a_k^2 (every doubled bin alike, no DC):
    FEI = G sum a_k^2 exp(-i w_k tau) / sum a_k^2, f_eq = sum a_k^2 f_k / sum a_k^2, written
    out here from the multisine's definition, not from an FFT."""
    gain, tau = 0.8, 0.02
    r = metrics.frequency_evaluation_index(_multisine(TIME), _multisine(TIME - tau, gain))
    power = np.array([a * a for _, a, _ in MULTISINE])
    freqs = np.array([f for f, _, _ in MULTISINE])
    fei = gain * np.sum(power * np.exp(-2j * np.pi * freqs * tau)) / power.sum()
    f_eq = float(np.sum(power * freqs) / power.sum())
    # measured: 1.1e-16, 1.7e-16, 4.4e-16 Hz, 1.4e-14 ms
    assert r["amplitude"] == pytest.approx(abs(fei), abs=1e-12)
    assert r["phase_rad"] == pytest.approx(np.angle(fei), abs=1e-12)
    assert r["frequency_hz"] == pytest.approx(f_eq, abs=1e-12)
    assert r["delay_ms"] == pytest.approx(-np.angle(fei) / (2 * np.pi * f_eq) * 1e3, abs=1e-9)
    # The equivalent delay is tau to first order in w tau only: 19.61 ms for 20 ms here
    # (the phases of the lines do not add linearly once w tau reaches 1.2 rad at 9.5 Hz).
    assert 19.0 < r["delay_ms"] < 20.0


# -- Sprague and Geers ------------------------------------------------------------------------
def test_sprague_geers_of_a_scaled_and_a_shifted_copy():
    truth = _sine(TIME, 1.0)
    scaled = metrics.sprague_geers(0.6 * truth, truth)  # an amplitude deficit
    # M = 0.6 - 1; P = arccos(1) / pi = 0. measured: exact (0 ulp) for all three
    assert scaled["M"] == pytest.approx(-0.4, abs=8 * EPS)
    assert scaled["P"] == pytest.approx(0.0, abs=1e-7)  # arccos near 1: sqrt(2 eps) / pi
    assert scaled["C"] == pytest.approx(0.4, abs=1e-7)
    # shifted by tau = 0.1 s on whole cycles of 1 Hz: equal energy (M = 0), cos of the angle
    # between the records = cos(w tau), P = w tau / pi = 0.2
    shifted = metrics.sprague_geers(_sine(TIME - 0.1, 1.0), truth)
    assert shifted["M"] == pytest.approx(0.0, abs=1e-12)  # measured: 0
    assert shifted["P"] == pytest.approx(0.2, abs=1e-12)  # measured: 0
    assert shifted["C"] == pytest.approx(0.2, abs=1e-12)
    assert metrics.sprague_geers(np.zeros(T), truth)["M"] is None


# -- the unit-free aggregate ------------------------------------------------------------------
def test_unitless_aggregate_by_hand():
    out = metrics.unitless_aggregate({"x": 3.0, "y": -4.0, "z": None, "roll": 0.0})
    assert out["overall"] == pytest.approx(math.sqrt(25.0 / 3.0), rel=2 * EPS)
    assert out["worst_dof"] == {"name": "y", "value": -4.0}
    assert metrics.unitless_aggregate({}) == {"overall": None, "worst_dof": None}


def test_the_unit_free_aggregate_sees_an_error_in_z_that_overall_hides():
    """x moves 10 mm with a 0.1 % error, z 0.1 mm with a 40 % amplitude deficit (the paper's
    form in z). The stacked NRMS (m^2 + rad^2) barely sees z, the unit-free one does, and
    Sprague and Geers calls it a magnitude error, not a time shift."""
    q_ref = np.zeros((T, 6))
    q_ref[:, 0] = _sine(TIME, 1.0, 0.01)
    q_ref[:, 2] = _sine(TIME, 2.0, 1e-4)
    q_ns = q_ref.copy()
    q_ns[:, 0] *= 1.001
    q_ns[:, 2] *= 0.6
    lam = np.full((T, 4), 1742.0)
    m = metrics.compute_metrics(TIME, q_ns, q_ns, -lam, lam, q_ref=q_ref)
    scores, _, _ = metrics.community_indices(TIME, q_ns, q_ns, q_ref=q_ref,
                                             per_dof={"reference_error": m["reference_error"]})
    # by hand: overall = 100 sqrt(1e-6 a_x^2 + 0.16 a_z^2) / sqrt(a_x^2 + a_z^2) = 0.100 %
    overall = 100 * math.sqrt(1e-6 * 1e-4 + 0.16 * 1e-8) / math.sqrt(1e-4 + 1e-8)
    assert m["reference_error"]["overall"] == pytest.approx(overall, rel=1e-9)
    unitless = scores["reference_error_unitless"]
    # the DOFs left: x (0.1 %) and z (40 %); y and the rotations never move (below the floor)
    assert unitless["overall"] == pytest.approx(math.sqrt((0.1 ** 2 + 40.0 ** 2) / 2), rel=1e-9)
    assert unitless["worst_dof"]["name"] == "z"
    assert unitless["worst_dof"]["value"] == pytest.approx(40.0, rel=1e-9)
    sg_z = scores["sprague_geers"]["z"]
    assert sg_z["M"] == pytest.approx(-0.4, rel=1e-9) and sg_z["P"] < 1e-6
    assert scores["sprague_geers"]["worst_dof"]["name"] == "z"
    assert scores["benchmark_indices"]["truth"]["nrms_std"]["z"] == pytest.approx(40.0, rel=1e-9)


# -- the whole set on records ------------------------------------------------------------------
def _records():
    q_ns = np.stack([_multisine(TIME, 0.01 * (c + 1)) for c in range(6)], axis=1)
    steps = np.array([90, 95, 100, 80, 85, -4])
    q_ps = np.stack([0.9 * _multisine(TIME - steps[c] * DT, 0.01 * (c + 1)) for c in range(6)],
                    axis=1)
    return q_ns, q_ps, steps


def test_community_indices_per_dof_and_their_aggregates():
    q_ns, q_ps, steps = _records()
    q_ref = 1.05 * q_ns
    scores, nulls, ti = metrics.community_indices(TIME, q_ns, q_ps, q_ref=q_ref, load_onset=0.5)
    assert nulls == {} and ti.shape == (T, 6)
    delay = scores["benchmark_indices"]["tracking"]["delay_ms"]
    for c, name in enumerate(DOF_NAMES):
        assert delay[name] == pytest.approx(steps[c] * DT * 1e3, abs=1e-9)  # measured: exact
        assert scores["tracking_indicator"][name] == ti[-1, c]
        assert (scores["tracking_indicator"][name] < 0) == (steps[c] > 0)  # lag: damping lost
        # the truth is 1.05 q_ns: std NRMS and peak of q_ns against it are 100 (1/1.05 - 1)
        truth = scores["benchmark_indices"]["truth"]
        assert truth["nrms_std"][name] == pytest.approx(100 / 21, rel=1e-12)
        assert truth["peak"][name] == pytest.approx(100 / 21, rel=1e-12)
        assert scores["sprague_geers"][name]["M"] == pytest.approx(1 / 1.05 - 1, rel=1e-12)
        fei = scores["fei"][name]
        assert fei["amplitude"] < 0.9 + 1e-12 and np.sign(fei["delay_ms"]) == np.sign(steps[c])
    assert delay["worst_dof"] == {"name": "z", "value": pytest.approx(100 * DT * 1e3)}
    assert delay["overall"] == pytest.approx(
        math.sqrt(np.mean((steps * DT * 1e3) ** 2)), rel=1e-12)
    assert set(scores["sprague_geers"]["overall"]) == {"M", "P", "C"}
    json.dumps(scores, allow_nan=False)  # plain, finite JSON


def test_undefined_indices_are_null_with_a_reason():
    q_ns, q_ps, _ = _records()
    early, nulls, _ = metrics.community_indices(TIME, q_ns, q_ps, q_ref=q_ns,
                                                load_onset=TIME[-1] + DT)
    assert all(v is None for k, v in early["benchmark_indices"]["tracking"]["nrms_std"].items())
    assert early["fei"]["x"]["delay_ms"] is None and early["sprague_geers"]["x"]["C"] is None
    assert "before the load acts" in nulls["benchmark_indices.truth"]["overall"]
    assert early["tracking_indicator"]["x"] is not None  # an area, not a ratio
    no_truth, nulls, _ = metrics.community_indices(TIME, q_ns, q_ps)
    assert no_truth["benchmark_indices"]["truth"]["peak"]["overall"] is None
    assert "no monolithic truth" in nulls["sprague_geers"]["overall"]
    for n in (0, 1, 3):  # an aborted run's stub: nothing raises, nothing is made up
        short, _, ti = metrics.community_indices(TIME[:n], q_ns[:n], q_ps[:n], q_ref=q_ns[:n])
        assert ti.shape == (n, 6)
        assert short["benchmark_indices"]["tracking"]["delay_ms"]["overall"] is None
        assert short["fei"]["z"]["amplitude"] is None


# -- the league ranks by the unit-free aggregate -----------------------------------------------
def test_the_league_ranks_by_the_unit_free_reference_error(tmp_path):
    """Two coordinators whose order by the stacked reference error (m^2 + rad^2) and by the
    unit-free one differ: the league follows the unit-free one and says so."""
    sweep = sweeps.coordinators_sweep(1.0, variants=["default"],
                                      kinds=["regulation", "horiuchi"])
    values = {"regulation": (1.0, 30.0), "horiuchi": (2.0, 3.0)}  # (overall, unit-free)
    rows = []
    for case in sweep.cases:
        kind = case.overrides["controller.kind"]
        overall, unitless = values[kind]
        rows.append({"id": case.id, "label": case.label, "controller.kind": kind,
                     "controller.backend": "closed_form", "status": "completed",
                     "stable": True, "error": "", "reference_error_null": "",
                     **{c: 0.5 for _, _, c, _, _ in sweeps.METRIC_COLUMNS},
                     "reference_error": overall, "reference_error_unitless": unitless,
                     "reference_error_worst_dof": "z",
                     "reference_error_worst_dof_value": unitless * 1.4})
    text = sweeps.format_markdown(sweep, rows)
    assert "ranked by the unit-free reference error" in text
    assert "| 1 | horiuchi |" in text and "| 2 | regulation/closed_form |" in text
    sweeps.write_summary(sweep, rows, tmp_path)
    with open(tmp_path / "summary.csv") as handle:
        table = list(csv.DictReader(handle))
    assert [r["controller.kind"] for r in table] == ["horiuchi", "regulation"]
    assert [r["rank"] for r in table] == ["1", "2"]
    assert {r["ranked_by"] for r in table} == {"reference_error_unitless"}
    assert {"reference_error", "reference_error_rms_translation_m", "bench_tracking_nrms_std",
            "bench_truth_peak_worst", "fei_delay_ms_worst", "sprague_geers_C",
            "tracking_indicator_min_translation_m2"} <= set(table[0])


# -- end to end --------------------------------------------------------------------------------
def _finite_leaves(value) -> list[float]:
    if isinstance(value, dict):
        return [x for v in value.values() for x in _finite_leaves(v)]
    if isinstance(value, str):
        return []
    assert value is not None and math.isfinite(value), value
    return [value]


def test_a_short_ideal_run_reports_every_new_index(tmp_path):
    """~1 s on the ideal plant with the load pulse at 0.5 s: every new key in metrics.json,
    every value finite; the tracking indicator's series in timeseries.npz and its figure."""
    scenario = scenarios.load("ideal", ["run.duration=1.0", "ns.pulse_center=0.5",
                                        "ns.pulse_width=0.1"])
    runner.execute(scenario, tmp_path / "run", parallel_truth=False, parallel_plots=False)
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["status"] == "completed"
    for key in (*NEW_KEYS, "J2_unitless", "J2_true_unitless"):
        assert key in saved and key in saved["signals"], key
        assert _finite_leaves(saved[key]), key
    assert set(saved["fei"]) >= set(DOF_NAMES)
    assert set(saved["fei"]["x"]) == {"amplitude", "phase_rad", "frequency_hz", "delay_ms"}
    assert set(saved["sprague_geers"]["z"]) == {"M", "P", "C"}
    assert set(saved["reference_error_unitless"]) == {"overall", "worst_dof"}
    with np.load(tmp_path / "run" / "timeseries.npz") as data:
        ti = data["tracking_indicator"]
        assert ti.shape == data["q_ns"].shape
        assert list(ti[-1]) == [saved["tracking_indicator"][n] for n in DOF_NAMES]
    assert (tmp_path / "run" / "tracking_indicator.png").stat().st_size > 5000


def test_an_aborted_run_and_a_monolithic_run_still_score(tmp_path):
    aborted = runner.execute(scenarios.load("ideal", [
        "run.duration=1.0", "ns.pulse_center=0.5", "ns.pulse_width=0.1",
        "interlocks.max_displacement=1e-5"]), plots=False, parallel_truth=False)
    assert aborted["status"].startswith("aborted")
    assert all(key in aborted for key in NEW_KEYS)
    monolithic = runner.execute(scenarios.load("reference", ["run.duration=0.2"]), plots=False)
    assert all(key in monolithic for key in NEW_KEYS)
    assert monolithic["fei"]["x"]["amplitude"] is None
    assert "no PS" in monolithic["null_reasons"]["benchmark_indices.tracking"]["overall"]
