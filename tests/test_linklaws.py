"""The link laws of bench/ps/linklaws.py against closed forms and an independent integration.

Oracles: the energy per cycle of a sinusoidal stroke in closed form (linear dashpot, power law,
Kelvin-Voigt), and for Spencer et al.'s MR damper the same ODEs written out again here in the
paper's own units (N, cm, s, V; Table 1 as printed) and integrated by
``scipy.integrate.solve_ivp`` (Radau, rtol 1e-9).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special
from scipy.integrate import quad, solve_ivp

from bench.config import DT
from bench.errors import ConfigError
from bench.ps import linklaws as ll

#: A stroke frequency whose period is a whole number of control steps: 2 Hz = 1024 steps.
F_WHOLE = 2.0
N_WHOLE = 1024


def loop_work(delta: np.ndarray, tension: np.ndarray) -> float:
    """Closed integral of T d(delta) over the samples (trapezoidal), J."""
    return float(np.sum(0.5 * (tension[1:] + tension[:-1]) * np.diff(delta)))


# --- viscous -------------------------------------------------------------------------------


def test_linear_dashpot_energy_per_cycle():
    c, X = 150.0, 0.01
    w = 2 * math.pi * F_WHOLE
    t, d, v, f = ll.stroke_loop(ll.Viscous(damping=c, alpha=1.0), X, F_WHOLE, 1.0)
    assert len(t) == N_WHOLE + 1
    work = loop_work(d, f)
    # Source: closed form pi c w X^2 for F = c v, x = X sin(w t).
    exact = math.pi * c * w * X ** 2
    # The trapezoidal loop of the samples F_k = c w X cos(a_k), a_k = k h, h = w DT, is exactly
    # (1/2) c w X^2 sum_k (cos a_k + cos a_k-1)(sin a_k - sin a_k-1) = (1/2) c w X^2 N sin h
    # (the other terms telescope over a whole period): pi c w X^2 sin(h)/h, low by h^2/6.
    h = w * DT
    print(f"linear dashpot: loop {work:.9f} J, pi c w X^2 = {exact:.9f} J, "
          f"rel {work / exact - 1:.3e}, h^2/6 = {h * h / 6:.3e}")
    assert work == pytest.approx(exact * math.sin(h) / h, rel=1e-12)  # measured: 2e-16 (rounding)
    assert abs(work / exact - 1) <= h * h / 6 * 1.0001  # derived: sin(h)/h - 1 = -h^2/6 + h^4/120


def _alias_error(p: float, n: int, terms: int = 20000) -> float:
    """Bound on the relative error of the n-point periodic rectangle rule for |cos|^p over
    [0, 2 pi]: 2 sum_{j >= 1} |a_jn / a_0|, the Fourier coefficients of |cos|^p (zero at odd
    k) a_k / a_0 = Gamma(1 + p/2)^2 / (Gamma(1 + (p + k)/2) Gamma(1 + (p - k)/2)) (from
    int_0^{pi/2} cos^p t cos(k t) dt = pi Gamma(p + 1) / (2^(p+1) Gamma(1 + (p+k)/2)
    Gamma(1 + (p-k)/2)), checked against quadrature by the next test), in logarithms (Gamma
    overflows)."""
    k = n * np.arange(1, terms + 1, dtype=float)
    with np.errstate(over="ignore"):
        log_ratio = (2 * special.gammaln(1 + p / 2) - special.gammaln(1 + (p + k) / 2)
                     - special.gammaln(1 + (p - k) / 2))
    return float(2 * np.sum(np.exp(log_ratio)))


def test_the_aliasing_bound_rests_on_the_right_fourier_coefficients():
    """The closed form of _alias_error's coefficients against quadrature, at p = 1.3, 2.5."""
    for p in (1.3, 2.5):
        a0 = quad(lambda t: np.cos(t) ** p, 0, np.pi / 2)[0]
        for k in (2, 4, 10):
            ak = quad(lambda t: np.cos(t) ** p * np.cos(k * t), 0, np.pi / 2, limit=200)[0]
            closed = special.gamma(1 + p / 2) ** 2 / (special.gamma(1 + (p + k) / 2)
                                                      * special.gamma(1 + (p - k) / 2))
            # measured: 6e-9 at most (quad estimates its own error at ~8e-9); a wrong formula
            # would be off by order 1.
            assert ak / a0 == pytest.approx(closed, rel=1e-6)


