"""The cord force laws of bench/ps/cordlaw.py against their definitions."""

from __future__ import annotations

import numpy as np
import pytest

from bench.ps.cordlaw import CordLaw
from bench.scenarios import load


def law_of(law: str, *extra: str) -> tuple[CordLaw, object]:
    scenario = load("mujoco", [f"cords.law={law}", *extra])
    return CordLaw(scenario), scenario


def drive(law: CordLaw, delta: np.ndarray, dt: float) -> np.ndarray:
    """Tensions (T, n) along an elongation history delta (T, n)."""
    rate = np.gradient(delta, dt, axis=0)
    out = np.empty_like(delta)
    for k in range(len(delta)):
        out[k] = law.step(delta[k], rate[k])
    return out


def cycles(amplitude: float, n_cycles: int = 3, per_cycle: int = 2048) -> np.ndarray:
    phase = np.linspace(0.0, 2 * np.pi * n_cycles, n_cycles * per_cycle + 1)
    return amplitude * np.sin(phase)[:, None] * np.ones(4)


def loop_work(delta: np.ndarray, tension: np.ndarray) -> float:
    """Closed integral of T d(delta) over the samples (trapezoidal), J."""
    return float(np.sum(0.5 * (tension[1:] + tension[:-1]) * np.diff(delta)))


def test_linear_is_the_predictive_model():
    law, sc = law_of("linear")
    delta = np.array([-0.3, -0.01, 0.0, 0.02])
    # Source: paper eqs (8)-(9), T = k delta + f0 (pushes for delta < -f0/k).
    np.testing.assert_allclose(law.step(delta, np.ones(4)), sc.cords.stiffness * delta + sc.pretension,
                               rtol=0, atol=1e-9)
    assert law.step(delta, np.zeros(4))[0] < 0


def test_tension_only_never_pushes():
    law, sc = law_of("tension_only", "cords.damping=100")
    delta = cycles(0.3)
    t = drive(law, delta, 1e-3)
    assert t.min() == 0.0
    taut = sc.cords.stiffness * delta + sc.pretension > 1.0
    assert np.any(~taut) and np.all(t[~taut & (np.gradient(delta, axis=0) <= 0)] >= 0)


def test_hysteretic_small_motion_has_stiffness_k():
    law, sc = law_of("hysteretic", "cords.damping=0")
    d = 1e-6
    t = law.step(np.full(4, d), np.zeros(4)).copy()
    np.testing.assert_allclose((t - sc.pretension) / d, sc.cords.stiffness, rtol=1e-3)


@pytest.mark.parametrize("damping", [0.0, 40.0])
def test_hysteretic_dissipates_every_cycle(damping):
    law, sc = law_of("hysteretic", f"cords.damping={damping}")
    amp = 0.02
    delta = cycles(amp)
    t = drive(law, delta, 1.0 / 2048)
    per = 2048
    works = [loop_work(delta[i * per:(i + 1) * per + 1, 0], t[i * per:(i + 1) * per + 1, 0])
             for i in range(1, 3)]
    a, k, dy = sc.cords.hysteresis, sc.cords.stiffness, sc.cords.yield_elongation
    # Bounds: the saturated Bouc-Wen branch dissipates between 4 a k dy (amp - dy) and
    # 4 a k dy amp per cycle; the damper adds pi c omega amp^2 (omega = 2 pi rad/s here).
    viscous = np.pi * damping * 2 * np.pi * amp ** 2
    print(f"hysteretic loop area per cycle (damping {damping}): {np.round(works, 3)} J; "
          f"bounds {4 * a * k * dy * (amp - dy) + viscous:.3f}..{4 * a * k * dy * amp + viscous:.3f} J")
    assert min(works) > 0.9 * 4 * a * k * dy * (amp - dy) + 0.9 * viscous
    assert max(works) < 4 * a * k * dy * amp + 1.01 * viscous
    assert np.all(np.abs(law.z) <= dy)


def test_hysteretic_is_tension_only():
    law, _ = law_of("hysteretic")
    t = drive(law, cycles(0.4), 1e-3)
    assert t.min() == 0.0


def test_reset_restores_rest():
    law, sc = law_of("hysteretic")
    drive(law, cycles(0.02, 1), 1e-3)
    law.reset()
    np.testing.assert_array_equal(law.z, 0.0)
    np.testing.assert_allclose(law.step(np.zeros(4), np.zeros(4)), sc.pretension)
