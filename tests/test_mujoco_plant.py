"""Behaviour of the mujoco plant: tracking, loop closure, stroke, load cells, determinism."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco
import numpy as np
import pytest

from bench.config import DT
from bench.plants import mujoco_plant as mp
from bench.plants.mujoco_plant import MujocoPlant
from bench.scenarios import load

QUIET = ["sensors.enabled=false", "sensors.filter=false"]


def multisine(steps: int, seed: int, amplitude: np.ndarray,
              freqs=(0.3, 0.7, 1.3, 2.1)) -> np.ndarray:
    """(steps, 6) multi-sine command, peak ``amplitude`` per DOF, faded in over 0.5 s."""
    t = np.arange(steps) * DT
    rng = np.random.default_rng(seed)
    u = np.zeros((steps, 6))
    for i in range(6):
        phases = rng.uniform(0, 2 * np.pi, len(freqs))
        s = sum(np.sin(2 * np.pi * f * t + p) for f, p in zip(freqs, phases))
        u[:, i] = amplitude[i] * s / np.max(np.abs(s))
    return u * np.minimum(t / 0.5, 1.0)[:, None]


def run(plant: MujocoPlant, u: np.ndarray, record=("q_true",)):
    out = {key: np.empty((len(u), np.size(getattr(plant, key)))) for key in record}
    out["gap"] = np.empty(len(u))
    out["delta"] = np.empty((len(u), 4))
    for k in range(len(u)):
        plant.step(u[k])
        for key in record:
            out[key][k] = getattr(plant, key)
        out["gap"][k] = plant.loop_gap()
        out["delta"][k] = plant.cord_elongations()
    return out


@pytest.fixture(scope="module")
def tracking():
    scenario = load("mujoco", QUIET)
    plant = MujocoPlant(scenario)
    amp = np.array([0.02, 0.02, 0.02, np.radians(1), np.radians(1), np.radians(1)])
    u = multisine(4 * 2048, 0, amp)
    out = run(plant, u)
    return scenario, plant, u, out


def test_pose_tracking_after_the_delay(tracking):
    scenario, plant, u, out = tracking
    q = out["q_true"]
    delays = np.array(scenario.transfer.delay_steps)
    skip = 2048
    rms = []
    for i in range(6):
        # q after step k is the pose at k + 1; the command of step k - d_i acts on it.
        err = q[skip:, i] - u[skip - delays[i]:len(u) - delays[i], i]
        rms.append(np.sqrt(np.mean(err ** 2)))
    rms = np.array(rms)
    print("tracking RMS after the transport delay (mm, mm, mm, deg, deg, deg):",
          np.round(np.r_[1e3 * rms[:3], np.degrees(rms[3:])], 4))
    # The leg servos' lag (about 16 ms, 2 zeta / omega_s) remains: ~1.2 mm on +-20 mm at 2 Hz.
    assert np.all(rms[:3] < 1.5e-3) and np.all(rms[3:] < np.radians(0.075))
    # With the servo lag aligned as well (best shift), the residual is far smaller.
    best = []
    for i in range(6):
        errs = [np.sqrt(np.mean((q[skip:, i] - u[skip - s:len(u) - s, i]) ** 2)) for s in range(20, 70)]
        best.append(min(errs) / np.max(np.abs(u[:, i])))
    print("relative RMS error with the best shift:", np.round(best, 4))
    # With the servo lag aligned too, what is left is the servo's small gain error (within
    # 1 %, x the largest: the table's pitch coupling); a peaking servo gave 1.5-2.9 % here.
    assert max(best) < 0.015


def test_loop_closure_gap_and_warnings(tracking):
    _, plant, _, out = tracking
    print(f"max loop-closure gap {1e6 * out['gap'].max():.2f} um")
    assert out["gap"].max() < 1e-4
    assert plant.warnings() == {}
    assert plant.stroke_clamped == 0


def test_compiled_ik_and_delay_line(tracking):
    scenario, plant, u, _ = tracking
    # The plant's compiled IK (leg servo setpoints) equals HexapodKinematics on the command of
    # k - d_i; sensors off: the measurement is the truth, bit for bit.
    k = plant.k - 1
    delayed = np.array([u[k - d, i] for i, d in enumerate(scenario.transfer.delay_steps)])
    np.testing.assert_array_equal(plant.u_applied, delayed)
    np.testing.assert_allclose(plant.leg_setpoint, plant.kinematics.extension(delayed), atol=1e-14)
    assert np.array_equal(plant.q, plant.q_legs) and np.array_equal(plant.lam, plant.lam_true)


def test_pose_from_leg_lengths(tracking):
    _, plant, _, _ = tracking
    # The compiled warm-started Newton FK agrees with HexapodKinematics.forward to 1e-10, and
    # with the plate's pose to the loop closures' give (a few um).
    exact = plant.kinematics.forward(plant.leg_lengths(), plant.q_true)
    np.testing.assert_allclose(plant.q_legs, exact, atol=1e-10)
    np.testing.assert_allclose(plant.q_legs, plant.q_true, atol=1e-5)


def test_fk_of_leg_lengths_matches_table_pose(tracking):
    _, plant, _, _ = tracking
    fk = plant.kinematics.forward(plant.leg_lengths(), plant.q_true)
    # The loop closures give a little (a few um): FK of the legs is the table pose to 1e-5.
    np.testing.assert_allclose(fk, plant.q_true, atol=1e-5)
    np.testing.assert_allclose(plant.table_pose_from_body(), plant.q_true, atol=1e-4)


def test_stroke_limit_is_respected():
    plant = MujocoPlant(load("mujoco", QUIET + ["transfer.delay_steps=[0,0,0,0,0,0]"]))
    steps = 2048
    u = np.zeros((steps, 6))
    u[:, 2] = 0.4 * np.minimum(np.arange(steps) * DT / 0.5, 1.0)    # far beyond the stroke
    ext = np.empty((steps, 6))
    for k in range(steps):
        plant.step(u[k])
        ext[k] = plant.leg_extensions()
    stroke = plant.geometry.stroke
    assert plant.stroke_clamped > 0
    assert np.all(np.abs(plant.leg_setpoint) <= stroke)
    # The end stops (stiff joint limits) give a little at the impact of a 0.8 m/s run-in.
    print(f"largest leg extension {1e3 * np.max(np.abs(ext)):.2f} mm, stroke {1e3 * stroke:.0f} mm")
    assert np.max(np.abs(ext)) <= stroke + 1e-3
    assert plant.warnings() == {}


def test_static_cord_tension_shows_in_the_force_sensors():
    for f0 in (1000.0, 1741.0):
        plant = MujocoPlant(load("mujoco", QUIET + [f"cords.pretension={f0}", "cords.law=linear"]))
        np.testing.assert_allclose(plant.lam_true, f0, atol=0.2)
        # The raw sensor (site frame, force of the table on the cell) carries the tension.
        raw = plant.data.sensordata[:12].reshape(4, 3)
        weight = plant.model.body("load_cell_1").mass[0] * 9.81
        np.testing.assert_allclose(np.linalg.norm(raw, axis=1), f0, atol=weight + 0.2)


def test_linear_cord_reads_k_delta_plus_f0_while_moving():
    scenario = load("mujoco", QUIET + ["cords.law=linear"])
    plant = MujocoPlant(scenario)
    amp = np.array([0.02, 0.02, 0.02, np.radians(1), np.radians(1), np.radians(1)])
    out = run(plant, multisine(3 * 2048, 1, amp), record=("lam_true",))
    expected = scenario.cords.stiffness * out["delta"] + scenario.pretension
    err = np.abs(out["lam_true"] - expected).max()
    swing = np.ptp(out["lam_true"], axis=0).min()
    print(f"linear cord: |lam - (k delta + f0)| <= {err:.3f} N over a {swing:.0f} N swing")
    assert swing > 100.0 and err < 0.5


def test_tension_only_cord_never_reads_compression():
    # Low pretension so that lifting the table by 60 mm slacks the cords (delta < -f0/k = -20 mm).
    extra = ["cords.pretension=200", "transfer.delay_steps=[0,0,0,0,0,0]"]
    steps = 3 * 2048
    t = np.arange(steps) * DT
    u = np.zeros((steps, 6))
    u[:, 2] = 0.06 * np.sin(2 * np.pi * 0.8 * t) * np.minimum(t / 0.5, 1)
    results = {}
    for law in ("tension_only", "linear"):
        plant = MujocoPlant(load("mujoco", QUIET + extra + [f"cords.law={law}", "cords.damping=50"]))
        results[law] = run(plant, u, record=("lam_true",))["lam_true"]
    print(f"tension-only min reading {results['tension_only'].min():.4f} N; "
          f"linear min {results['linear'].min():.1f} N")
    assert results["linear"].min() < -100.0          # the same motion pushes a linear cord
    assert results["tension_only"].min() > -0.05     # live mass 0.1 kg x table acceleration
    assert np.mean(results["tension_only"] < 1.0) > 0.1   # slack part of the time


def test_hysteretic_cord_loop_on_the_load_cell():
    extra = ["transfer.delay_steps=[0,0,0,0,0,0]", "cords.law=hysteretic", "cords.damping=0"]
    plant = MujocoPlant(load("mujoco", QUIET + extra))
    steps = 4 * 2048
    t = np.arange(steps) * DT
    u = np.zeros((steps, 6))
    u[:, 2] = -0.03 * np.sin(2 * np.pi * 1.0 * t)
    out = run(plant, u, record=("lam_true",))
    last = slice(2 * 2048, 3 * 2048)                 # one whole period (1 Hz)
    delta, lam = out["delta"][last, 0], out["lam_true"][last, 0]
    # Work done on the cord over a cycle, the closed integral of T d(delta): > 0 dissipates.
    area = np.sum(0.5 * (lam[1:] + lam[:-1]) * np.diff(delta))
    # Oracle: the cord law alone, driven by the same elongation history.
    from bench.ps.cordlaw import CordLaw

    law = CordLaw(plant.scenario)
    rate = np.gradient(out["delta"], DT, axis=0)
    offline = np.array([law.step(out["delta"][k], rate[k])[0] for k in range(steps)])
    expected = np.sum(0.5 * (offline[last][1:] + offline[last][:-1]) * np.diff(delta))
    print(f"hysteretic load-cell loop area {area:.3f} J per cycle "
          f"(cord amplitude {0.5e3 * np.ptp(delta):.1f} mm; the law alone: {expected:.3f} J)")
    assert area > 0.2
    assert area == pytest.approx(expected, rel=0.1, abs=0)  # measured: 8.1 %


def test_same_seed_bit_identical_and_seed_matters():
    scenario = load("mujoco")
    amp = np.array([0.005, 0.005, 0.005, 0.005, 0.005, 0.005])
    u = multisine(1024, 2, amp)
    runs = []
    for seed in (7, 7, 8):
        plant = MujocoPlant(scenario)
        plant.reset(seed)
        runs.append(run(plant, u, record=("q", "qd", "lam", "q_true", "lam_true")))
    for key in ("q", "qd", "lam", "q_true", "lam_true"):
        assert np.array_equal(runs[0][key], runs[1][key]), key
    assert not np.array_equal(runs[0]["lam"], runs[2]["lam"])
    # reset() restores the start: a second pass on the same plant repeats the first.
    plant.reset(7)
    again = run(plant, u, record=("lam",))
    assert np.array_equal(again["lam"], runs[0]["lam"])


def test_noisy_command_two_seconds_no_warning():
    plant = MujocoPlant(load("mujoco"))
    rng = np.random.default_rng(4)
    u = np.zeros(6)
    for _ in range(2 * 2048):
        u[:] = rng.normal(0, 1e-3, 6)
        plant.step(u)
    assert plant.warnings() == {}
    assert np.all(np.isfinite(plant.q)) and np.all(np.isfinite(plant.lam))


def test_finer_physics_step_also_closes_the_loops():
    plant = MujocoPlant(load("mujoco", QUIET + [f"hexapod.timestep={DT / 4!r}"]))
    assert plant.substeps == 4
    amp = np.array([0.02, 0.02, 0.02, np.radians(1), np.radians(1), np.radians(1)])
    out = run(plant, multisine(1024, 3, amp))
    assert out["gap"].max() < 1e-5 and plant.warnings() == {}


def test_benchmark_smoke():
    from bench.plants.mujoco_plant import benchmark

    numbers = benchmark(load("mujoco"), calls=50, warmup=10)
    assert set(numbers) == {"plant_step_us", "mj_step_us", "ratio", "realtime_factor"}
    assert all(v > 0 for v in numbers.values())


# -- the compiled step against the step it replaced --------------------------------------
GOLDEN = Path(__file__).resolve().parent / "data" / "mujoco_plant_golden.npz"


def _golden_script():
    path = Path(__file__).resolve().parents[1] / "scripts" / "mujoco_plant_golden.py"
    spec = importlib.util.spec_from_file_location("mujoco_plant_golden", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _step_kernel_by_kernel(plant: MujocoPlant, u_ps: np.ndarray) -> None:
    """One plant step as the separate pieces that make it up (the plant's step before its
    buffers were gathered into one structref), from Python: the delay line and IK kernel,
    the cord law through :meth:`CordLaw.step`, MuJoCo, the truth and both sensor chains'
    ``read``."""
    k = plant.k
    law, d = plant.cord_law, plant.data
    legs, cords, tendons = plant._leg_slice, plant._cord_slice, plant._ten_slice
    plant.stroke_clamped += mp._command(plant._bufs, k, u_ps, plant.delay_steps)
    d.ctrl[legs] = plant.leg_setpoint
    law.step(d.ten_length[tendons] - plant.rest_length, d.ten_velocity[tendons])
    d.ctrl[cords] = -law.offset
    mujoco.mj_step(plant.model, plant.data, plant.substeps)
    plant.k = k + 1
    plant._update_truth()
    plant._measure_pose()
    q, qd = plant.pose_sensor.read(plant.k, plant.q_legs)
    plant.q[:] = q
    plant.qd[:] = qd
    plant.lam[:] = plant.load_cells.read(plant.k, plant.lam_true)


@pytest.mark.parametrize("case", ["default", "hysteretic_plate_unfiltered"])
def test_compiled_step_is_bit_identical_to_the_kernel_by_kernel_step(case):
    """Over 4200 steps (past a noise block at 4096) of a multi-sine command, with noise."""
    script = _golden_script()
    scenario = load("mujoco", script.CASES[case])
    fast, slow = MujocoPlant(scenario), MujocoPlant(scenario)
    u = script.command(4200)
    for k in range(len(u)):
        fast.step(u[k])
        _step_kernel_by_kernel(slow, u[k])
        for name in script.ARRAYS + ("q_legs", "u_applied", "leg_setpoint"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert np.array_equal(a, b), f"{name} differs at step {k}: {a} vs {b}"
    assert fast.stroke_clamped == slow.stroke_clamped
    assert np.array_equal(fast.load_cells.raw, slow.load_cells.raw)
    assert np.array_equal(fast.pose_sensor.raw, slow.pose_sensor.raw)


#: On another MuJoCo version than the golden run's, the recorded rows must still agree to this
#: fraction of each array's largest magnitude (assumed: last-bit differences of another
#: MuJoCo build, grown over one second of a damped, stable rig, stay far below it; a changed
#: model, servo or sensor chain moves them by 1e-4 and more).
OTHER_VERSION_TOLERANCE = 1e-8


@pytest.mark.parametrize("case", ["default", "hysteretic_plate_unfiltered"])
def test_one_second_matches_the_golden_run(case):
    """Bit for bit against tests/data/mujoco_plant_golden.npz, made by
    scripts/mujoco_plant_golden.py at commit 768ce81 (before the structref step), with the
    MuJoCo version it was made with; with another version, within
    :data:`OTHER_VERSION_TOLERANCE` of it, row for row, instead of skipping."""
    golden = np.load(GOLDEN)
    script = _golden_script()
    out = script.record(script.CASES[case], float(golden["duration"]))
    same_version = str(golden["mujoco_version"]) == mujoco.__version__
    for name, a in out.items():
        rows = golden[f"{case}/{name}/rows"]
        if same_version:
            np.testing.assert_array_equal(a[::script.DECIMATE], rows, err_msg=name)
            assert script.digest(a) == str(golden[f"{case}/{name}/sha256"]), name
        else:
            scale = float(np.max(np.abs(rows)))
            np.testing.assert_allclose(a[::script.DECIMATE], rows, rtol=0,
                                       atol=OTHER_VERSION_TOLERANCE * scale, err_msg=name)


def test_the_other_version_tolerance_sees_a_small_change_of_the_plant():
    """The tolerance that replaces bit identity on another MuJoCo version can fail: a cord
    stiffness 0.1 % off (10 010 N/m for 10 000) moves the load cells' rows far past it."""
    golden = np.load(GOLDEN)
    script = _golden_script()
    out = script.record(["cords.stiffness=10010.0"], float(golden["duration"]))
    rows = golden["default/lam_true/rows"]
    deviation = float(np.max(np.abs(out["lam_true"][::script.DECIMATE] - rows)))
    # measured: 0.121 N of a 1865 N peak, 6.5e-5 of it (6500 x the tolerance)
    assert deviation > 1000 * OTHER_VERSION_TOLERANCE * float(np.max(np.abs(rows)))