@pytest.mark.parametrize("alpha", [0.3, 0.5, 1.0, 1.5, 2.0])
def test_power_law_energy_per_cycle(alpha):
    c, X = 400.0, 0.01
    w = 2 * math.pi * F_WHOLE
    t, d, v, f = ll.stroke_loop(ll.Viscous(damping=c, alpha=alpha), X, F_WHOLE, 1.0)
    # Dissipated power F v over one period of N samples (the endpoint once).
    work = float(np.sum(f[:-1] * v[:-1]) * DT)
    # Source: W = int_0^T c |v|^(alpha+1) dt = 4 c (X w)^(alpha+1) / w int_0^{pi/2}
    # cos^(alpha+1) t dt, and int_0^{pi/2} cos^p t dt = B((p+1)/2, 1/2) / 2, so
    # W = 2 c X^(alpha+1) w^alpha B(alpha/2 + 1, 1/2) (alpha = 1: pi c w X^2).
    exact = 2 * c * X ** (alpha + 1) * w ** alpha * special.beta(alpha / 2 + 1, 0.5)
    bound = _alias_error(alpha + 1, N_WHOLE)
    print(f"alpha {alpha}: {work:.9f} J, closed form {exact:.9f} J, rel {work / exact - 1:.2e}, "
          f"aliasing bound {bound:.2e}")
    # measured: rel 3.9e-7, 8.6e-8, 2e-16, 2.1e-10, 1.8e-11 for alpha = 0.3 ... 2, each equal to
    # its bound to 3 digits: the bound is the rule's aliasing of |cos|^(alpha+1) (0 for
    # alpha = 1, a trigonometric polynomial), plus 1e-12 for rounding.
    assert abs(work / exact - 1) <= bound * 1.0001 + 1e-12
    if alpha == 1.0:
        assert exact == pytest.approx(math.pi * c * w * X ** 2, rel=1e-14)


def test_power_law_force_and_native_tangent():
    law = ll.Viscous(damping=250.0, alpha=0.4, v_lin=1e-3)
    laws = ll.LinkLaws([law] * 4)
    v = np.array([-0.08, -1e-4, 0.0, 0.05])
    laws.step(np.zeros(4), v)
    expect = 250.0 * np.abs(v) ** 0.4 * np.sign(v)
    np.testing.assert_allclose(laws.tension, expect, rtol=1e-14, atol=0)
    # The native damping is the law's tangent at |v| (regularised at v_lin below it).
    tangent = 250.0 * 0.4 * np.maximum(np.abs(v), 1e-3) ** (0.4 - 1)
    np.testing.assert_allclose(laws.native_c, tangent, rtol=1e-14)
    np.testing.assert_allclose(laws.native_c * v + laws.offset, laws.tension, rtol=0, atol=1e-12)


# --- Kelvin-Voigt --------------------------------------------------------------------------


