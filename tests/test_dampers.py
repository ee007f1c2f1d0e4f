"""Damper links of the specimen (issue 21: items 2, 6 and the plant side of 5): the ``viscous``,
``kelvin_voigt`` and ``mr_damper`` laws in bench.rig and LinkConfig, in the rig's MuJoCo plant
and in the twin (bench/ps/cordlaw.py through bench/ps/linklaws.py), the ``mujoco-damper`` and
``mujoco-mr`` scenarios, and bad input through the real CLI.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import eigh

from bench import rig
from bench.config import DT, LinkConfig
from bench.loop import interlocks
from bench.plants.mujoco_plant import MujocoPlant
from bench.plants.twin import simulate_twin
from bench.ps import linklaws
from bench.ps.cordlaw import CordLaw
from bench.scenarios import load, paper_cords

ROOT = Path(__file__).resolve().parents[1]


def _design():
    """scripts/damper_design.py (the linearization the scenario's c comes from)."""
    spec = importlib.util.spec_from_file_location("damper_design",
                                                  ROOT / "scripts" / "damper_design.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# -- the configuration ------------------------------------------------------------------------

def test_link_fields_are_the_laws_fields_with_their_ranges():
    """Every field of a linklaws law is a field of LinkConfig, named in rig.LAW_FIELDS for its
    law (or a cord field), with the same range; the MR voltage bound is linklaws'."""
    link_fields = {f.name: f for f in dataclasses.fields(LinkConfig)}
    for kind, cls in linklaws.LAW_CLASSES.items():
        for f in dataclasses.fields(cls):
            assert f.name in link_fields, (kind, f.name)
            assert f.name in rig.LAW_FIELDS[kind] or (kind == "kelvin_voigt"
                                                      and f.name in rig.CORD_FIELDS)
            if f.name in rig.CORD_FIELDS:
                continue  # the cords' own range (stiffness > 0; a damper's c >= 0 both)
            mine = link_fields[f.name].metadata
            for bound in ("gt", "ge", "lt", "le"):
                assert mine[bound] == f.metadata[bound], (kind, f.name, bound)
        assert set(rig.LAW_FIELDS[kind]) <= {f.name for f in dataclasses.fields(cls)}
    assert rig.MR_VOLTAGE_MAX == linklaws.MR_VOLTAGE_MAX
    assert rig.MR_GAMMA_BETA == linklaws.MRDamper().gamma == linklaws.MRDamper().beta
    assert link_fields["damping"].metadata["ge"] == 0


@pytest.mark.parametrize("name", ["mujoco-damper", "mujoco-mr"])
def test_dampers_carry_no_static_force_and_the_cords_hold_the_weight(name):
    """A damper's pretension is 0; the cords' hold the box at rest at q = 0 (the wrench of
    the pretensions balances the weight), and the layout is restrained (resolve checks it)."""
    sc = load(name)
    links = sc.links
    dampers = list(links.dampers)
    assert dampers and all(links.laws[i] in rig.DAMPER_LAWS for i in dampers)
    assert np.all(links.pretension[dampers] == 0) and np.all(links.stiffness[dampers] == 0)
    cords = [i for i in range(links.n) if i not in dampers]
    assert np.all(links.pretension[cords] > 0)
    u = (links.fixed - links.anchors) / links.rest_length[:, None]
    force = (links.pretension[:, None] * u).sum(axis=0)
    moment = (links.pretension[:, None] * np.cross(links.anchors, u)).sum(axis=0)
    weight = sc.ns.mass * sc.ns.gravity
    # lstsq over the cords: measured 1e-12 N against 5.4 kN
    assert np.allclose(force, [0.0, 0.0, weight], rtol=0, atol=1e-9 * weight)
    assert np.allclose(moment, 0.0, rtol=0, atol=1e-9 * weight)
    # the four cords share the weight equally (the paper's eq. (8) value)
    assert np.allclose(links.pretension[cords], load("mujoco").pretension, rtol=1e-12)


def test_slack_check_covers_the_cord_laws_only():
    sc = load("mujoco-damper")
    fields = interlocks.state_fields(sc.interlocks, 1e4, np.zeros(0, dtype=np.int64),
                                     sc.links.laws)
    low, floor = fields["min_tension"], fields["ns_force_floor"]
    for i, law in enumerate(sc.links.laws):
        assert (low[i] == -np.inf) == (law in rig.DAMPER_LAWS)
        # the NS link force -u_ns: a cord's in [0, 1e4] N, a damper's in [-1e4, 1e4] N
        assert floor[i] == (-1e4 if law in rig.DAMPER_LAWS else 0.0)
    interlocks.check_scenario(sc)  # a damper's 0 N at rest is no slack cord
    assert set(interlocks.SLACK_CHECKED_LAWS) == set(rig.CORD_LAWS)


def test_the_default_specimen_is_unchanged():
    """The paper's cords resolve as before: no law fields, no dampers, the tension-only laws."""
    links = load("mujoco").links
    assert links.law_fields == ({},) * 4 and links.dampers == ()
    assert list(links.tension_only) == [True] * 4
    assert not any(load("ideal").links.tension_only)


def test_kelvin_voigt_cord_is_linklaws_kelvin_voigt():
    """A kelvin_voigt link stepped by the cord kernel gives linklaws' Kelvin-Voigt force."""
    links = paper_cords()[:3] + ({"name": "kv", "anchor": (-0.5, -0.55, 0.0),
                                  "law": "kelvin_voigt", "damping": 55.0,
                                  "tension_only": True},)
    sc = load("twin", extra={"specimen": {"links": links}})
    law = CordLaw(sc)
    i = 3
    ref = linklaws.LinkLaws([linklaws.KelvinVoigt(
        pretension=float(sc.links.pretension[i]), stiffness=float(sc.links.stiffness[i]),
        damping=55.0, tension_only=True)])
    rng = np.random.default_rng(3)
    for _ in range(200):
        delta, rate = rng.normal(0, 0.1, 4), rng.normal(0, 1.0, 4)
        got = law.step(delta, rate)[i]
        want = ref.step(delta[i:i + 1], rate[i:i + 1])[0]
        assert got == pytest.approx(want, rel=1e-14, abs=1e-9)  # the same sums, reordered
    assert law.tension_only[i] and sc.links.tension_only[i]


# -- the plant and the twin ------------------------------------------------------------------

def _swing_command(steps: int, amplitude: float = 0.004, frequency: float = 1.0):
    """x and y sinusoids of the table, faded in over 0.25 s, (steps, 6)."""
    t = np.arange(steps) * DT
    u = np.zeros((steps, 6))
    fade = np.minimum(t / 0.25, 1.0)
    u[:, 0] = amplitude * np.sin(2 * np.pi * frequency * t) * fade
    u[:, 1] = 0.5 * amplitude * np.sin(2 * np.pi * 1.3 * frequency * t) * fade
    return u


@pytest.mark.parametrize("name", ["mujoco-damper", "mujoco-mr"])
def test_plant_load_cells_read_each_dampers_law(name):
    """The plant's load cells read each link's law on its own elongation and rate: a linear
    dashpot's c v (closed form), the MR damper's linklaws force on (x0 + delta, v) stepped
    offline from the plant's samples, the cords as before; the cells read negative forces in
    compression; the actuators carry what the cells read."""
    sc = load(name)
    plant = MujocoPlant(sc)
    links = sc.links
    n, steps = links.n, 2048
    u = _swing_command(steps)
    lam_true, actuator, delta, rate = (np.empty((steps, n)) for _ in range(4))
    for k in range(steps):
        # the sample the law steps on in this control step (the tendons before the physics)
        delta[k], rate[k] = plant.cord_elongations(), plant.cord_elongation_rates()
        plant.step(u[k])
        lam_true[k] = plant.lam_true
        actuator[k] = plant.cord_tensions()
    assert plant.warnings() == {} and plant.stroke_clamped == 0
    dampers = list(links.dampers)
    if name == "mujoco-damper":
        c = np.array([links.law_fields[i]["damping"] for i in dampers])
        expected = c * rate[:, dampers]
    else:
        (i,) = dampers
        law = linklaws.build_law("mr_damper", links.law_fields[i], "mr")
        ref = linklaws.LinkLaws([law])
        expected = np.empty((steps, 1))
        expected[0] = ref.reset(delta[0, [i]] + law.x0, rate[0, [i]])
        for k in range(1, steps):
            expected[k] = ref.step(delta[k, [i]] + law.x0, rate[k, [i]])
    swing = np.ptp(lam_true[:, dampers], axis=0)
    # One physics step per control step: the cells read the forces MuJoCo computed at the
    # start of the step, at the law's own sample.
    to_law = np.abs(lam_true[:, dampers] - expected).max()
    to_actuator = np.abs(lam_true[:, dampers] - actuator[:, dampers]).max()
    print(f"{name}: damper swing {swing} N; cells against the law {to_law:.4f} N, against "
          f"the actuators {to_actuator:.4f} N")
    assert np.all(swing > 1.0)  # measured 9.5-14 N (dashpots), 110 N (MR)
    assert np.all(lam_true[:, dampers].min(axis=0) < 0)  # compression reads negative
    # measured 0.066-0.067 N: the cells' 0.1 kg live mass times the table's acceleration
    assert to_actuator < 0.1
    # measured 0.16 N of 14 N (dashpots), 0.14 N of 110 N (MR): MuJoCo applies the native
    # k_n, c_n at the physics step's own state, one physics step after the sample the law
    # (and this oracle) saw; a damper without its native part or with a wrong sign would be
    # off by its whole swing
    assert to_law < 0.05 * swing.min()


@pytest.mark.parametrize("dof", [0, 1])
def test_twin_pendulum_modes_have_the_stated_damping_ratio(dof):
    """Free decay of the twin of ``mujoco-damper`` from the x (y) pendulum mode's shape of the
    linearization: the log decrement of successive peaks gives the damping ratio 0.20 the
    dampers' c were chosen for (bench/scenarios.py, scripts/damper_design.py); without the
    dampers the NS's own 0.097 (both)."""
    design = _design()
    sc = load("mujoco-damper", ["run.plant=\"twin\"", "ns.load_x=0", "ns.load_y=0"])
    M, C, K = design.linear_model(sc)
    values, vectors = eigh(K, M)
    slow = [j for j in range(6) if values[j] < (2 * np.pi * 1.0) ** 2]
    j = max(slow, key=lambda j: abs(vectors[dof, j]) / np.abs(vectors[:, j]).sum())
    q0 = vectors[:, j] / vectors[dof, j] * 0.01
    run = simulate_twin(sc, steps=round(7.0 / DT), q0=q0)
    assert int(run["warnings"]) == 0
    x = run["q"][:, dof]
    peaks = [k for k in range(1, len(x) - 1) if x[k - 1] < x[k] >= x[k + 1] and x[k] > 0]
    decrement = np.log(x[peaks][:-1] / x[peaks][1:])
    zeta = decrement / np.sqrt(4 * np.pi ** 2 + decrement ** 2)
    print(f"dof {dof}: peaks at {np.array(peaks) * DT} s, zeta {zeta}")
    assert len(zeta) >= 2
    # measured 0.19998-0.20002 (the linearization's 0.2000; 10 mm is small for the cords)
    assert np.allclose(zeta, 0.20, atol=0.002)
    # the damper force is the dashpot's: peaks of about c v (measured 6.1 N)
    assert np.abs(run["lam"][:, list(sc.links.dampers)]).max() > 1.0


def test_twin_mr_damper_dissipates():
    """The twin of ``mujoco-mr`` under the pulse: the MR link's force-velocity loop dissipates
    (the work it does on the box is negative) and it decays faster than without it."""
    sc = load("mujoco-mr", ["run.plant=\"twin\"", "run.duration=6.0"])
    run = simulate_twin(sc)
    (i,) = sc.links.dampers
    bare = simulate_twin(load("twin", ["run.duration=6.0", "cords.law=\"linear\"",
                                       "cords.damping=0.0"]))
    assert int(run["warnings"]) == 0
    x, x_bare = run["q"][:, 0], bare["q"][:, 0]
    late = slice(round(4.0 / DT), None)
    print(f"mr: late x amplitude {np.ptp(x[late]):.5f} m against {np.ptp(x_bare[late]):.5f} m "
          f"bare; damper force {np.ptp(run['lam'][:, i]):.1f} N peak to peak")
    # measured 0.017 m against 0.060 m bare (the MR force 147 N peak to peak)
    assert np.ptp(x[late]) < 0.7 * np.ptp(x_bare[late])


# -- bad input through the CLI ---------------------------------------------------------------

def _toml(extra_link: str) -> str:
    cords = "\n".join(f'[[specimen.links]]\nname = "{c["name"]}"\nanchor = {list(c["anchor"])}'
                      for c in paper_cords())
    return f'base = "mujoco"\n[cords]\nlaw = "linear"\n{cords}\n[[specimen.links]]\n{extra_link}\n'


BAD = [
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "viscous"\nalpha = 3.0',
     "specimen.links[4].alpha", "must be <= 2"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "viscous"\nalpha = 0.0',
     "specimen.links[4].alpha", "must be > 0"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "viscous"\ndamping = -5.0',
     "specimen.links[4].damping", "must be >= 0"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "mr_damper"\nvoltage = 3.0',
     "specimen.links[4].voltage", "must be <= 2.25"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "mr_damper"\n'
     'voltage_schedule = [[1.0, 2.5]]', "specimen.links[4].voltage_schedule[0]", "2.25"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "mr_damper"\nbeta = 4e6',
     "specimen.links[4].beta", "must not exceed gamma = 3.63e+06"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "mr_damper"\n'
     'voltage_schedule = [[1.0, 1.0], [0.5, 2.0]]', "specimen.links[4].voltage_schedule[1]",
     "increasing"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "linear"\nalpha = 1.0',
     "specimen.links[4].alpha", "takes no alpha"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "viscous"\n'
     'pretension = 10.0', "specimen.links[4].pretension", "takes no pretension"),
    ('name = "d"\nanchor = [0.6, 0, 0]\nfixed = [1.6, 0, 0]\nlaw = "viscous"\nvoltage = 1.0',
     "specimen.links[4].voltage", "it is a field of mr_damper"),
]


@pytest.mark.parametrize("link, key, message", BAD, ids=[f"{k}: {m}" for _, k, m in BAD])
def test_bad_damper_input_exits_2_naming_the_link_and_field(tmp_path, link, key, message):
    """``python -m bench run FILE``: exit 2, one line naming ``specimen.links[i].<field>``, the
    link's name and what is wrong; nothing runs (no output folder)."""
    path = tmp_path / "bad.toml"
    path.write_text(_toml(link))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", str(path), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert key in lines[0] and message in lines[0] and "'d'" in lines[0], lines[0]
    assert not out.exists()


def test_damper_design_script_gives_the_scenarios_ratio(capsys):
    """scripts/damper_design.py: its smoke mode runs, and the scenario's c give its
    linearization the stated 0.20 in both pendulum modes (the c are its output, rounded to
    0.01 N s/m: measured 0.20000 +- 1e-5)."""
    design = _design()
    assert design.main(["--smoke"]) == 0
    assert "no dampers" in capsys.readouterr().out
    sc = load("mujoco-damper")
    for dof in (0, 1):
        frequency, zeta = design.pendulum_ratio(sc, dof)
        assert 0.44 < frequency < 0.45
        assert zeta == pytest.approx(0.20, abs=1e-4)


def test_cord_law_steps_the_dampers_as_linklaws_does():
    """CordLaw on a specimen of cords, an MR damper with a voltage schedule and a power-law
    damper (alpha 0.5): the dampers' tensions are linklaws.LinkLaws' on the same samples (the
    MR one on x0 + delta), the command switches at the scheduled time, and the offset closes
    the native split T = k_n delta + c_n v + offset on the link's own delta."""
    links = paper_cords() + (
        {"name": "mr", "anchor": (0.6, 0.0, 0.0), "fixed": (1.6, 0.0, 0.0), "law": "mr_damper",
         "voltage": 0.5, "voltage_schedule": ((0.5, 2.0),), "force_scale": 0.1},
        {"name": "fv", "anchor": (0.0, 0.6, 0.0), "fixed": (0.0, 1.6, 0.0), "law": "viscous",
         "damping": 400.0, "alpha": 0.5})
    sc = load("twin", extra={"specimen": {"links": links}})
    law = CordLaw(sc)
    mr, fv = 4, 5
    ref = linklaws.LinkLaws([linklaws.build_law("mr_damper", sc.links.law_fields[mr], "a"),
                             linklaws.build_law("viscous", sc.links.law_fields[fv], "b")])
    shift = np.array([ref.laws[0].x0, 0.0])
    t = np.arange(round(1.0 / DT)) * DT
    delta = np.zeros((len(t), 6))
    delta[:, mr] = 0.01 * np.sin(2 * np.pi * 2.0 * t)
    delta[:, fv] = 0.005 * np.sin(2 * np.pi * 1.5 * t)
    rate = np.gradient(delta, DT, axis=0)
    got, want, commands = np.empty((len(t), 2)), np.empty((len(t), 2)), np.empty(len(t))
    for k in range(len(t)):
        got[k] = law.step(delta[k], rate[k])[[mr, fv]]
        commands[k] = law.dampers.command[0]
        sample = delta[k, [mr, fv]] + shift
        want[k] = (ref.reset if k == 0 else ref.step)(sample, rate[k, [mr, fv]])
        split = (law.native_k * delta[k] + law.native_c * rate[k] + law.offset)[[mr, fv]]
        assert np.allclose(split, got[k], rtol=0, atol=1e-9)
    assert np.array_equal(got, want)  # the same kernels on the same samples
    # the command of step k + 1 is the schedule's at k DT: 2 V from the step after 0.5 s
    assert commands[round(0.5 / DT)] == 0.5 and commands[round(0.5 / DT) + 1] == 2.0
    assert np.ptp(got, axis=0).min() > 1.0
