"""The servo-hydraulic legs (bench/plants/hydraulics.py) against hydraulics textbook physics,
on a single leg in MuJoCo, and the hydraulic mujoco plant end to end."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from bench.config import DT, HydraulicConfig
from bench.plants import hydraulics as hy
from bench.plants.mujoco_plant import MujocoPlant
from bench.scenarios import load

#: Half stroke of the test cylinder, m (as the hexapod's default).
STROKE = 0.125
#: Moving mass of the single-leg rig, kg: a rod (25 kg) and a sixth of the 900 kg table.
MASS = 175.0
#: Physics step of the single-leg rig (the plant's, one per control step).
STEP = DT


def single_leg(mass: float = MASS):
    """A mass on a slide joint (no gravity, no limits) driven by a force actuator (gain 1)."""
    xml = f"""
<mujoco model="single_leg">
  <option timestep="{STEP!r}" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="rod">
      <joint name="stroke" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{mass!r}" diaginertia="1 1 1"/>
    </body>
  </worldbody>
  <actuator>
    <general name="leg" joint="stroke" gainprm="1" ctrllimited="false"/>
  </actuator>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def params(**changes) -> hy.LegParams:
    return hy.leg_params(dataclasses.replace(HydraulicConfig(), **changes), STROKE)


def drive(p, steps, model, data, spool=None, setpoint=None, force=0.0):
    """Step the single leg: open loop with a fixed valve command ``spool``, or closed loop on
    ``setpoint(k)`` with the leg's table controller. Returns x, v, a and the pressure force
    A (P_a - P_b) per step (after the step)."""
    state = hy.initial_state(p, 1)
    out = np.empty((steps, 4))
    data.qfrc_applied[0] = force
    for k in range(steps):
        x, v, a = data.qpos[0], data.qvel[0], data.qacc[0]
        if spool is None:
            ref = setpoint(k)
            ref_v = (setpoint(k + 1) - setpoint(k - 1)) / (2 * STEP)
            u = hy.valve_command(p, state, 0, ref - x, ref_v - v, v, a, ref_v, 0.0, STEP)
        else:
            u = spool
        data.ctrl[0] = hy.valve_cylinder(p, state, 0, u, x, v, STEP)
        mujoco.mj_step(model, data)
        out[k] = (data.qpos[0], data.qvel[0], data.qacc[0],
                  p.area * (state[0, hy.P_A] - state[0, hy.P_B]))
    assert not any(w.number for w in data.warning)
    return out


def test_oil_column_resonance():
    """Locked valve, mid-stroke, no friction: the mass rings on the oil column at
    omega_h = sqrt(4 beta A^2 / (V_t m)), V_t the oil of BOTH chambers.

    Derivation: closed valve, P_a' = beta/V_a (-A v), P_b' = beta/V_b (A v), so the force
    A (P_a - P_b) changes by -beta A^2 (1/V_a + 1/V_b) dx; at mid-stroke V_a = V_b = V_t / 2
    and the stiffness is 4 beta A^2 / V_t. With the volume of one chamber in the formula the
    frequency would be sqrt(2) too high."""
    cfg = HydraulicConfig()
    p = params(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0)
    model, data = single_leg()
    data.qvel[0] = 0.01
    steps = 4096
    out = drive(p, steps, model, data, spool=0.0)
    x = out[:, 0] - out[:, 0].mean()
    crossings = np.flatnonzero(np.diff(np.signbit(x)))
    # Linear interpolation of the zero crossings: half a period between neighbours.
    exact = crossings + x[crossings] / (x[crossings] - x[crossings + 1])
    measured = 1.0 / (2 * np.mean(np.diff(exact)) * STEP)
    total = 2 * (cfg.dead_volume + cfg.area * STROKE)       # V_t, both chambers at mid-stroke
    expected = math.sqrt(4 * cfg.bulk_modulus * cfg.area ** 2 / (total * MASS)) / (2 * math.pi)
    per_chamber = math.sqrt(4 * cfg.bulk_modulus * cfg.area ** 2 / (total / 2 * MASS)) / (2 * math.pi)
    print(f"oil column: measured {measured:.2f} Hz, sqrt(4 beta A^2 / (V_t m)) {expected:.2f} Hz "
          f"(V per chamber would give {per_chamber:.2f} Hz)")
    assert measured == pytest.approx(expected, rel=0.01, abs=0)  # measured: 0.41 %
    assert abs(measured / per_chamber - 1) > 0.10