def test_kelvin_voigt_is_its_equation_and_dissipates_like_its_dashpot():
    f0, k, c, X = 1742.0, 1.0e4, 120.0, 0.02
    law = ll.KelvinVoigt(pretension=f0, stiffness=k, damping=c)
    t, d, v, f = ll.stroke_loop(law, X, F_WHOLE, 2.0)
    # Sample by sample T = f0 + k delta + c v; atol: rounding of terms of ~2 kN (measured: 0).
    np.testing.assert_allclose(f, f0 + k * d + c * v, rtol=0, atol=1e-9)
    # Over a closed loop the trapezoidal sums of f0 d(delta) and k delta d(delta) telescope to
    # zero exactly, so the loop is the dashpot's, pi c w X^2 sin(h)/h per cycle.
    _, dd, _, fd = ll.stroke_loop(ll.Viscous(damping=c), X, F_WHOLE, 2.0)
    per = N_WHOLE
    for i in range(2):
        cycle = slice(i * per, (i + 1) * per + 1)
        assert loop_work(d[cycle], f[cycle]) == pytest.approx(loop_work(dd[cycle], fd[cycle]),
                                                              rel=1e-9)  # measured: 2e-15
    h = 2 * math.pi * F_WHOLE * DT
    assert loop_work(d[:per + 1], f[:per + 1]) == pytest.approx(
        math.pi * c * 2 * math.pi * F_WHOLE * X ** 2 * math.sin(h) / h, rel=1e-9)


def test_tension_only_kelvin_voigt_never_pushes():
    law = ll.KelvinVoigt(pretension=500.0, stiffness=1.0e4, damping=50.0,
                         tension_only=True)
    t, d, v, f = ll.stroke_loop(law, 0.1, F_WHOLE, 1.0)
    raw = 500.0 + 1.0e4 * d + 50.0 * v
    assert np.any(raw < 0) and np.any(raw > 0)
    np.testing.assert_array_equal(f, np.maximum(raw, 0.0))
    assert ll.native_clamp([law, ll.KelvinVoigt()]).tolist() == [True, False]


# --- MR damper -----------------------------------------------------------------------------

#: Spencer, Dyke, Sain and Carlson (1997), Table 1, in the paper's units (N, cm, s, V).
TABLE_1 = dict(c0a=21.0, c0b=3.50, k0=46.9, c1a=283.0, c1b=2.95, k1=5.00, x0=14.3,
               alpha_a=140.0, alpha_b=695.0, gamma=363.0, beta=363.0, A=301.0, n=2.0,
               eta=190.0)
#: The paper's test stroke: 1.5 cm at 2.5 Hz.
STROKE_CM, STROKE_HZ = 1.5, 2.5


def spencer_oracle(t_eval: np.ndarray, volts, switch: float | None = None,
                   stroke_cm: float = STROKE_CM, hz: float = STROKE_HZ) -> np.ndarray:
    """Force (N) of Spencer et al.'s model under x = 1.5 sin(2 pi 2.5 t) cm (or
    ``stroke_cm`` sin(2 pi ``hz`` t)), integrated by
    solve_ivp from rest (z = 0, y = x(0) = 0, u = the first command); the command is
    ``volts[0]`` and, if ``switch`` is given, ``volts[1]`` from t = switch on (integrated in two
    pieces, u continuous)."""
    p = TABLE_1
    w = 2 * math.pi * hz

    def stroke(t):
        return stroke_cm * np.sin(w * t), stroke_cm * w * np.cos(w * t)

    def rhs(t, s, cmd):
        z, y, u = s
        x, xd = stroke(t)
        c0, c1 = p["c0a"] + p["c0b"] * u, p["c1a"] + p["c1b"] * u
        al = p["alpha_a"] + p["alpha_b"] * u
        yd = (al * z + c0 * xd + p["k0"] * (x - y)) / (c0 + c1)
        r = xd - yd
        zd = (-p["gamma"] * abs(r) * z * abs(z) ** (p["n"] - 1)
              - p["beta"] * r * abs(z) ** p["n"] + p["A"] * r)
        return [zd, yd, -p["eta"] * (u - cmd)]

    pieces = [(0.0, t_eval[-1], volts[0])] if switch is None else [
        (0.0, switch, volts[0]), (switch, t_eval[-1], volts[1])]
    s0, states = [0.0, 0.0, volts[0]], []
    for a, b, cmd in pieces:
        last = b == t_eval[-1]
        points = t_eval[(t_eval >= a) & ((t_eval <= b) if last else (t_eval < b))]
        ask = points if last else np.append(points, b)
        sol = solve_ivp(rhs, (a, b), s0, method="Radau", t_eval=ask, rtol=1e-9, atol=1e-12,
                        max_step=1e-3, args=(cmd,))
        assert sol.success
        states.append(sol.y[:, :len(points)])
        s0 = sol.y[:, -1]
    z, y, u = np.concatenate(states, axis=1)
    x, xd = stroke(t_eval)
    c0, c1 = p["c0a"] + p["c0b"] * u, p["c1a"] + p["c1b"] * u
    al = p["alpha_a"] + p["alpha_b"] * u
    yd = (al * z + c0 * xd + p["k0"] * (x - y)) / (c0 + c1)
    return c1 * yd + p["k1"] * (x - p["x0"])


