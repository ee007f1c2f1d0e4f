"""The specimen as data (bench/rig.py): layouts resolved from the scenario, their derived
numbers against hand calculations, and bad layouts refused before anything runs."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from bench import rig, scenarios
from bench.errors import ConfigError


def links_arg(links: list[dict]) -> str:
    """A ``--set specimen.links=[...]`` value in TOML inline-table syntax."""
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)
    tables = ["{" + ", ".join(f"{k} = {value(v)}" for k, v in link.items()) + "}"
              for link in links]
    return "specimen.links=[" + ", ".join(tables) + "]"


def test_the_default_is_the_papers_four_cords():
    """Paper eqs (8), (9), (A.3)-(A.4): corners of the w x b rectangle, l0 = |P_i O|,
    f0 = m g l0 / (4 l), to the last bit of the formulas as the paper writes them."""
    sc = scenarios.load("mujoco")
    links, ns = sc.links, sc.ns
    assert links.paper_layout and links.n == 4 and links.names == ("1", "2", "3", "4")
    l0 = math.sqrt((ns.width / 2) ** 2 + (ns.depth / 2) ** 2 + ns.support_height ** 2)
    f0 = ns.mass * ns.gravity * l0 / (4 * ns.support_height)
    assert np.all(links.rest_length == l0)  # measured: bit-identical
    assert np.all(links.pretension == f0)  # measured: bit-identical
    assert sc.pretension == f0 and sc.cord_rest_length == l0
    np.testing.assert_array_equal(links.anchors[:, :2],
                                  [[-0.5, 0.55], [0.5, 0.55], [0.5, -0.55], [-0.5, -0.55]])
    np.testing.assert_array_equal(links.fixed_ns, np.zeros((4, 3)))


@pytest.mark.parametrize("count", [3, 6, 8])
def test_a_ring_shares_the_weight_equally(count):
    """Equal cords on a ring up to O: by symmetry each carries m g l0 / (n l) (paper eq. (8)
    for n cords), and the solved equilibrium holds: sum t_i u_i = m g e_z."""
    sc = scenarios.load("mujoco", [links_arg(list(scenarios.ring_of_links(count)))])
    links, ns = sc.links, sc.ns
    l0 = links.rest_length[0]
    np.testing.assert_allclose(links.pretension, ns.mass * ns.gravity * l0
                               / (count * ns.support_height), rtol=1e-14)  # measured: 0
    units = (links.fixed - links.anchors) / links.rest_length[:, None]
    np.testing.assert_allclose(units.T @ links.pretension, [0, 0, ns.mass * ns.gravity],
                               atol=1e-9)  # measured: < 1e-12 N


def test_an_uneven_layout_is_balanced_by_least_squares():
    """Three cords to three different fixed points, their lines meeting at one point above the
    centre of mass (else no tensions can cancel the moments): the solved pretensions hold
    the weight and cancel the moments about T (six equations, checked by hand here)."""
    meet = np.array([0.0, 0.0, 1.3])
    anchors = [np.array(a) for a in ([0.5, 0.0, 0.0], [-0.3, 0.45, 0.0], [-0.3, -0.45, 0.0])]
    reach = (0.6, 0.8, 0.7)  # share of the way to the meeting point
    links_in = [{"name": name, "anchor": a.tolist(), "fixed": (a + s * (meet - a)).tolist()}
                for name, a, s in zip("abc", anchors, reach)]
    sc = scenarios.load("mujoco", [links_arg(links_in)])
    links, ns = sc.links, sc.ns
    units = (links.fixed - links.anchors) / links.rest_length[:, None]
    force = units.T @ links.pretension
    moment = np.cross(links.anchors, units * links.pretension[:, None]).sum(axis=0)
    weight = ns.mass * ns.gravity
    # The centre of mass lies below T: gravity has no moment about T at q = 0.
    assert np.all(links.pretension > 0)
    np.testing.assert_allclose(force, [0, 0, weight], atol=1e-8 * weight)  # measured: 1e-12
    np.testing.assert_allclose(moment, 0, atol=1e-8 * weight)  # measured: 1e-12


def test_cords_keys_set_every_link_that_sets_nothing():
    base = list(scenarios.ring_of_links(3))
    base[1] = dict(base[1], stiffness=5000.0)
    sc = scenarios.load("mujoco", [links_arg(base), "cords.stiffness=12000",
                                   "cords.damping=12"])
    np.testing.assert_array_equal(sc.links.stiffness, [12000.0, 5000.0, 12000.0])
    np.testing.assert_array_equal(sc.links.damping, [12.0, 12.0, 12.0])
    assert sc.links.laws == ("hysteretic",) * 3  # the mujoco scenario's cords.law


def test_the_specimen_round_trips_through_metrics_json():
    sc = scenarios.load("mujoco-three-cords")
    again = scenarios.from_dict(json.loads(json.dumps(sc.to_dict())))
    np.testing.assert_array_equal(again.links.anchors, sc.links.anchors)
    assert again.links.names == sc.links.names
    assert scenarios.replace(sc, {"cords": {"stiffness": 9000.0}}).links.n == 3


def test_the_restraint_check_sees_a_free_yaw():
    """Cords that all meet at O, directly above the centre of mass, cannot resist a turn about
    the vertical through O (no length and no height changes): the paper adds its yaw spring
    k_psi for this (eq. (5)). Without it the stiffness at q = 0 is singular in yaw and the
    layout is refused; with it the same layout passes, so the check can pass as well as fail."""
    ring = links_arg(list(scenarios.ring_of_links(3)))
    with pytest.raises(ConfigError, match=r"specimen.links: the layout does not restrain yaw"):
        scenarios.load("mujoco", [ring, "ns.yaw_stiffness=0"])
    held = scenarios.load("mujoco", [ring])
    K = rig.stiffness_at_rest(held.links, held.ns)
    assert K[5, 5] == pytest.approx(held.ns.yaw_stiffness, rel=1e-6)  # measured: 2e-9
    assert np.linalg.eigvalsh(K).min() > 0


BAD = [
    ([{"name": "a", "anchor": [0.5, 0, 0], "law": "rubber"}], r"specimen\.links\[0\]\.law"),
    ([{"name": "a", "anchor": [0.5, 0, 0], "fixed": [0.5, 0, 0]}],
     r"specimen\.links\[0\]\.fixed: link 'a' is 0 m long"),
    ([{"name": "a", "anchor": [0.5, 0, 0]}, {"name": "b", "anchor": [0.5, 0.001, 0]},
      {"name": "c", "anchor": [-0.5, 0, 0]}],
     r"specimen\.links\[1\]\.anchor: links 'a' and 'b' have coincident bench anchors"),
    ([{"name": "a", "anchor": [0.5, 0, 0]}, {"name": "a", "anchor": [-0.5, 0, 0]}],
     r"specimen\.links\[1\]\.name: link 'a' is named twice"),
    ([{"name": "a b", "anchor": [0.5, 0, 0]}], r"specimen\.links\[0\]\.name"),
    ([{"name": "a", "anchor": [0.5, 0]}], r"specimen\.links\[0\]\.anchor"),
    ([{"name": "a", "anchor": [0.5, 0, 0], "stiffness": -1.0}],
     r"specimen\.links\[0\]\.stiffness: must be > 0"),
    ([{"name": "a", "anchor": [0.5, 0, 0], "colour": "red"}], r"specimen\.links\[0\]\.colour"),
    ([{"name": str(i), "anchor": [0.3 * math.cos(i), 0.3 * math.sin(i), 0]} for i in range(17)],
     r"specimen\.links: at most 16 entries"),
    # One cord cannot hold the box upright at q = 0 unless it hangs straight above T.
    ([{"name": "a", "anchor": [0.5, 0, 0]}], r"specimen\.links: the links cannot hold the box"),
]


@pytest.mark.parametrize("links, message", BAD, ids=[m for _, m in BAD])
def test_bad_layouts_are_refused_naming_the_link_and_field(links, message):
    with pytest.raises(ConfigError, match=message):
        scenarios.load("mujoco", [links_arg(links)])


def test_a_bad_layout_exits_2_with_one_line_from_the_command_line(tmp_path):
    """As a user meets it: a TOML scenario with a zero-length link, through the real CLI."""
    path = tmp_path / "bad.toml"
    path.write_text('base = "mujoco"\n[[specimen.links]]\nname = "left"\nanchor = [0.5, 0, 0]\n'
                    'fixed = [0.5, 0, 0]\n')
    out = subprocess.run([sys.executable, "-m", "bench", "run", str(path), "--out",
                          str(tmp_path / "run")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "specimen.links[0].fixed" in lines[0] and "'left'" in lines[0]
    assert not (tmp_path / "run").exists()
