"""The plant side of a specimen of any layout (bench/rig.py): the rig's and the twin's MJCF, the
links' laws, the load cells, the plant, the twin and sensor faults for 3, 6 and 8 links.

The layouts: three cords up to O on a triangle (the README's example); six on a hexagon, each
to a fixed point of its own above the table (not O) with alternating stiffness (the law's
numbers per actuator); eight: the paper's four cords up to O, two tension-only links straight
down to the floor and two linear links out to side walls, one with a name of capitals and a
hyphen. And the bounds of MAX_LINKS: one cord straight up to O, sixteen on a ring.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from bench.config import DT, FaultsConfig
from bench.errors import ConfigError
from bench.plants.mujoco_plant import MujocoPlant
from bench.plants.twin import simulate_twin
from bench.ps.cordlaw import CordLaw
from bench.ps.faults import SensorFault, make_fault
from bench.ps.sensors import LoadCells
from bench.rig import TENSION_ONLY_LAWS
from bench.scenarios import load
from models.hexapod import build_model, hexapod_xml
from models.scene import compile_model, fixed_site_names
from models.twin import build_twin


def _link(name: str, anchor, **fields) -> str:
    parts = [f'name="{name}"', f"anchor=[{', '.join(repr(float(x)) for x in anchor)}]"]
    for key, value in fields.items():
        if isinstance(value, str):
            parts.append(f'{key}="{value}"')
        elif isinstance(value, (list, tuple)):
            parts.append(f"{key}=[{', '.join(repr(float(x)) for x in value)}]")
        else:
            parts.append(f"{key}={value!r}")
    return "{" + ", ".join(parts) + "}"


def _specimen(*links: str) -> str:
    return "specimen.links=[" + ", ".join(links) + "]"


_HEX = [(0.5 * math.cos(i * math.pi / 3), 0.5 * math.sin(i * math.pi / 3)) for i in range(6)]
LAYOUTS = {
    "three": _specimen(_link("a", (0.5, 0, 0)), _link("b", (-0.25, 0.433, 0)),
                       _link("c", (-0.25, -0.433, 0))),
    "hexagon": _specimen(*(_link(f"h{i}", (x, y, 0.0), fixed=(0.3 * x, 0.3 * y, 0.91),
                                 stiffness=8000.0 if i % 2 else 12000.0)
                           for i, (x, y) in enumerate(_HEX))),
    "eight": _specimen(
        *(_link(f"c{i}", (sx * 0.5, sy * 0.55, 0.0))
          for i, (sx, sy) in enumerate(((-1, 1), (1, 1), (1, -1), (-1, -1)), start=1)),
        _link("floor_e", (0.3, 0, 0), fixed=(0.3, 0, -1.45), law="tension_only",
              pretension=400.0),
        _link("floor_w", (-0.3, 0, 0), fixed=(-0.3, 0, -1.45), law="tension_only",
              pretension=400.0),
        _link("Side-N", (0, 0.45, 0), fixed=(0, 1.2, 0.6), law="linear", stiffness=5000.0),
        _link("side_s", (0, -0.45, 0), fixed=(0, -1.2, 0.6), law="linear", stiffness=5000.0)),
}
SIZES = {"three": 3, "hexagon": 6, "eight": 8}
#: The smallest and the largest specimen bench/rig.py admits: one cord straight up to O, and
#: sixteen up to O on a ring of 0.6 m.
BOUNDS = {
    "one": _specimen(_link("solo", (0.0, 0.0, 0.0))),
    "sixteen": _specimen(*(_link(f"r{i:02d}", (0.6 * math.cos(i * math.pi / 8),
                                               0.6 * math.sin(i * math.pi / 8), 0.0))
                           for i in range(16))),
}


def scenario_of(layout: str, *extra: str, base: str = "mujoco"):
    return load(base, [LAYOUTS[layout], *extra])


@pytest.mark.parametrize("layout", LAYOUTS)
def test_rig_and_twin_carry_every_link_at_its_rest_length(layout):
    sc = scenario_of(layout)
    links = sc.links
    assert links.n == SIZES[layout]
    sites = fixed_site_names(links, sc.ns.support_height)
    for build in (build_model, build_twin):
        model = build(sc)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        ten = [model.tendon(f"cord_{name}").id for name in links.names]
        act = [model.actuator(f"cord_{name}").id for name in links.names]
        assert np.all(np.diff(ten) == 1) and np.all(np.diff(act) == 1)
        # Each tendon ends at its link's fixed anchor (O or its own world site), whose world
        # position is the layout's fixed anchor at q = 0 ...
        top = data.site("table_surface" if build is build_model else "top_face").xpos
        for i, name in enumerate(links.names):
            assert model.wrap_objid[model.tendon_adr[ten[i]] + 1] == model.site(sites[i]).id
            np.testing.assert_allclose(data.site(sites[i]).xpos - top, links.fixed[i],
                                       rtol=0, atol=1e-12)
        # ... and has the link's rest length at q = 0 (measured: <= 2.3e-16 m).
        np.testing.assert_allclose(data.ten_length[ten], links.rest_length, rtol=0, atol=1e-12)
        # The law's numbers k l0, -k, -c per actuator (10 significant digits of MJCF text) and
        # the clamp of the tension-only laws.
        k, l0 = links.stiffness, links.rest_length
        c = np.where(np.array(links.laws) == "linear", 0.0, links.damping)
        np.testing.assert_allclose(model.actuator_biasprm[act, :3],
                                   np.column_stack([k * l0, -k, -c]), rtol=1e-9, atol=0)
        clamped = [law in TENSION_ONLY_LAWS for law in links.laws]
        assert list(model.actuator_forcelimited[act].astype(bool)) == clamped
    own_sites = {"three": 0, "hexagon": 6, "eight": 4}[layout]
    assert sum(s != "support_point" for s in sites) == own_sites


@pytest.mark.parametrize("layout", LAYOUTS)
def test_models_of_a_layout_step_a_noisy_command_without_warnings(layout):
    sc = scenario_of(layout)
    for build in (build_model, build_twin):
        model = build(sc)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        home = data.ctrl.copy()
        limited = model.actuator_ctrllimited.astype(bool)
        rng = np.random.default_rng(0)
        for _ in range(round(1.0 / model.opt.timestep)):
            noise = rng.standard_normal(model.nu)
            data.ctrl[:] = home + np.where(limited, 1e-3 * noise, 20.0 * noise)
            mujoco.mj_step(model, data)
        assert [w.number for w in data.warning] == [0] * len(data.warning), build.__name__
        assert np.all(np.isfinite(data.qpos))


def test_law_numbers_stay_in_the_class_when_the_links_share_them():
    """The paper's four cords share their law's numbers: the actuators carry none of their own.
    The triangle's anchor 0.433 (not sqrt(3)/4) makes link a 1e-5 m longer than b and c, so
    each of its actuators carries its own k l0."""
    text = hexapod_xml(load("mujoco"))
    assert all(f'tendon="cord_{i}"/>' in text for i in "1234")
    three = hexapod_xml(scenario_of("three"))
    assert all(f'tendon="cord_{i}" biasprm=' in three for i in "abc")


@pytest.mark.parametrize("layout", LAYOUTS)
def test_twin_at_rest_stays_at_the_neutral_pose(layout):
    """The pretensions solved for the layout (bench/rig.py) hold the twin at q = 0."""
    sc = scenario_of(layout, "ns.load_x=0", "ns.load_y=0", "run.duration=1.0", base="twin")
    out = simulate_twin(sc)
    drift = float(np.abs(out["q"]).max())
    print(f"{layout}: twin drift at rest over 1 s {drift:.2e} (m, rad)")
    # measured: 3.5e-10 (three), 3.0e-10 (hexagon), 3.9e-10 (eight): the k l0 of the MJCF's 10
    # significant digits leaves ~1e-6 N off balance; the four cords' test allows 1e-6
    assert drift < 1e-9
    assert out["lam"].shape == (sc.steps, sc.links.n)
    np.testing.assert_allclose(out["lam"], np.broadcast_to(sc.links.pretension, out["lam"].shape),
                               rtol=0, atol=1e-3)
    assert int(out["warnings"]) == 0


def _small_command(steps: int) -> np.ndarray:
    """2 mm / 0.1 deg multi-sine per DOF (0.7, 2.3 Hz), faded in over 0.25 s."""
    t = np.arange(steps) * DT
    rng = np.random.default_rng(5)
    amp = np.array([2e-3, 2e-3, 2e-3, np.radians(0.1), np.radians(0.1), np.radians(0.1)])
    u = np.zeros((steps, 6))
    for i in range(6):
        p = rng.uniform(0, 2 * np.pi, 2)
        u[:, i] = amp[i] * 0.5 * (np.sin(2 * np.pi * 0.7 * t + p[0])
                                  + np.sin(2 * np.pi * 2.3 * t + p[1]))
    return u * np.minimum(t / 0.25, 1.0)[:, None]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_plant_load_cells_read_each_links_law(layout):
    """One second with sensor noise and a small command: the load cell of each link reads that
    link's tension (the truth, from the force sensors projected on the link's direction) as
    its law gives it on the plant's own elongations."""
    sc = scenario_of(layout)
    plant = MujocoPlant(sc)
    n = sc.links.n
    assert plant.lam.shape == plant.lam_true.shape == (n,) and plant.cell_names == sc.links.names
    steps = 2048
    u = _small_command(steps)
    lam_true, lam, actuator, offline = (np.empty((steps, n)) for _ in range(4))
    law = CordLaw(sc)
    for k in range(steps):
        plant.step(u[k])
        lam_true[k], lam[k] = plant.lam_true, plant.lam
        actuator[k] = plant.cord_tensions()
        offline[k] = law.step(plant.cord_elongations(), plant.cord_elongation_rates())
    assert plant.warnings() == {} and plant.stroke_clamped == 0
    swing = np.ptp(lam_true, axis=0).min()
    to_actuator = np.abs(lam_true - actuator).max()
    to_law = np.abs(lam_true - offline).max()
    print(f"{layout}: load cells against the cord actuators {to_actuator:.3f} N, against the "
          f"law {to_law:.3f} N over a {swing:.0f} N swing; noisy reading off the truth by "
          f"{np.abs(lam - lam_true)[1024:].max():.2f} N")
    # measured: 0.034-0.043 N (the cells' 0.1 kg live mass times the table's acceleration)
    assert to_actuator < 0.1
    # The 4-cord test's precision (test_mujoco_plant.py, linear cords: 0.5 N); measured
    # 0.041-0.050 N (the law's rest force lags one physics step)
    assert to_law < 0.5
    assert swing > 5.0  # measured: 15-20 N
    # The reading is the truth through noise, hum and the filter (no channel swapped):
    # measured 4.4-5.9 N after the filter has settled (a swapped channel would be off by the
    # pretensions' differences or the swing)
    assert np.abs(lam - lam_true)[1024:].max() < 10.0