def mr_stroke(law: ll.MRDamper, cycles: float = 2.0):
    return ll.stroke_loop(law, STROKE_CM * 1e-2, STROKE_HZ, cycles)


def test_defaults_are_table_1_in_si():
    law = ll.MRDamper()
    cm = 1e-2
    si = dict(c0a=1 / cm, c0b=1 / cm, k0=1 / cm, c1a=1 / cm, c1b=1 / cm, k1=1 / cm, x0=cm,
              alpha_a=1 / cm, alpha_b=1 / cm, gamma=1 / cm ** 2, beta=1 / cm ** 2, A=1, n=1,
              eta=1)
    for name, factor in si.items():
        assert getattr(law, name) == pytest.approx(TABLE_1[name] * factor, rel=1e-15), name


@pytest.mark.parametrize("volts", [0.0, ll.MR_VOLTAGE_MAX])
def test_mr_loops_agree_with_solve_ivp(volts):
    t, d, v, f = mr_stroke(ll.MRDamper(voltage=volts))
    oracle = spencer_oracle(t, (volts,))
    err = np.abs(f - oracle)
    peak = np.abs(oracle).max()
    print(f"MR {volts} V: peak {peak:.1f} N, force error max {err.max():.2e} N "
          f"({err.max() / peak:.1e} of the peak), rms {np.sqrt(np.mean(err ** 2)):.1e} N")
    # The force-displacement (f, d) and force-velocity (f, v) loops share the force series.
    # measured: 1.9e-5 (0 V) and 3.2e-6 (2.25 V) of the peak; the RK4 sub-steps (lambda h <=
    # 0.5) lose order at the kinks of |r| and |z|; the oracle itself: Radau and LSODA agree to
    # 4e-6 N.
    assert err.max() <= 1e-4 * peak
    # Loop energies (the second, steady cycle): the same within 1e-4 (measured: 1.4e-10 at
    # 0 V, 1.4e-9 at 2.25 V).
    per = round(1 / (STROKE_HZ * DT))
    cycle = slice(len(t) - per - 1, len(t))
    assert loop_work(d[cycle], f[cycle]) == pytest.approx(loop_work(d[cycle], oracle[cycle]),
                                                          rel=1e-4)


@pytest.mark.parametrize("stroke_cm, hz", [(1.0, 1.0), (0.2, 2.0)])
def test_mr_agrees_with_solve_ivp_at_the_rigs_speeds(stroke_cm, hz):
    """The rig's links move millimetres to centimetres at 0.01-0.1 m/s: 10 mm at 1 Hz
    (63 mm/s) and 2 mm at 2 Hz (25 mm/s), at the largest voltage."""
    t, d, v, f = ll.stroke_loop(ll.MRDamper(voltage=2.25), stroke_cm * 1e-2, hz, 1.5)
    oracle = spencer_oracle(t, (2.25,), stroke_cm=stroke_cm, hz=hz)
    err = np.abs(f - oracle).max()
    print(f"MR 2.25 V, {stroke_cm * 10:.0f} mm at {hz} Hz: peak {np.abs(oracle).max():.1f} N, "
          f"force error max {err:.2e} N")
    assert err <= 1e-4 * np.abs(oracle).max()  # measured: 1.4e-6 and 1.4e-6 of the peak


