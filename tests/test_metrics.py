"""Error indices J1-J3 (paper eqs (36)-(38)) on hand-computed and constructed cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.analysis.metrics import (DEADLINE_US, MAX_LAG_STEPS, compute_metrics, cross_correlation,
                                    lag_steps, overall_lag_steps, timing_summary)
from bench.config import CELL_NAMES, DOF_NAMES, DT

T = 4096
CHANNELS_Q = (*DOF_NAMES, "overall")
CHANNELS_LAM = (*CELL_NAMES, "overall")


def _smooth(seed: int, n: int = T, width: int = 6) -> np.ndarray:
    """A smooth random record (n, width), zero outside its middle half (a Hann window),
    so that shifts up to n / 4 lose nothing at the ends."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    out = np.zeros((n, width))
    i = np.arange(n)
    inside = (i >= n // 4) & (i < 3 * n // 4)
    window = np.where(inside, np.sin(np.pi * (i - n // 4) / (n // 2)) ** 2, 0.0)
    for c in range(width):
        for _ in range(3):
            f, phase, amp = rng.uniform(0.3, 3.0), rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1)
            out[:, c] += amp * np.sin(2 * np.pi * f * t + phase)
        out[:, c] *= window
    return out


def _delayed(signal: np.ndarray, d: int) -> np.ndarray:
    """q_PS[i] = q_NS[i - d] (zero outside the record): the PS lags by d steps."""
    out = np.zeros_like(signal)
    if d >= 0:
        out[d:] = signal[: len(signal) - d]
    else:
        out[:d] = signal[-d:]
    return out


def _lam(n: int = T) -> tuple[np.ndarray, np.ndarray]:
    lam_ps = 1742.0 + 100.0 * _smooth(5, n, 4)
    return -lam_ps, lam_ps.copy()


def test_keys_are_the_contract():
    q = _smooth(0)
    lam_ns, lam_ps = _lam()
    m = compute_metrics(np.arange(T) * DT, q, q, lam_ns, lam_ps)
    assert set(m) == {"J1", "J2", "J3", "J3_dynamic", "reference_error", "reference_error_rms",
                      "reference_error_peak", "J2_true", "null_reasons", "signals"}
    for key in ("J1", "J2", "reference_error", "J2_true"):
        assert tuple(m[key]) == CHANNELS_Q
    for key in ("J3", "J3_dynamic"):
        assert tuple(m[key]) == CHANNELS_LAM
    assert all(v is None for v in m["reference_error"].values())
    assert all(isinstance(v, int) for v in m["J1"].values())
    json.dumps(m, allow_nan=False)  # plain, strict JSON data


def test_cross_correlation_equals_the_sum_by_hand():
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal(40), rng.standard_normal(40)
    lags, r = cross_correlation(a, b, 7)
    assert list(lags) == list(range(-7, 8))
    for k, value in zip(lags, r):
        by_hand = sum(a[i] * b[i + k] for i in range(40) if 0 <= i + k < 40)
        # a few ulps of the |R| ~ 6 scale (R itself can be near 0, so an absolute bound)
        assert value == pytest.approx(by_hand, rel=0, abs=8e-15)  # measured: 1.8e-15


def test_j1_small_case_by_hand():
    # NS pulse at i = 2..3, PS the same pulse two steps later: R(k) = sum ns[i] ps[i + k]
    # is 1*1 + 2*2 = 5 at k = 2, 2 at k = 1 and 3, 0 elsewhere -> J1 = +2 (PS lags).
    ns = np.array([0, 0, 1, 2, 0, 0, 0, 0], float)
    ps = np.array([0, 0, 0, 0, 1, 2, 0, 0], float)
    lags, r = cross_correlation(ns, ps, 3)
    np.testing.assert_allclose(r, [0, 0, 0, 0, 2, 5, 2], rtol=0, atol=1e-14)  # measured: 0.0
    assert lag_steps(ns, ps, 3) == 2
    assert lag_steps(ps, ns, 3) == -2


@pytest.mark.parametrize("d", [-120, -17, -1, 0, 1, 5, 92, 300])
def test_j1_recovers_a_pure_shift_with_its_sign(d):
    q_ns = _smooth(2)
    q_ps = _delayed(q_ns, d)
    for c in range(6):
        assert lag_steps(q_ns[:, c], q_ps[:, c]) == d
    assert overall_lag_steps(q_ns, q_ps) == d


@settings(max_examples=20, deadline=None)
@given(st.integers(-MAX_LAG_STEPS, MAX_LAG_STEPS), st.integers(0, 1000))
def test_j1_shift_property(d, seed):
    q_ns = _smooth(seed, 2048, 1)[:, 0]
    assert lag_steps(q_ns, _delayed(q_ns, d)) == d


def test_j1_constant_channel_is_zero_and_window_is_respected():
    q_ns = _smooth(3)
    q_ns[:, 2] = 0.0
    q_ns[:, 5] = 0.1  # constant yaw on both sides
    q_ps = _delayed(q_ns, 40)
    q_ps[:, 5] = 0.1
    m = compute_metrics(np.arange(T) * DT, q_ns, q_ps, *_lam())
    assert m["J1"]["z"] == 0 and m["J1"]["yaw"] == 0
    assert m["J1"]["x"] == 40 and m["J1"]["overall"] == 40
    # a shift beyond the window is not found; J1 stays inside it
    assert abs(lag_steps(q_ns[:, 0], _delayed(q_ns, 40)[:, 0], max_lag=10)) <= 10


@pytest.mark.parametrize("seed", [2, 4])
def test_overall_j1_weighs_channels_alike_whatever_their_units(seed):
    # x (scaled up 1000x) lags by 10, the five other channels (angles scaled down 1000x)
    # by 4: the normalised sum lands near the majority's lag (a peak-sharpness-weighted
    # compromise, 4..6 for these records), the raw stacked sum on the big channel's.
    q_ns = _smooth(seed)
    q_ns[:, 3:] *= 1e-3
    q_ps = _delayed(q_ns, 4)
    q_ps[:, 0] = _delayed(q_ns[:, :1], 10)[:, 0]
    q_ps[:, 0] *= 1e3
    q_ns[:, 0] *= 1e3
    assert lag_steps(q_ns[:, 0], q_ps[:, 0]) == 10
    assert 4 <= overall_lag_steps(q_ns, q_ps) <= 6  # measured: 4 (seed 2), 6 (seed 4)
    assert overall_lag_steps(q_ns, q_ps, normalise=False) == 10
    m = compute_metrics(np.arange(T) * DT, q_ns, q_ps, *_lam(), normalise_overall_j1=False)
    assert m["J1"]["overall"] == 10


def test_j2_j3_hand_computed():
    n = 4
    t = np.arange(n) * DT
    q_ns = np.tile(np.array([1.0, 2.0, 3.0, 4.0])[:, None], (1, 6))
    q_ps = q_ns.copy()
    q_ps[3, 0] = 3.0  # x: error 1 over sum of squares 30
    q_ps[:, 1] = 0.5 * q_ns[:, 1]  # y: half -> 50 %
    lam_ns = -np.tile(np.array([10.0, 12.0, 14.0, 16.0])[:, None], (1, 4))
    lam_ps = -lam_ns
    lam_ps[1, 0] += 3.0  # cell 1: residual 3 over 100 + 144 + 196 + 256 = 696
    m = compute_metrics(t, q_ns, q_ps, lam_ns, lam_ps)
    # Oracle: the sums by hand in the comments; each measured relative error is 0.0 (four
    # samples: a few ulps is all rounding can add).
    # abs=0: the default absolute 1e-12 dominated rel 1e-14 on these 5..50 % values
    exact = dict(rel=1e-15, abs=0)
    assert m["J2"]["x"] == pytest.approx(100 * math.sqrt(1 / 30), **exact)
    assert m["J2"]["y"] == pytest.approx(50.0, **exact)
    assert m["J2"]["z"] == 0.0
    # overall stacks the channels: (1 + 7.5) / (6 * 30)
    assert m["J2"]["overall"] == pytest.approx(100 * math.sqrt((1 + 0.25 * 30) / 180), **exact)
    assert m["J3"]["1"] == pytest.approx(100 * math.sqrt(9 / 696), **exact)
    assert m["J3"]["2"] == 0.0
    assert m["J3"]["overall"] == pytest.approx(100 * math.sqrt(9 / (4 * 696)), **exact)
    # dynamic: lam - lam[0] -> NS (0, -2, -4, -6), PS (0, 5, 4, 6) for cell 1
    assert m["J3_dynamic"]["1"] == pytest.approx(100 * math.sqrt(9 / 56), **exact)
    assert m["J3_dynamic"]["overall"] == pytest.approx(100 * math.sqrt(9 / (4 * 56)), **exact)


def test_degenerate_channels_are_none_and_left_out_of_overall():
    q_ns = _smooth(6)
    q_ps = 1.01 * q_ns
    q_ns[:, 4] = 0.0  # NS pitch identically zero, PS moves
    q_ps[:, 5] = np.nan  # a diverged channel
    lam_ns, lam_ps = _lam()
    lam_ns[:, 2] = 0.0
    m = compute_metrics(np.arange(T) * DT, q_ns, q_ps, lam_ns, lam_ps, q_ref=np.zeros((T, 6)))
    assert m["J2"]["pitch"] is None and m["J2"]["yaw"] is None
    # The other four, each exactly 1 % (q_ps = 1.01 q_ns); measured relative error 8.9e-16
    # over sums of 4096 samples.
    assert m["J2"]["overall"] == pytest.approx(1.0, rel=4e-15, abs=0)  # measured: 8.9e-16
    assert m["J1"]["yaw"] is None
    assert m["J3"]["3"] is None and m["J3"]["overall"] is not None
    assert all(v is None for v in m["reference_error"].values())
    json.dumps(m, allow_nan=False)


def test_j3_dynamic_removes_the_pretension():
    lam_ns, lam_ps = _lam()
    lam_ps += 5.0 * _smooth(8, T, 4)  # a dynamic error
    m = compute_metrics(np.arange(T) * DT, _smooth(0), _smooth(0), lam_ns, lam_ps)
    # The same 5 N residual against the 100 N dynamic part instead of the 1742 N tension:
    # measured ratio 53.9 (J3_dynamic 5.58 %, J3 0.104 %).
    assert m["J3_dynamic"]["overall"] > 25 * m["J3"]["overall"]


def test_reference_error_uses_the_common_samples():
    q_ns = _smooth(9)
    q_ref = q_ns[: T // 2] / 1.02
    m = compute_metrics(np.arange(T) * DT, q_ns, q_ns, *_lam(), q_ref=q_ref)
    for name in CHANNELS_Q:
        # q_ns = 1.02 q_ref exactly: 2 %; measured relative error <= 1.3e-15.
        assert m["reference_error"][name] == pytest.approx(2.0, rel=4e-15, abs=0)


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="q_ps"):
        compute_metrics(np.arange(T) * DT, _smooth(0), _smooth(0)[:, :5], *_lam())


def test_timing_summary():
    times = np.array([10.0, 20.0, 30.0, 500.0, np.nan])
    summary, misses = timing_summary(times)
    assert summary["median"] == 25.0 and summary["max"] == 500.0
    assert misses == 1
    assert DEADLINE_US == 1e6 / 2048 == 488.28125  # one control step, exact in binary
    assert timing_summary(np.array([]))[0]["median"] is None