def test_linear_links_read_k_delta_plus_f0_per_link():
    """The hexagon with linear links of two stiffnesses: each cell reads k_i delta_i + f0_i."""
    sc = scenario_of("hexagon", "cords.law=linear", "sensors.enabled=false", "sensors.filter=false")
    plant = MujocoPlant(sc)
    steps = 1024
    u = _small_command(steps) * 5
    err = 0.0
    for k in range(steps):
        plant.step(u[k])
        expected = sc.links.stiffness * plant.cord_elongations() + sc.links.pretension
        err = max(err, float(np.abs(plant.lam_true - expected).max()))
    print(f"hexagon, linear links: |lam - (k delta + f0)| <= {err:.3f} N")
    assert err < 0.5  # the 4-cord test's bound; measured 0.18 N


def test_same_seed_is_bit_identical_for_a_layout():
    sc = scenario_of("eight")
    u = _small_command(300)
    runs = []
    for _ in range(2):
        plant = MujocoPlant(sc)
        plant.reset(3)
        rows = []
        for k in range(len(u)):
            plant.step(u[k])
            rows.append(np.concatenate([plant.q, plant.lam, plant.lam_true]))
        runs.append(np.array(rows))
    assert np.array_equal(runs[0], runs[1])


def test_mixed_laws_are_each_links_own():
    """A specimen of mixed laws steps each link bit for bit as the uniform law of that link's
    parameters would (the eight links: hysteretic, tension-only and linear)."""
    sc = scenario_of("eight")
    mixed = CordLaw(sc)
    delta = 0.3 * np.sin(np.linspace(0, 6 * np.pi, 500))[:, None] * np.ones(sc.links.n)
    rate = np.gradient(delta, DT, axis=0)
    got = np.array([mixed.step(d, r).copy() for d, r in zip(delta, rate)])
    for i, law in enumerate(sc.links.laws):
        one = load("mujoco", [f"cords.law={law}",
                              f"cords.stiffness={float(sc.links.stiffness[i])!r}",
                              f"cords.pretension={float(sc.links.pretension[i])!r}"])
        alone = CordLaw(one)
        want = np.array([alone.step(np.full(4, d[i]), np.full(4, r[i]))[0].copy()
                         for d, r in zip(delta, rate)])
        assert np.array_equal(got[:, i], want), (i, law)
    assert np.any(got[:, 4] == 0.0) and got[:, 6].min() < 0  # tension-only slack, linear pushes