def test_mr_dissipates_more_at_higher_voltage():
    per = round(1 / (STROKE_HZ * DT))
    works = []
    for volts in (0.0, 0.75, 1.5, 2.25):  # the paper's test voltages
        t, d, v, f = mr_stroke(ll.MRDamper(voltage=volts))
        works.append(loop_work(d[-per - 1:], f[-per - 1:]))
    print("MR loop energy per cycle at 0, 0.75, 1.5, 2.25 V:", np.round(works, 2), "J")
    assert all(w > 0 for w in works)
    assert np.all(np.diff(works) > 0)
    assert works[-1] > 2 * works[0]  # measured: a ratio of about 3.3


def test_mr_voltage_schedule_and_filter():
    switch = 0.25  # s, 512 control steps: the command is held from the step at t >= switch
    law = ll.MRDamper(voltage=0.0, voltage_schedule=((switch, 2.25),))
    t, d, v, f = mr_stroke(law, cycles=1.5)
    oracle = spencer_oracle(t, (0.0, 2.25), switch=switch)
    err = np.abs(f - oracle).max()
    print(f"MR scheduled 0 -> 2.25 V at {switch} s: force error max {err:.2e} N")
    assert err <= 1e-4 * np.abs(oracle).max()  # measured: 7.1e-6 of the peak
    # The filtered voltage: u = 2.25 (1 - exp(-eta (t - switch))) (RK4 on a linear ODE with
    # eta h < 0.1; measured: 2.3e-10).
    laws = ll.LinkLaws([law])
    laws.reset([0.0], [0.0])
    for _ in range(round(switch / DT) + 40):
        laws.step([0.0], [0.0])
    assert laws.state[0, ll.S_U] == pytest.approx(2.25 * (1 - math.exp(-190.0 * 40 * DT)),
                                                  rel=1e-8)


def test_mr_force_scale_scales_every_force():
    base = mr_stroke(ll.MRDamper(voltage=1.5), 1.0)[3]
    scaled = mr_stroke(ll.MRDamper(voltage=1.5, force_scale=0.4), 1.0)[3]
    # The model is homogeneous of degree 1 in the force parameters (its kinematics unchanged).
    # measured: 1.3e-16 of the peak (rounding; the sub-step counts are the same).
    np.testing.assert_allclose(scaled, 0.4 * base, rtol=1e-9, atol=1e-9)


def test_mr_state_stays_bounded_far_beyond_the_rig():
    """At 0.5 m/s (five times the rig's fastest link) the sub-steps keep z within the
    Bouc-Wen bound (A / (gamma + beta))^(1/n) of the paper's parameters (beta = gamma)."""
    law = ll.MRDamper(voltage=2.25)
    laws = ll.LinkLaws([law])
    X, f = 0.02, 0.5 / (2 * math.pi * 0.02)
    w = 2 * math.pi * f
    laws.reset([0.0], [X * w])
    z_bound = (law.A / (law.gamma + law.beta)) ** (1 / law.n)
    most = 0
    for k in range(1, round(2 / (f * DT)) + 1):
        laws.step([X * math.sin(w * k * DT)], [X * w * math.cos(w * k * DT)])
        assert abs(laws.state[0, ll.S_Z]) <= z_bound * (1 + 1e-9)  # measured: below the bound
        most = max(most, laws.state[0, ll.S_SUBSTEPS])
    print(f"0.5 m/s: at most {most:.0f} RK4 sub-steps per control step")
    assert np.all(np.isfinite(laws.tension))


