"""Model lint and kinematics of models/hexapod.py and models/twin.py, and the compiled models
against a stored fingerprint."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.config import DT, HexapodConfig
from bench.errors import ConfigError
from bench.scenarios import load
from models.hexapod import (HexapodKinematics, build_model, euler_rate_matrix, euler_xyz,
                            hexapod_geometry, hexapod_values, hexapod_xml, packaged_scene,
                            rotation_xyz)
from models.scene import SHARED_TEMPLATE, read_template, render
from models.twin import build_twin, twin_values, twin_xml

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


# -- the compiled models against a stored fingerprint ---------------------------------------
FINGERPRINT = Path(__file__).resolve().parent / "data" / "model_fingerprint.npz"
#: Fingerprints of the same models compiled by other MuJoCo versions, made from the code of
#: commit 90c8dd5 (the hand-unrolled templates, before the rig's blocks), one file per version:
#: ``model_fingerprint_mujoco-<version>.npz`` (python -c "from tests.test_models import *;
#: save_fingerprint(Path('tests/data/model_fingerprint_mujoco-' + mujoco.__version__ +
#: '.npz'), fingerprint())" at that commit).
FINGERPRINTS = (FINGERPRINT, *sorted(FINGERPRINT.parent.glob("model_fingerprint_mujoco-*.npz")))
#: The compiled models the fingerprint holds: (builder, scenario overrides of ``mujoco``).
FINGERPRINT_CASES = {"mujoco": (build_model, []),
                     "hydraulic": (build_model, ["hexapod.actuator=hydraulic"]),
                     "twin": (build_twin, [])}
#: MjModel arrays of the physics (and of everything they index): bodies, joints, dofs, geoms,
#: sites, actuators, tendons, equalities, sensors, keyframes and the options.
PHYSICS_PREFIXES = ("body_", "jnt_", "dof_", "geom_", "site_", "actuator_", "tendon_", "wrap_",
                    "eq_", "sensor_", "key_")
#: ... except what only draws (colours, materials, visibility groups), user data and MuJoCo's
#: internal bounding-volume trees.
NOT_PHYSICS = ("rgba", "matid", "group", "user", "bvh", "plugin")


def physics_fields(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every numeric physics array of ``model`` by name (``opt.*`` for the options)."""
    fields = {}
    for name in dir(model):
        if name.startswith(PHYSICS_PREFIXES) and not any(s in name for s in NOT_PHYSICS):
            value = getattr(model, name)
            if isinstance(value, np.ndarray):
                fields[name] = value
    for name in dir(model.opt):
        value = getattr(model.opt, name)
        if not name.startswith("_") and isinstance(value, (int, float, np.ndarray)):
            fields[f"opt.{name}"] = np.asarray(value)
    return fields


def fingerprint() -> dict[str, np.ndarray]:
    """``{"<case>/<field>": array}`` of every case of FINGERPRINT_CASES."""
    out = {}
    for case, (build, overrides) in FINGERPRINT_CASES.items():
        for name, value in physics_fields(build(load("mujoco", overrides))).items():
            out[f"{case}/{name}"] = value
    return out


def save_fingerprint(path: Path, fields: dict[str, np.ndarray]) -> None:
    """``fields`` as one float64 vector (each array flattened, in key order), its keys, shapes
    and dtypes (a few kB instead of one zip entry per array), and the MuJoCo version."""
    keys = sorted(fields)
    np.savez_compressed(
        path, mujoco_version=np.array(mujoco.__version__), keys=np.array(keys),
        shapes=np.array([",".join(map(str, fields[k].shape)) for k in keys]),
        dtypes=np.array([fields[k].dtype.str for k in keys]),
        values=np.concatenate([fields[k].astype(np.float64).ravel() for k in keys]))


def load_fingerprint(path: Path) -> tuple[str, dict[str, np.ndarray]]:
    """(MuJoCo version, fields) of a file written by :func:`save_fingerprint`."""
    stored = np.load(path)
    fields, start = {}, 0
    for key, shape, dtype in zip(stored["keys"], stored["shapes"], stored["dtypes"]):
        shape = tuple(int(n) for n in str(shape).split(",") if n)
        size = int(np.prod(shape))
        values = stored["values"][start:start + size]
        fields[str(key)] = values.reshape(shape).astype(np.dtype(str(dtype)))
        start += size
    return str(stored["mujoco_version"]), fields