def test_load_cells_of_n_channels():
    from bench.config import SensorsConfig

    cfg = dataclasses.replace(SensorsConfig(), filter=False, hum_amplitude=0.0,
                              force_resolution=0.0)
    cells = LoadCells(cfg, 4, n_cells=7)
    truth = np.full(7, 1000.0)
    noise = np.array([cells.read(k, truth).copy() for k in range(4096)]) - truth
    assert noise.shape == (4096, 7)
    # 4096 samples a cell: std error 1.1 %, 5 % is 4.5 of them
    np.testing.assert_allclose(noise.std(axis=0), cfg.force_noise, rtol=0.05)
    assert len(np.unique(cells.hum_phase)) == 7
    for bad in (0, 17):
        with pytest.raises(ValueError, match="n_cells"):
            LoadCells(cfg, 0, n_cells=bad)
    with pytest.raises(ValueError, match="shape"):
        cells.read(0, np.zeros(4))


def test_faults_on_a_custom_named_cell():
    sc = scenario_of("eight", "faults.kind=dropout", "faults.channel=load_cell_Side-N",
                     "faults.start=0.01", "faults.duration=0.01")
    fault = make_fault(sc.faults, sc.links.cell_names)
    assert fault.on_load_cell and fault.index == sc.links.names.index("Side-N") == 6
    lam = np.arange(8, dtype=float) + 100.0
    q = np.zeros(6)
    _, _, seen = fault.apply(round(0.015 / DT), q, q, lam)
    assert seen[6] == 0.0 and np.array_equal(np.delete(seen, 6), np.delete(lam, 6))
    with pytest.raises(ConfigError, match="faults.channel"):
        scenario_of("eight", "faults.kind=dropout", "faults.channel=load_cell_1")
    with pytest.raises(ValueError, match="load_cell_nope"):
        SensorFault(FaultsConfig(kind="dropout", channel="load_cell_nope"), sc.links.cell_names)