def test_mr_survives_a_sample_that_jumps():
    """A sample 9 mm away from the last one with rates near zero (a reset at the wrong pose, a
    glitch): the sub-step bound follows the interpolant's speed (18 m/s here), so z stays
    within its Bouc-Wen bound instead of blowing up (it reached -1.4 m when the bound used the
    sampled rates only)."""
    law = ll.MRDamper(voltage=1.5)
    laws = ll.LinkLaws([law])
    laws.reset([0.0], [0.0])
    laws.step([0.009], [-0.04])
    z_bound = (law.A / (law.gamma + law.beta)) ** (1 / law.n)
    assert abs(laws.state[0, ll.S_Z]) <= z_bound * (1 + 1e-9)
    assert abs(laws.tension[0]) < 3e3  # measured: 0.57 kN (the 2.25 V peak is 1.7 kN)


def test_native_split_is_exact_at_the_samples():
    laws = ll.LinkLaws([ll.Viscous(damping=80.0, alpha=0.35),
                        ll.KelvinVoigt(pretension=300.0, damping=30.0),
                        ll.MRDamper(voltage=1.0)])
    rng = np.random.default_rng(21)
    laws.reset(np.zeros(3), np.zeros(3))
    for _ in range(200):
        d, v = rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3)
        t = laws.step(d, v)
        np.testing.assert_allclose(laws.native_k * d + laws.native_c * v + laws.offset, t,
                                   rtol=1e-12, atol=1e-9)  # measured: rounding only
    # Fixed gains: resplit gives the remainder for them.
    k_fixed, c_fixed = np.array([0.0, 1e4, 4000.0]), np.array([100.0, 30.0, 2000.0])
    off = np.empty(3)
    ll.resplit(k_fixed, c_fixed, d, v, t, off)
    np.testing.assert_allclose(k_fixed * d + c_fixed * v + off, t, rtol=1e-12, atol=1e-9)


def test_mr_split_error_inside_a_control_step():
    """With 8 physics steps per control step, the force MuJoCo would apply (native part at
    each physics step, offset held) against the law integrated at the physics step."""
    sub = 8
    X, f = STROKE_CM * 1e-2, STROKE_HZ
    w = 2 * math.pi * f
    for volts in (0.0, 2.25):
        law = ll.MRDamper(voltage=volts)
        coarse, fine = ll.LinkLaws([law], DT), ll.LinkLaws([law], DT / sub)
        coarse.reset([0.0], [X * w])
        fine.reset([0.0], [X * w])
        steps = round(2 / (f * DT))
        split = held = peak = offset_step = 0.0
        for k in range(1, steps + 1):
            kn, cn, off, ten = (coarse.native_k[0], coarse.native_c[0], coarse.offset[0],
                                coarse.tension[0])
            for j in range(1, sub + 1):
                tj = ((k - 1) * sub + j) * DT / sub
                d, v = X * math.sin(w * tj), X * w * math.cos(w * tj)
                truth = fine.step([d], [v])[0]
                if j < sub and k > steps // 2:
                    split = max(split, abs(truth - (kn * d + cn * v + off)))
                    held = max(held, abs(truth - ten))
                    peak = max(peak, abs(truth))
            coarse.step([X * math.sin(w * k * DT)], [X * w * math.cos(w * k * DT)])
            if k > steps // 2:
                offset_step = max(offset_step, abs(coarse.offset[0] - off))
        print(f"MR {volts} V split error {split:.1f} N ({split / peak:.1%} of the peak), "
              f"whole force held {held:.1f} N ({held / peak:.1%}), largest offset change "
              f"{offset_step:.1f} N per control step")
        assert split < held                 # measured: 17.7 < 20.8 N (0 V), 41.6 < 45.8 N
        assert split <= offset_step         # measured: 17.7 <= 20.2 N, 41.6 <= 47.6 N
        assert split <= 0.04 * peak         # measured: 2.8 % and 2.5 % (docstring's numbers)