def test_static_stiffness_of_the_locked_oil_column():
    """A constant force on the locked leg (no leakage, viscous friction damps the ringing)
    deflects it by F / k_h, k_h = beta A^2 (1/V_a + 1/V_b)."""
    cfg = HydraulicConfig()
    p = params(friction_coulomb=0.0, friction_static=0.0, leakage=0.0, friction_viscous=2.0e4)
    model, data = single_leg()
    force = 3000.0
    out = drive(p, 2048, model, data, spool=0.0, force=force)
    v0 = cfg.dead_volume + cfg.area * STROKE
    k_h = cfg.bulk_modulus * cfg.area ** 2 * 2 / v0
    print(f"static deflection {1e6 * out[-1, 0]:.2f} um under {force:g} N; F / k_h = "
          f"{1e6 * force / k_h:.2f} um (k_h = {k_h / 1e6:.3f} MN/m)")
    assert out[-1, 0] == pytest.approx(force / k_h, rel=2e-6, abs=0)  # measured: 7.7e-7
    assert abs(out[-1, 1]) < 1e-6
    assert out[-1, 3] == pytest.approx(-force, rel=1e-13, abs=0)  # measured: 2.4e-14


def test_no_load_velocity_at_full_opening():
    """Fully open valve, no load, no friction: Q_a = Q_b and P_a = P_b give P_a = (P_s + P_r)/2,
    so the flow is K sqrt((P_s - P_r)/2), K = Q_rated / sqrt(dP_rated / 2), and v = Q / A."""
    cfg = HydraulicConfig()
    p = params(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0)
    model, data = single_leg(mass=5.0)
    # 0.2 s (80 mm of travel): the light rod's ringing on the oil column has died out to 0.05 %
    out = drive(p, 410, model, data, spool=1.0)
    k = cfg.valve_rated_flow / math.sqrt(cfg.valve_rated_drop / 2)
    expected = k * math.sqrt((cfg.supply_pressure - cfg.return_pressure) / 2) / cfg.area
    print(f"no-load velocity {out[-1, 1]:.4f} m/s; orifice law {expected:.4f} m/s")
    assert out[-1, 1] == pytest.approx(expected, rel=4e-4, abs=0)  # measured: 1.57e-4
    # the same law in closed form: a few ulps (abs=0: the default 1e-12 dominated rel 1e-12)
    assert hy.no_load_velocity(p) == pytest.approx(expected, rel=1e-15, abs=0)  # measured: 0
    # A half-open valve passes half the flow (the law is linear in the opening); its flow-
    # pressure coefficient is halved too, so the ringing decays more slowly (0.5 % left).
    model, data = single_leg(mass=5.0)
    half = drive(p, 410, model, data, spool=0.5)
    assert half[-1, 1] == pytest.approx(expected / 2, rel=0.0075, abs=0)  # measured: 0.47 %


def test_friction_makes_a_hysteresis_loop_of_the_expected_width():
    """A slow closed-loop sine (0.5 Hz, +-40 mm): where the rod passes mid-stroke its
    acceleration is ~0, so the pressure force is the seal friction, +-(F_c + sigma |v|) (the
    Stribeck excess has died out at |v| >> v_s); the loop of pressure force over position is
    that high there. The oracle is the friction law's parameters; the measurement is the
    chambers' pressures."""
    cfg = HydraulicConfig()
    p = params()
    model, data = single_leg()
    steps = 3 * 2048
    w = 2 * math.pi * 0.5
    out = drive(p, steps, model, data, setpoint=lambda k: 0.04 * math.sin(w * k * STEP))
    x, v, a, f = out[2048:].T
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    down = np.flatnonzero((x[:-1] > 0) & (x[1:] <= 0))
    # the raw pressure-force loop; m a at mid-stroke is below 1 % of the width (checked)
    width = np.mean(f[up]) - np.mean(f[down])
    assert np.max(np.abs(MASS * a[np.r_[up, down]])) < 0.01 * width
    speed = 0.5 * (np.mean(v[up]) - np.mean(v[down]))
    expected = 2 * (cfg.friction_coulomb + cfg.friction_viscous * speed)
    print(f"friction loop width at mid-stroke {width:.1f} N at {speed:.3f} m/s; "
          f"2 (F_c + sigma v) = {expected:.1f} N")
    assert speed > 10 * cfg.stribeck_velocity
    assert width == pytest.approx(expected, rel=1e-3, abs=0)  # measured: 0.040 %
    # Without friction the loop closes.
    model, data = single_leg()
    free = drive(params(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0), steps,
                 model, data, setpoint=lambda k: 0.04 * math.sin(w * k * STEP))[2048:]
    xf, _, af, ff = free.T
    up = np.flatnonzero((xf[:-1] < 0) & (xf[1:] >= 0))
    assert np.all(np.abs(ff[up] - MASS * af[up]) < 0.05 * expected)


