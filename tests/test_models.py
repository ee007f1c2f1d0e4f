"""Model lint and kinematics of models/hexapod.py and models/twin.py."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.config import DT, HexapodConfig
from bench.errors import ConfigError
from bench.scenarios import load
from models.hexapod import (HexapodKinematics, build_model, euler_rate_matrix, euler_xyz,
                            hexapod_geometry, hexapod_xml, packaged_scene, rotation_xyz)
from models.twin import build_twin, twin_xml

SCENARIO = load("mujoco")
BUILDERS = {"hexapod": (build_model, hexapod_xml), "twin": (build_twin, twin_xml)}
#: Menagerie's element order.
ORDER = ("compiler", "option", "default", "asset", "worldbody", "tendon", "equality",
         "actuator", "sensor", "keyframe")


@pytest.mark.parametrize("name", BUILDERS)
def test_model_steps_noisy_command_without_warnings(name):
    build, _ = BUILDERS[name]
    model = build(SCENARIO)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    home = data.ctrl.copy()
    rng = np.random.default_rng(0)
    steps = round(2.0 / model.opt.timestep)
    limited = model.actuator_ctrllimited.astype(bool)
    lo, hi = model.actuator_ctrlrange.T
    for _ in range(steps):
        noise = rng.standard_normal(model.nu)
        # Leg servos: 1 mm noise about neutral; cords: 20 N noise about the pretension.
        data.ctrl[:] = home + np.where(limited, 1e-3 * noise, 20.0 * noise)
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize("name", BUILDERS)
def test_mjcf_style(name):
    build, text_of = BUILDERS[name]
    text = text_of(SCENARIO)
    indents = [len(line) - len(line.lstrip(" ")) for line in text.splitlines()]
    assert all(i % 2 == 0 for i in indents), "2-space indentation"
    assert all(b - a <= 2 for a, b in zip(indents, indents[1:])), "one level at a time"
    top = [tag for tag in re.findall(r"^  <(\w+)", text, re.M)]
    present = [t for t in ORDER if t in top]
    assert [t for t in top if t in ORDER] == present, "element order compiler..keyframe"
    model = build(SCENARIO)
    kinds = [(mujoco.mjtObj.mjOBJ_BODY, model.nbody), (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
             (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom), (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
             (mujoco.mjtObj.mjOBJ_TENDON, model.ntendon), (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
             (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor), (mujoco.mjtObj.mjOBJ_EQUALITY, model.neq),
             (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam), (mujoco.mjtObj.mjOBJ_LIGHT, model.nlight)]
    for kind, n in kinds:
        for i in range(1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0, n):
            name_i = mujoco.mj_id2name(model, kind, i)
            assert name_i and re.fullmatch(r"[a-z][a-z0-9_]*", name_i), (kind, i, name_i)
    assert model.key("home") is not None
    assert model.ncam >= 1 and model.nlight >= 1


def test_hexapod_rig_contents():
    model = build_model(SCENARIO)
    assert model.neq == 6 and all(model.eq_type == mujoco.mjtEq.mjEQ_CONNECT)
    # Loop closures: solref time constant about 2 physics steps (docs/design.md §6).
    assert np.allclose(model.eq_solref[:, 0], 2 * model.opt.timestep)
    for leg in "123456":
        assert model.joint(f"leg_{leg}_stroke").type == mujoco.mjtJoint.mjJNT_SLIDE
        assert model.joint(f"leg_{leg}_base_x").type == mujoco.mjtJoint.mjJNT_HINGE
    # Load cells at P1..P4 relative to the table surface; O 910 mm above it (paper Sec. 2.2).
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    surface = data.site("table_surface").xpos
    w, b = SCENARIO.ns.width, SCENARIO.ns.depth
    expected = np.array([[-w / 2, b / 2, 0], [w / 2, b / 2, 0], [w / 2, -b / 2, 0], [-w / 2, -b / 2, 0]])
    got = np.array([data.site(f"cord_anchor_{i}").xpos - surface for i in "1234"])
    np.testing.assert_allclose(got, expected, atol=1e-12)
    np.testing.assert_allclose(data.site("support_point").xpos - surface, [0, 0, 0.91], atol=1e-12)
    np.testing.assert_allclose(data.ten_length[:4], SCENARIO.cord_rest_length, atol=1e-12)


def test_packaged_scene_is_up_to_date():
    assert packaged_scene() == hexapod_xml(SCENARIO), "regenerate with python scripts/write_scene.py"


def test_timestep_must_divide_dt():
    HexapodConfig(timestep=DT / 4)
    with pytest.raises(ConfigError, match="hexapod.timestep"):
        HexapodConfig(timestep=DT / 3.5)


def test_euler_angles_match_scipy_extrinsic_xyz():
    rng = np.random.default_rng(1)
    for angles in rng.uniform(-0.6, 0.6, (20, 3)):
        ref = Rotation.from_euler("xyz", angles).as_matrix()
        np.testing.assert_allclose(rotation_xyz(angles), ref, atol=1e-14)
        np.testing.assert_allclose(euler_xyz(ref), angles, atol=1e-12)


def test_euler_rate_matrix_by_finite_differences():
    rng = np.random.default_rng(2)
    angles, rates = rng.uniform(-0.5, 0.5, 3), rng.uniform(-1, 1, 3)
    h = 1e-6
    rdot = (rotation_xyz(angles + h * rates) - rotation_xyz(angles - h * rates)) / (2 * h)
    skew = rdot @ rotation_xyz(angles).T
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    np.testing.assert_allclose(euler_rate_matrix(angles) @ rates, omega, atol=1e-8)


def test_ik_then_fk_returns_pose():
    kin = HexapodKinematics(hexapod_geometry(SCENARIO.hexapod))
    rng = np.random.default_rng(3)
    scale = np.array([0.05, 0.05, 0.05, 0.05, 0.05, 0.05])
    for q in rng.uniform(-1, 1, (50, 6)) * scale:
        lengths = kin.inverse(q)
        np.testing.assert_allclose(kin.forward(lengths), q, atol=1e-9)
    np.testing.assert_allclose(kin.inverse(np.zeros(6)), kin.geometry.neutral_lengths, atol=1e-15)


def test_leg_jacobian_by_finite_differences():
    kin = HexapodKinematics(hexapod_geometry(SCENARIO.hexapod))
    q = np.array([0.01, -0.02, 0.015, 0.02, -0.01, 0.03])
    h = 1e-7
    fd = np.column_stack([(kin.inverse(q + h * e) - kin.inverse(q - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(kin.jacobian(q), fd, atol=1e-7)


@pytest.mark.parametrize("overrides, key", [
    (["hexapod.stroke=2.0"], "hexapod.stroke"),  # longer than the legs can telescope
    # Equal radii and 60 degree spreads: six vertical, parallel legs (no lateral stiffness).
    (["hexapod.base_radius=0.85", "hexapod.base_spread=1.0471975512",
      "hexapod.platform_spread=1.0471975512"], "hexapod.base_spread"),
])
def test_infeasible_hexapod_geometry_is_refused(overrides, key):
    from bench.errors import ConfigError
    from models.hexapod import hexapod_geometry

    with pytest.raises(ConfigError) as info:
        hexapod_geometry(load("mujoco", overrides).hexapod)
    assert info.value.key == key