def test_mujoco_carries_the_split_as_the_cords_actuators_do():
    """Three links as MuJoCo tendons with ``general`` actuators of force ctrl + k_n l0 - k_n L
    - c_n dL/dt (models/scene.py ``cord_values``), gains written per control step and ctrl =
    -offset: the tension MuJoCo applies, -actuator_force, is the law's (a wrong sign or l0 in
    the recipe fails it)."""
    import mujoco

    bodies = "".join(f'<body name="b{i}"><joint name="j{i}" type="slide" axis="1 0 0"/>'
                     f'<geom type="sphere" size="0.05" mass="1"/></body>' for i in range(3))
    tendons = "".join(f'<fixed name="link_{i}"><joint joint="j{i}" coef="1"/></fixed>'
                      for i in range(3))
    actuators = "".join(f'<general name="link_{i}" tendon="link_{i}" biastype="affine"/>'
                        for i in range(3))
    model = mujoco.MjModel.from_xml_string(
        f"<mujoco><option timestep='{DT}'/><worldbody>{bodies}</worldbody>"
        f"<tendon>{tendons}</tendon><actuator>{actuators}</actuator></mujoco>")
    data = mujoco.MjData(model)
    laws = ll.LinkLaws([ll.Viscous(damping=90.0, alpha=0.5),
                        ll.KelvinVoigt(pretension=800.0, stiffness=1e4, damping=60.0),
                        ll.MRDamper(voltage=1.5)])
    rest = np.array([0.2, -0.1, 0.05])  # l0 of each link, m (tendon length L = q here)
    X, w = 0.01, 2 * math.pi * 1.5
    phase = np.arange(3)
    laws.reset(X * np.sin(phase) - rest, X * w * np.cos(phase))  # the sample at t = 0
    worst = peak = 0.0
    for k in range(1, 600):
        t = k * DT
        data.qpos[:] = X * np.sin(w * t + phase)
        data.qvel[:] = X * w * np.cos(w * t + phase)
        mujoco.mj_forward(model, data)
        tension = laws.step(data.ten_length - rest, data.ten_velocity)
        model.actuator_biasprm[:, 0] = laws.native_k * rest
        model.actuator_biasprm[:, 1] = -laws.native_k
        model.actuator_biasprm[:, 2] = -laws.native_c
        data.ctrl[:] = -laws.offset
        mujoco.mj_forward(model, data)
        worst = max(worst, float(np.max(np.abs(-data.actuator_force - tension))))
        peak = max(peak, float(np.max(np.abs(tension))))
    print(f"MuJoCo's tendon force against the laws: worst {worst:.2e} N of {peak:.0f} N")
    assert worst <= 1e-9  # measured: 4.6e-13 N (rounding) of forces up to 1.9 kN


# --- the vectorised kernel -----------------------------------------------------------------


def test_mixed_links_equal_each_law_alone():
    laws = [ll.Viscous(damping=90.0, alpha=0.6), ll.MRDamper(voltage=0.5),
            ll.KelvinVoigt(pretension=100.0, stiffness=2e3, damping=10.0, tension_only=True),
            ll.MRDamper(voltage=2.0, voltage_schedule=((0.1, 0.0),), force_scale=0.3)]
    together = ll.LinkLaws(laws)
    alone = [ll.LinkLaws([law]) for law in laws]
    rng = np.random.default_rng(6)
    together.reset(np.zeros(4), np.zeros(4))
    for a in alone:
        a.reset([0.0], [0.0])
    for _ in range(400):
        d, v = rng.normal(0, 0.01, 4), rng.normal(0, 0.05, 4)
        t = together.step(d, v).copy()
        for i, a in enumerate(alone):
            assert a.step(d[i:i + 1], v[i:i + 1])[0] == t[i]