def test_acceleration_feedback_is_what_damps_the_oil_column():
    """A plain position loop (pid) is stable only well below the oil column's damping limit,
    loop gain K < 2 zeta_h omega_h (about 36 /s here, zeta_h from the viscous seal friction);
    at the three-variable controller's gain (60 /s) it rings unless the acceleration is fed
    back."""
    settle = slice(1536, 2048)

    def step_response(**changes):
        model, data = single_leg()
        return drive(params(**changes), 2048, model, data, setpoint=lambda k: 0.005)[:, 0]

    tvc = step_response()
    pid_low = step_response(controller="pid", gain_displacement=60.0)
    pid_high = step_response(controller="pid", gain_displacement=150.0)
    bare = step_response(gain_acceleration=0.0)
    print("5 mm step, last 0.25 s range (um): tvc %.2f, pid K=24/s %.2f, pid K=60/s %.1f, "
          "tvc without acceleration feedback %.1f" % tuple(
              1e6 * np.ptp(r[settle]) for r in (tvc, pid_low, pid_high, bare)))
    assert abs(tvc[-1] - 0.005) < 2e-5 and np.ptp(tvc[settle]) < 1e-6
    assert abs(pid_low[-1] - 0.005) < 2e-4 and np.ptp(pid_low[settle]) < 1e-4
    assert np.ptp(pid_high[settle]) > 1e-3 and np.ptp(bare[settle]) > 1e-3


# -- the hydraulic plant ------------------------------------------------------------------------
QUIET = ["sensors.enabled=false", "sensors.filter=false"]


def test_hydraulic_plant_rests_and_carries_the_table():
    plant = MujocoPlant(load("mujoco-hydraulic", QUIET))
    assert plant.hydraulic and plant.general_step
    # At rest the legs push (they carry the table's weight less the cords' upward pull) and the
    # table stays within 0.1 mm of its neutral pose (the controllers' leakage error).
    assert np.all(np.abs(plant.q_true[:3]) < 1e-4)
    assert np.all(plant.leg_force > 0)
    for _ in range(1024):
        plant.step(np.zeros(6))
    assert np.all(np.abs(plant.q_true[:3]) < 1e-4) and plant.warnings() == {}


def test_same_seed_bit_identical_with_jitter():
    scenario = load("mujoco-hydraulic", ["transfer.delay_jitter=3", "transfer.delay_drift=4.0",
                                         "transfer.delay_drift_period=0.2"])
    rng = np.random.default_rng(2)
    u = 2e-3 * np.sin(2 * np.pi * rng.uniform(0.5, 3, 6)[None, :] * np.arange(1024)[:, None] * DT)
    runs = []
    for seed in (7, 7, 8):
        plant = MujocoPlant(scenario)
        plant.reset(seed)
        rec = np.empty((len(u), 16))
        delays = set()
        for k in range(len(u)):
            plant.step(u[k])
            rec[k] = np.r_[plant.q, plant.q_true, plant.lam]
            delays.add(tuple(plant.delays_now))
        runs.append(rec)
        assert plant.warnings() == {}
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][:, 6:12], runs[2][:, 6:12])   # the jitter's seed moves q_true
    # The delays vary by the jitter (+-3) and the drift (+-4) about the calibrated ones.
    base = np.array(scenario.transfer.delay_steps)
    spread = np.array(sorted(delays)) - base
    assert spread.min() >= -7 and spread.max() <= 7 and len(delays) > 5


def test_end_to_end_hybrid_run_is_short_and_clean():
    from bench.analysis.metrics import compute_metrics
    from bench.loop.hybrid import run_hybrid

    scenario = load("mujoco-hydraulic", ["run.duration=2.5", "ns.pulse_center=1.0"])
    plant = MujocoPlant(scenario)
    result = run_hybrid(scenario, plant=plant)
    assert result.status == "completed", result.status
    assert plant.warnings() == {}
    s = result.series()
    m = compute_metrics(s["t"], s["q_ns"], s["q_ps"], s["lam_ns"], s["lam_ps"])
    print("J2 [%] of a 2.5 s hydraulic run:", m["J2"])
    # Kinematic compatibility like the servo plant's (J2 0.83 % over 10 s): a few percent.
    assert m["J2"]["overall"] < 5.0