def test_a_link_the_mjcf_cannot_carry_is_a_config_error_naming_it():
    sc = scenario_of("three")
    # A compiler error on a link's element names the link: a tendon of link b that lost its
    # anchor site, a load cell of link c with a malformed position.
    text = hexapod_xml(sc)
    tendon = '<spatial name="cord_b" class="cord">\n      <site site="cord_anchor_b"/>'
    assert tendon in text
    with pytest.raises(ConfigError) as info:
        compile_model(text.replace(tendon, tendon.replace("cord_anchor_b", "no_such_site")),
                      sc.links)
    assert info.value.key == "specimen.links[1]" and "'b'" in str(info.value)
    body = '<body name="load_cell_c" pos="'
    with pytest.raises(ConfigError) as info:
        compile_model(text.replace(body, body + "1 "), sc.links)
    assert info.value.key == "specimen.links[2]"
    # A specimen whose names the MJCF cannot carry (bench/rig.py refuses them first; the
    # models check for themselves).
    sc = dataclasses.replace(sc)  # a copy of its own to hand a specimen bench/rig.py refuses
    object.__setattr__(sc, "links", dataclasses.replace(sc.links, names=("a", "b c", "d")))
    with pytest.raises(ConfigError) as info:
        build_twin(sc)
    assert info.value.key == "specimen.links[1].name"


@pytest.mark.parametrize("layout", BOUNDS)
def test_one_and_sixteen_links(layout):
    """The bounds of MAX_LINKS: the plant steps a small command without warnings, each cell
    reads its cord, and the twin rests at q = 0."""
    sc = load("mujoco", [BOUNDS[layout]])
    plant = MujocoPlant(sc)
    u = _small_command(512)
    worst = 0.0
    for k in range(len(u)):
        plant.step(u[k])
        worst = max(worst, float(np.abs(plant.lam_true - plant.cord_tensions()).max()))
    twin = simulate_twin(load("twin", [BOUNDS[layout], "run.duration=0.5", "ns.load_x=0",
                                       "ns.load_y=0"]))
    drift = float(np.abs(twin["q"]).max())
    print(f"{layout}: cells against the cord actuators {worst:.3f} N; twin drift {drift:.1e}")
    assert plant.lam.shape == (sc.links.n,) and plant.warnings() == {}
    assert worst < 0.1  # measured: 0.020 N (one), 0.037 N (sixteen); the cells' live mass
    assert drift < 1e-9  # measured: 0 (one), 1.9e-16 (sixteen)