def test_schedule_command_switches_at_the_step():
    law = ll.MRDamper(voltage=0.5, voltage_schedule=((10 * DT, 1.0), (20 * DT, 0.0)))
    times, volts, counts = ll.schedules([law, ll.Viscous()])
    assert counts.tolist() == [3, 1]
    cmd = np.empty(2)
    for k, want in ((0, 0.5), (9, 0.5), (10, 1.0), (19, 1.0), (20, 0.0), (10_000, 0.0)):
        ll.schedule_command(times, volts, counts, k * DT, cmd)
        assert cmd.tolist() == [want, 0.0]


# --- bad input (issue 21 item 6) -----------------------------------------------------------

KEY = "specimen.links[2]"


@pytest.mark.parametrize("kind, fields, key, text", [
    ("viscous", {"alpha": 0.0}, f"{KEY}.alpha", "> 0"),
    ("viscous", {"alpha": 2.5}, f"{KEY}.alpha", "<= 2"),
    ("viscous", {"alpha": -1}, f"{KEY}.alpha", "> 0"),
    ("viscous", {"damping": -1.0}, f"{KEY}.damping", ">= 0"),
    ("viscous", {"damping": float("nan")}, f"{KEY}.damping", "finite"),
    ("viscous", {"damping": "10"}, f"{KEY}.damping", "number"),
    ("kelvin_voigt", {"stiffness": -5.0}, f"{KEY}.stiffness", ">= 0"),
    ("kelvin_voigt", {"damping": -0.1}, f"{KEY}.damping", ">= 0"),
    ("kelvin_voigt", {"tension_only": 1}, f"{KEY}.tension_only", "true or false"),
    ("mr_damper", {"voltage": 3.0}, f"{KEY}.voltage", "<= 2.25"),
    ("mr_damper", {"voltage": -0.1}, f"{KEY}.voltage", ">= 0"),
    ("mr_damper", {"voltage_schedule": [[0.5, 1.0], [1.0, 2.5]]},
     f"{KEY}.voltage_schedule[1]", "[0, 2.25] V"),
    ("mr_damper", {"voltage_schedule": [[0.5, 1.0], [0.5, 2.0]]},
     f"{KEY}.voltage_schedule[1]", "increasing"),
    ("mr_damper", {"voltage_schedule": [[0.0, 1.0]]}, f"{KEY}.voltage_schedule[0]", "> 0"),
    ("mr_damper", {"voltage_schedule": [[0.5]]}, f"{KEY}.voltage_schedule[0]", "pair"),
    ("mr_damper", {"c0a": -1.0}, f"{KEY}.c0a", ">= 0"),
    ("mr_damper", {"c1a": 0.0}, f"{KEY}.c1a", "> 0"),
    ("mr_damper", {"beta": 4e6}, f"{KEY}.beta", "|beta| <= gamma"),
    ("mr_damper", {"n": 0.5}, f"{KEY}.n", ">= 1"),
    ("mr_damper", {"force_scale": 0.0}, f"{KEY}.force_scale", "> 0"),
    ("mr_damper", {"current": 1.0}, f"{KEY}.current", "not a field"),
    ("magic", {}, f"{KEY}.law", "must be one of viscous, kelvin_voigt, mr_damper"),
])
def test_bad_input_names_the_link_and_the_field(kind, fields, key, text):
    with pytest.raises(ConfigError) as info:
        ll.build_law(kind, fields, KEY)
    assert info.value.key == key
    assert str(info.value).startswith(f"{key}: ") and text in str(info.value)


def test_good_input_builds_the_law():
    law = ll.build_law("mr_damper", {"voltage": 1.5, "voltage_schedule": [[0.5, 0.0]]}, KEY)
    assert law == ll.MRDamper(voltage=1.5, voltage_schedule=((0.5, 0.0),))
    assert ll.build_law("viscous", {"alpha": 2}, KEY).alpha == 2.0
    with pytest.raises(ConfigError, match=r"^link\.alpha: "):
        ll.Viscous(alpha=3.0)  # built directly: the generic key