#: Most fields (a fraction of the stored ones) that a MuJoCo release of another version may
#: have added or removed (measured: 4.0.1 -> 4.1.0 removed geom_solmix and added opt.solmix
#: and opt.fricmix, 3 of 213 fields per model).
MAX_VERSION_FIELDS = 0.05


def compare_fingerprints(current: dict[str, np.ndarray], stored: dict[str, np.ndarray],
                         same_version: bool) -> list[str]:
    """What differs between two fingerprints, one line per field (empty: they agree).

    Every field both hold is equal to 1e-12 (shape and dtype too). With the same MuJoCo
    version the fields are the same; across versions (patch or minor) a release may add or
    remove some of MuJoCo's own fields, at most MAX_VERSION_FIELDS of them, and the cases
    (mujoco, hydraulic, twin) stay the same."""
    problems = []
    only = sorted(set(current) ^ set(stored))
    cases = {key.split("/", 1)[0] for key in current}, {key.split("/", 1)[0] for key in stored}
    if cases[0] != cases[1]:
        problems.append(f"cases {sorted(cases[0])} against {sorted(cases[1])}")
    if only and (same_version or len(only) > MAX_VERSION_FIELDS * len(stored)):
        problems.append(f"fields in one fingerprint only: {only}")
    for key in sorted(set(current) & set(stored)):
        a, b = current[key], stored[key]
        if (a.shape, a.dtype) != (b.shape, b.dtype):
            problems.append(f"{key}: {a.shape} {a.dtype} against {b.shape} {b.dtype}")
        elif a.dtype.kind == "f" and not np.allclose(a, b, rtol=1e-12, atol=1e-12):
            problems.append(f"{key}: largest difference {np.max(np.abs(a - b)):.3g}")
        elif a.dtype.kind != "f" and not np.array_equal(a, b):
            problems.append(f"{key}: {np.count_nonzero(a != b)} entries differ")
    return problems


def test_compiled_models_match_the_fingerprint(tmp_path):
    """Every physics array of the compiled rig (servo and hydraulic legs) and twin against
    tests/data/model_fingerprint.npz, made from the MJCF generator before the templates
    (commit 085ffd5), or of this MuJoCo version made from the hand-unrolled templates
    (:data:`FINGERPRINTS`), else the newest one: equal to 1e-12 (measured: bit-identical),
    with whichever MuJoCo the install resolved (:func:`compare_fingerprints`: fields MuJoCo
    itself added or removed in another version are left out; measured against 4.1.0 from a
    4.0.1 file: every common field bit-identical). A change of the model that is meant shows
    here; then replace the stored file with the one this test writes."""
    versions = {}
    for path in FINGERPRINTS:
        version, fields = load_fingerprint(path)
        versions[version] = (path, fields)
    version = (mujoco.__version__ if mujoco.__version__ in versions
               else max(versions, key=lambda v: tuple(int(x) for x in v.split(".")[:3])))
    path, stored = versions[version]
    current = fingerprint()
    save_fingerprint(tmp_path / FINGERPRINT.name, current)
    hint = f"if the change is meant, copy {tmp_path / FINGERPRINT.name} to {path}"
    problems = compare_fingerprints(current, stored, version == mujoco.__version__)
    assert not problems, f"against MuJoCo {version}'s fingerprint: {problems[:5]}; {hint}"


def test_the_fingerprint_comparison_can_fail():
    """A changed number, a changed shape, a lost case or many lost fields each fail; fields
    a MuJoCo release renamed pass only across versions."""
    stored = {"mujoco/body_mass": np.array([1.0, 2.0]), "mujoco/jnt_type": np.array([0, 3]),
              "twin/body_mass": np.array([550.0]),
              **{f"mujoco/geom_f{i}": np.zeros(2) for i in range(40)}}
    assert compare_fingerprints(dict(stored), stored, same_version=True) == []
    heavier = {**stored, "mujoco/body_mass": np.array([1.0, 2.0 * (1 + 1e-9)])}
    assert compare_fingerprints(heavier, stored, same_version=False)
    other_joint = {**stored, "mujoco/jnt_type": np.array([0, 2])}
    assert compare_fingerprints(other_joint, stored, same_version=False)
    reshaped = {**stored, "twin/body_mass": np.array([550.0, 0.0])}
    assert compare_fingerprints(reshaped, stored, same_version=False)
    renamed = {**{k: v for k, v in stored.items() if k != "mujoco/geom_f0"},
               "mujoco/opt.f0": np.zeros(1)}
    assert compare_fingerprints(renamed, stored, same_version=False) == []
    assert compare_fingerprints(renamed, stored, same_version=True)
    no_twin = {k: v for k, v in stored.items() if not k.startswith("twin/")}
    assert compare_fingerprints(no_twin, stored, same_version=False)
    gutted = {k: v for k, v in stored.items() if not k.startswith("mujoco/geom_f")}
    assert compare_fingerprints(gutted, stored, same_version=False)


def test_fingerprint_sees_a_changed_number():
    """The fingerprint can fail: a 1 % heavier table shows in body_mass (and only in fields
    that depend on masses)."""
    base = physics_fields(build_model(SCENARIO))
    mass = SCENARIO.hexapod.table_mass * 1.01
    heavier = physics_fields(build_model(load("mujoco", [f"hexapod.table_mass={mass}"])))
    changed = {k for k in base if not np.array_equal(base[k], heavier[k])}
    assert "body_mass" in changed and "geom_size" not in changed and "jnt_range" not in changed


@pytest.mark.parametrize("template, values_of", [("hexapod.xml.template", hexapod_values),
                                                  ("twin.xml.template", twin_values)])
def test_every_placeholder_is_filled_and_every_value_used(template, values_of):
    values = values_of(SCENARIO)
    text = render(template, values)
    assert "$" not in text
    with pytest.raises(KeyError):
        render(template, {k: v for k, v in values.items() if k != "timestep"})
    with pytest.raises(ValueError, match="no placeholder"):
        render(template, {**values, "not_in_the_template": "1"})


def test_shared_scene_is_drawn_by_both_models():
    """The rig and the twin both carry every element of the shared template, with the same
    attributes where they do not depend on the model (the cords, the support frame's names)."""
    names = re.findall(r' name="(\w+)"', read_template(SHARED_TEMPLATE))
    for _, text_of in BUILDERS.values():
        text = text_of(SCENARIO)
        for name in names:
            assert f'name="{name}"' in text, name
    rig, twin = build_model(SCENARIO), build_twin(SCENARIO)
    for field in ("tendon_width", "actuator_biasprm", "actuator_forcerange", "actuator_gainprm"):
        np.testing.assert_array_equal(getattr(rig, field)[-4:], getattr(twin, field)[-4:],
                                      err_msg=field)


def test_repeated_blocks_are_checked_like_placeholders():
    """A block without items, an item field without a placeholder and items without a block
    are refused, as a placeholder without a value is."""
    from models.scene import Item

    values = hexapod_values(SCENARIO)
    text = render("hexapod.xml.template", values)
    # One block per leg and link, written once per item, in order.
    assert text.count('<connect name="leg_') == 6
    assert [m for m in re.findall(r'<force name="(\w+)"', text)] == [
        f"load_cell_{i}" for i in "1234"]
    with pytest.raises(KeyError, match="leg"):
        render("hexapod.xml.template", {k: v for k, v in values.items() if k != "leg"})
    legs = [Item(item.name, {**item.fields, "unused": "0"}) for item in values["leg"]]
    with pytest.raises(ValueError, match="unused"):
        render("hexapod.xml.template", {**values, "leg": legs})
    with pytest.raises(ValueError, match="no block"):
        render("hexapod.xml.template", {**values, "spare": [Item("x")]})
    with pytest.raises(KeyError):
        render("hexapod.xml.template",
               {**values, "leg": [Item(i.name, {k: v for k, v in i.fields.items() if k != "tip"})
                                  for i in values["leg"]]})
