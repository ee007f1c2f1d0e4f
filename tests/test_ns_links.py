"""The NS interface and the predictive links for any layout (bench/ns/model.py "The layout").

Independent oracles:

- MuJoCo's own rigid-body dynamics: the NS box as a free body hanging on 3, 6 and 8 links
  (spatial tendons from sites at the bench anchors to world sites at the fixed anchors), each
  pulled by a known constant tension (an actuator of unit gain on the tendon); its qacc from
  ``mj_forward``, mapped to the Euler-rate coordinates of the NS, against the NS acceleration
  with lam = -tension at random poses, speeds, tensions and loads;
- the paper's generated four-cord code: the generic per-link path given the paper's four cords
  as explicit links reproduces it;
- central finite differences: K and C of the generic path, d tension/dq, K_ps and G;
- energy: the monolithic reference of a 3-link layout, undamped and unloaded, conserves the
  kinetic + gravitational + link potential energy to the order of RK4.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench import scenarios
from bench.config import DT, Scenario
from bench.ns import generated as gen
from bench.ns import reference
from bench.ns.model import (NumericalSubstructure, acceleration, cord_link_parameters,
                            cord_parameters, cord_state, cord_terms, layout_parameters,
                            linear_terms, load_parameters, terms)
from bench.plants.ideal import IdealPlant
from bench.ps.model import PredictiveCords, link_elongations

SEED = 20261
#: Random states per layout (positions +-0.1 m, angles +-0.3 rad, speeds +-0.5 m/s or rad/s,
#: as tests/test_ns_model.py).
N_STATES = 8
EPS = np.finfo(float).eps
#: Central-difference step and the factor on the rounding bound eps |r| / h, as in
#: tests/test_ns_model.py (truncation h^2/6 |r'''| is negligible at h = 1e-6).
H_FD = 1e-6
FD_ROUNDING_FACTOR = 3.0


def _hexagon(radius: float, phase: float, n: int = 6) -> list[list[float]]:
    return [[radius * math.cos(phase + 2 * math.pi * i / n),
             radius * math.sin(phase + 2 * math.pi * i / n), 0.0] for i in range(n)]


def _layouts() -> dict[int, list[dict]]:
    """Specimen layouts of 3, 6 and 8 links (``specimen.links`` tables), each restraining the
    box at q = 0 (bench.rig.resolve checks it):

    - 3: a triangle of cords up to the support point O (the README's example);
    - 6: a hexagon of cords up to a hexagon of fixed anchors at the support's height, twisted
      by +-25 degrees in turn (a Stewart-like layout: the links restrain the rotations too);
    - 8: four cords from the box's corners up to O and four links from points of the top face
      down to the floor beside the box, of different stiffnesses, pretensioned by 300 N (the
      cords up take the rest of the weight).
    """
    l = Scenario().ns.support_height
    floor = -Scenario().hexapod.surface_height
    three = [{"name": name, "anchor": anchor} for name, anchor in
             zip("abc", ([0.5, 0.0, 0.0], [-0.25, 0.433, 0.0], [-0.25, -0.433, 0.0]))]
    twist = [math.radians(25.0) * (-1) ** i for i in range(6)]  # alternating: no net yaw
    fixed6 = [[0.3 * math.cos(math.pi * i / 3 + t), 0.3 * math.sin(math.pi * i / 3 + t), l]
              for i, t in enumerate(twist)]
    six = [{"name": f"h{i}", "anchor": a, "fixed": o}
           for i, (a, o) in enumerate(zip(_hexagon(0.5, 0.0), fixed6))]
    corners = [[-0.5, 0.55, 0.0], [0.5, 0.55, 0.0], [0.5, -0.55, 0.0], [-0.5, -0.55, 0.0]]
    eight = [{"name": f"up{i}", "anchor": a} for i, a in enumerate(corners)]
    eight += [{"name": f"down{i}", "anchor": [0.3 * a[0], 0.3 * a[1], 0.0],
               "fixed": [1.2 * a[0], 1.1 * a[1], floor], "stiffness": 2000.0 + 500.0 * i,
               "pretension": 300.0}
              for i, a in enumerate(corners)]
    return {3: three, 6: six, 8: eight}


LAYOUTS = _layouts()


def _tripod() -> list[dict]:
    """Three cords from the triangle of LAYOUTS[3] up to three fixed anchors 0.3 m from the
    axis above them (not one point): tensioned like a trifilar pendulum they restrain yaw
    without the NS's yaw spring, which the energy test must switch off."""
    l = Scenario().ns.support_height
    return [{"name": link["name"], "anchor": link["anchor"],
             "fixed": [0.6 * link["anchor"][0], 0.6 * link["anchor"][1], l]}
            for link in LAYOUTS[3]]


def _scenario(n: int | str, **ns) -> Scenario:
    tables = {"specimen": {"links": _tripod() if n == "tripod" else LAYOUTS[n]}}
    if ns:
        tables["ns"] = ns
    return scenarios.replace(Scenario(), tables)


@pytest.fixture(scope="module", params=sorted(LAYOUTS))
def layout(request) -> Scenario:
    return _scenario(request.param)


def _states(n_links: int, n: int = N_STATES, seed: int = SEED):
    """(q, u, a, lam, loads) at n random states, fixed seed."""
    rng = np.random.default_rng(seed + n_links)
    for _ in range(n):
        yield (np.concatenate([rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.3, 0.3, 3)]),
               rng.uniform(-0.5, 0.5, 6), rng.uniform(-0.5, 0.5, 6),
               rng.uniform(-2000.0, -1000.0, n_links), rng.uniform(-300.0, 300.0, 2))


def _central_jacobian(func, x, h=H_FD):
    cols = [(func(x + h * e) - func(x - h * e)) / (2 * h) for e in np.eye(len(x))]
    return np.stack(cols, axis=-1)


def _terms(p, pl, q, u, n, loads=(0.0, 0.0)):
    M, f, J = np.zeros((6, 6)), np.zeros(6), np.zeros((n, 6))
    terms(p, pl, q, u, loads[0], loads[1], M, f, J)
    return M, f, J


def _ns_acceleration(scenario: Scenario, q, u, lam, loads):
    ns = NumericalSubstructure(scenario)
    n = scenario.links.n
    out = np.zeros(6)
    acceleration(ns.p, ns.pl, q, u, lam, loads[0], loads[1], np.zeros((6, 6)), np.zeros(6),
                 np.zeros((n, 6)), out)
    return out


# ------------------------------------------------------------------ MuJoCo oracle


def _box_on_links_mjcf(scenario: Scenario) -> str:
    """The NS box as a free body (frame at the centre of mass C, axes a_x, a_y, a_z) with a
    site at each bench anchor (r + h/2 a_z from C), a world site at each fixed anchor (world
    origin = the support point O, as the NS frame N), and per link a spatial tendon between
    them pulled by a ``general`` actuator of unit gain: its force is ctrl along the tendon's
    length, so ctrl = -tension pulls the anchor towards the fixed point."""
    ns, links = scenario.ns, scenario.links
    m, w, b, h, l = ns.mass, ns.width, ns.depth, ns.height, ns.support_height
    inertia = m / 12 * np.array([b * b + h * h, w * w + h * h, w * w + b * b])
    diag = " ".join(f"{v:.17g}" for v in inertia)

    def xyz(v):
        return " ".join(f"{c:.17g}" for c in v)

    sites = "\n".join(f'      <site name="p_{i}" pos="{xyz(r + [0.0, 0.0, h / 2])}"/>'
                      for i, r in enumerate(links.anchors))
    fixed = "\n".join(f'    <site name="o_{i}" pos="{xyz(o)}"/>'
                      for i, o in enumerate(links.fixed_ns))
    tendons = "\n".join(f'    <spatial name="link_{i}">\n      <site site="p_{i}"/>\n'
                        f'      <site site="o_{i}"/>\n    </spatial>' for i in range(links.n))
    actuators = "\n".join(f'    <general name="pull_{i}" tendon="link_{i}" gainprm="1"/>'
                          for i in range(links.n))
    return f"""<mujoco model="ns_box_links">
  <option timestep="{DT:.17g}" integrator="RK4" gravity="0 0 {-ns.gravity:.17g}">
    <flag contact="disable"/>
  </option>
  <worldbody>
{fixed}
    <body name="box" pos="0 0 {-l - h / 2:.17g}">
      <freejoint name="box_free"/>
      <inertial pos="0 0 0" mass="{m:.17g}" diaginertia="{diag}"/>
{sites}
    </body>
  </worldbody>
  <tendon>
{tendons}
  </tendon>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


def _euler_rate_columns(angles: np.ndarray) -> np.ndarray:
    """E (3,3): omega = E dq_angles for the space-fixed X-Y-Z angles (R = Rz Ry Rx); columns
    Rz Ry n_x, Rz n_y, n_z."""
    _, theta, psi = angles
    rz = Rotation.from_euler("z", psi).as_matrix()
    ry = Rotation.from_euler("y", theta).as_matrix()
    return np.column_stack([rz @ ry @ [1.0, 0.0, 0.0], rz @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def _mujoco_acceleration(model, data, scenario: Scenario, q, u, tension, loads) -> np.ndarray:
    """qdd (6,) of the NS coordinates from MuJoCo's qacc at the NS state (q, u)."""
    ns = scenario.ns
    h, l = ns.height, ns.support_height
    rot = Rotation.from_euler("xyz", q[3:])
    R = rot.as_matrix()  # columns a_x, a_y, a_z in N
    E = _euler_rate_columns(q[3:])
    omega = E @ u[3:]  # world frame
    rho = R[:, 2] * h / 2  # from C to T
    top = np.array([q[0], q[1], q[2] - l])
    data.qpos[:3] = top - rho
    data.qpos[3:7] = rot.as_quat(scalar_first=True)
    data.qvel[:3] = u[:3] - np.cross(omega, rho)
    data.qvel[3:6] = R.T @ omega  # the free joint's angular velocity is in body axes
    data.ctrl[:] = -tension
    data.qfrc_applied[:] = 0.0
    data.qfrc_applied[0] = loads[0]  # f_x, f_y at C (world translational dofs)
    data.qfrc_applied[1] = loads[1]
    data.qfrc_applied[5] = -ns.yaw_stiffness * q[5]  # -k_psi q_psi a_z in body axes (eq. (5))
    mujoco.mj_forward(model, data)
    acc_c, alpha = data.qacc[:3].copy(), R @ data.qacc[3:6]
    acc_top = acc_c + np.cross(alpha, rho) + np.cross(omega, np.cross(omega, rho))
    # alpha = E qdd + dE/dt qd: d(Rz Ry n_x)/dt = psi' n_z x e_phi + theta' e_theta x e_phi,
    # d(Rz n_y)/dt = psi' n_z x e_theta
    dphi, dtheta, dpsi = u[3:]
    e_phi, e_theta, e_psi = E.T
    e_dot = (dphi * (dpsi * np.cross(e_psi, e_phi) + dtheta * np.cross(e_theta, e_phi))
             + dtheta * dpsi * np.cross(e_psi, e_theta))
    return np.concatenate([acc_top, np.linalg.solve(E, alpha - e_dot)])


def _mujoco_model(scenario: Scenario):
    model = mujoco.MjModel.from_xml_string(_box_on_links_mjcf(scenario))
    assert model.nq == 7 and model.nu == scenario.links.n
    model.dof_damping[:3] = scenario.ns.damping_translational
    model.dof_damping[3:6] = scenario.ns.damping_rotational
    return model, mujoco.MjData(model)


#: MuJoCo's qacc against the NS acceleration: the same rigid body evaluated by two routes
#: (MuJoCo's composite rigid body and spatial tendons, the Kane model's generated code) differ
#: by rounding only (measured, relative to max |qdd|: 1.7e-15, 2.0e-15 and 1.5e-15 for the 3-,
#: 6- and 8-link layouts, 1.4e-16 for the paper's four cords); 1e-14. A model difference (an
#: anchor moved by 1 mm) shows at 3e-3.
TOL_MUJOCO = 1e-14


@pytest.mark.parametrize("n_links", sorted(LAYOUTS))
def test_ns_acceleration_equals_mujoco_free_body_on_links(n_links):
    scenario = _scenario(n_links)
    model, data = _mujoco_model(scenario)
    rng = np.random.default_rng(SEED + 100 + n_links)
    worst = 0.0
    for q, u, _, lam, loads in _states(n_links):
        tension = -lam + rng.uniform(-200.0, 200.0, n_links)
        want = _mujoco_acceleration(model, data, scenario, q, u, tension, loads)
        got = _ns_acceleration(scenario, q, u, -tension, loads)
        scale = np.abs(want).max()
        assert scale > 0.1  # the box really accelerates (m/s^2 or rad/s^2)
        worst = max(worst, np.abs(got - want).max() / scale)
    assert all(w.number == 0 for w in data.warning), "MuJoCo raised a warning"
    assert worst < TOL_MUJOCO, f"relative error {worst:.3g}"


def test_the_mujoco_oracle_sees_the_paper_layout_and_a_wrong_anchor():
    """The oracle itself: on the paper's four cords (generated code) it agrees to rounding, and
    a link anchor moved by 1 mm is seen far above the tolerance (the test can fail)."""
    scenario = Scenario()
    model, data = _mujoco_model(scenario)
    q, u, _, lam, loads = next(_states(4))
    tension = -lam
    want = _mujoco_acceleration(model, data, scenario, q, u, tension, loads)
    got = _ns_acceleration(scenario, q, u, lam, loads)
    assert np.abs(got - want).max() < TOL_MUJOCO * np.abs(want).max()
    model.site_pos[model.site("p_0").id, 0] += 1e-3
    moved = _mujoco_acceleration(model, data, scenario, q, u, tension, loads)
    assert np.abs(got - moved).max() > 1e-3 * np.abs(want).max()  # measured: 3.1e-3


# ------------------------------------------------------------------ generic == paper's code


def _paper_as_links() -> np.ndarray:
    """The paper's four cords as an explicit link table (m = 4 rows): the generic path."""
    links = Scenario().links
    assert links.paper_layout
    return np.hstack([links.anchors, links.fixed_ns])


#: The generic per-link code and the paper's generated code compute the same expressions with
#: different common subexpressions: rounding only (measured, relative to each matrix's scale:
#: M and f 0, J 2.2e-16, K 2.8e-16, C 9.5e-17; the cords' J 2.7e-16, tension 1.3e-15, D 4.2e-16,
#: K_ps 4.4e-16).
TOL_SAME = 1e-14


def test_generic_path_reproduces_the_paper_code_for_its_four_cords():
    scenario = Scenario()
    ns = NumericalSubstructure(scenario)
    p, pl = ns.p, _paper_as_links()
    empty = layout_parameters(scenario.links)
    assert empty.shape == (0, 6)
    k = scenario.cords.stiffness
    pc = cord_parameters(scenario, k)
    pcl = np.column_stack([pl, np.full(4, k), np.full(4, scenario.pretension),
                           np.full(4, scenario.cord_rest_length)])
    for q, u, a, lam, loads in _states(4, n=20):
        M0, f0, J0 = _terms(p, empty, q, u, 4, loads)
        M1, f1, J1 = _terms(p, pl, q, u, 4, loads)
        np.testing.assert_array_equal(M1, M0)  # the same rigid-body expressions, same cse
        np.testing.assert_allclose(f1, f0, rtol=0, atol=TOL_SAME * np.abs(f0).max())
        np.testing.assert_allclose(J1, J0, rtol=0, atol=TOL_SAME)  # |J| <= 1
        K0, C0, K1, C1 = (np.zeros((6, 6)) for _ in range(4))
        linear_terms(p, empty, q, u, loads[0], loads[1], a, lam, K0, C0)
        linear_terms(p, pl, q, u, loads[0], loads[1], a, lam, K1, C1)
        np.testing.assert_allclose(K1, K0, rtol=0, atol=TOL_SAME * np.abs(K0).max())
        np.testing.assert_allclose(C1, C0, rtol=0, atol=TOL_SAME * np.abs(C0).max())
        paper = [np.zeros((4, 6)), np.zeros(4), np.zeros((4, 6)), np.zeros((6, 6))]
        generic = [np.zeros((4, 6)), np.zeros(4), np.zeros((4, 6)), np.zeros((6, 6))]
        cord_terms(pc, np.zeros((0, 9)), q, *paper)
        cord_terms(pc, pcl, q, *generic)
        for name, got, want in zip(("J", "tension", "D", "K_ps"), generic, paper):
            np.testing.assert_allclose(got, want, rtol=0, atol=TOL_SAME * np.abs(want).max(),
                                       err_msg=name)


# ------------------------------------------------------------------ linearizations vs FD


def test_generic_K_and_C_match_central_differences(layout):
    ns = NumericalSubstructure(layout)
    n = layout.links.n
    p, pl = ns.p, ns.pl
    for q, u, a, lam, loads in _states(n):
        K, C = np.zeros((6, 6)), np.zeros((6, 6))
        linear_terms(p, pl, q, u, loads[0], loads[1], a, lam, K, C)

        def residual(qq):
            M, f, J = _terms(p, pl, qq, u, n, loads)
            return M @ a + f + J.T @ lam

        M, f, J = _terms(p, pl, q, u, n, loads)
        size = (np.abs(M).max() * np.abs(a).max() + np.abs(f).max()
                + n * np.abs(J).max() * np.abs(lam).max())
        tol = FD_ROUNDING_FACTOR * EPS * size / H_FD  # measured: K 0.34x, C 0.15x eps |r| / h
        np.testing.assert_allclose(K, _central_jacobian(residual, q), rtol=0, atol=tol)
        np.testing.assert_allclose(
            C, _central_jacobian(lambda uu: _terms(p, pl, q, uu, n, loads)[1], u),
            rtol=0, atol=tol)


def test_generic_link_stiffness_and_gain_match_central_differences(layout):
    """d tension/dq, K_ps = -d(J^T tension)/dq and G = diag(k) J = -d tension/dq of the
    predictive links, each against central differences of the tensions."""
    n = layout.links.n
    cords = PredictiveCords(layout, stiffness_scale=0.8)
    np.testing.assert_array_equal(cords.stiffness, 0.8 * layout.links.stiffness)
    pc, pcl = cords.pc, cords.pcl
    assert pcl.shape == (n, 9)

    def tensions(qq):
        return cords.tensions(qq).copy()

    for q, *_ in _states(n):
        J, T, D, K_ps = np.zeros((n, 6)), np.zeros(n), np.zeros((n, 6)), np.zeros((6, 6))
        cord_terms(pc, pcl, q, J, T, D, K_ps)
        # the loop's cord_state and cord_terms: one |P Q| by two routes, k eps l0 ~ 1e-12 N
        # (measured: 1.8e-12 N)
        np.testing.assert_allclose(T, tensions(q), rtol=0, atol=1e-11)
        # the differenced terms are k |P Q| ~ k l0 and f0 (measured: 0.70x this estimate)
        size = np.abs(T).max() + np.max(cords.stiffness * layout.links.rest_length)
        tol = FD_ROUNDING_FACTOR * EPS * size / H_FD
        D_fd = _central_jacobian(tensions, q)
        np.testing.assert_allclose(D, D_fd, rtol=0, atol=tol)
        G = cords.update(q)
        np.testing.assert_allclose(-G, D_fd, rtol=0, atol=tol)
        np.testing.assert_array_equal(G, cords.stiffness[:, None] * cords.J)

        def generalized_force(qq):
            Jq, Tq = np.zeros((n, 6)), np.zeros(n)
            cord_state(pc, pcl, qq, Jq, Tq)
            return Jq.T @ Tq

        # measured: 1.12x this estimate
        tol_k = FD_ROUNDING_FACTOR * EPS * n * np.abs(J).max() * np.abs(T).max() / H_FD
        np.testing.assert_allclose(K_ps, -_central_jacobian(generalized_force, q),
                                   rtol=0, atol=tol_k)


# ------------------------------------------------------------------ geometry of the links


def test_link_elongations_follow_the_anchors(layout):
    """delta_i = |Q_i - P_i(q)| - l0_i with P_i = T + R r_i (scipy's rotation, an independent
    route), and J (n,6) of the NS at q maps qd to minus the links' length rate."""
    links = layout.links
    rng = np.random.default_rng(SEED + 7)
    q = np.column_stack([rng.uniform(-0.1, 0.1, (5, 3)), rng.uniform(-0.3, 0.3, (5, 3))])
    delta = link_elongations(layout, q)
    assert delta.shape == (5, links.n)
    for qk, dk in zip(q, delta):
        R = Rotation.from_euler("xyz", qk[3:]).as_matrix()
        points = qk[:3] + links.anchors @ R.T
        want = np.linalg.norm(links.fixed - points, axis=1) - links.rest_length
        np.testing.assert_allclose(dk, want, rtol=0, atol=2e-15)  # measured: 4.4e-16 m
    np.testing.assert_allclose(link_elongations(layout, np.zeros((1, 6))), 0.0, rtol=0,
                               atol=2e-15)  # rest lengths are the lengths at q = 0; 2.2e-16
    ns = NumericalSubstructure(layout)
    qk, u = q[0], rng.uniform(-0.5, 0.5, 6)
    _, _, J = _terms(ns.p, ns.pl, qk, u, links.n)
    h = 1e-6
    rate = (link_elongations(layout, (qk + h * u)[None])[0]
            - link_elongations(layout, (qk - h * u)[None])[0]) / (2 * h)
    # rounding eps l / h ~ 3e-10 m/s (measured: 1.7e-10)
    np.testing.assert_allclose(J @ u, -rate, rtol=0, atol=1e-9)


def test_paper_elongations_are_bit_identical_to_the_generated_cord_code():
    scenario = Scenario()
    rng = np.random.default_rng(SEED + 8)
    q = np.column_stack([rng.uniform(-0.1, 0.1, (20, 3)), rng.uniform(-0.3, 0.3, (20, 3))])
    pc = cord_parameters(scenario, 1.0)
    pc[4] = 0.0  # CORD_PARAMETERS: the pretension
    want = np.empty((20, 4))
    for k, pose in enumerate(q):
        gen.cord_state(pc, pose, np.empty((4, 6)), want[k])
    np.testing.assert_array_equal(link_elongations(scenario, q), want)


# ------------------------------------------------------------------ the NS, the plant, the reference


def test_ns_and_ideal_plant_are_sized_from_the_layout(layout):
    links = layout.links
    n = links.n
    ns = NumericalSubstructure(layout)
    ns.reset()
    assert ns.J.shape == (n, 6) and ns.lam.shape == (n,) and ns.pl.shape == (n, 6)
    np.testing.assert_array_equal(ns.lam, -links.pretension)
    # the pretensions hold the box at q = 0: qdd = 0 to the rounding of the balance of m g
    # ~ 5e3 N over the mass (measured: at most 2.7e-14 m/s^2)
    np.testing.assert_allclose(_ns_acceleration(layout, np.zeros(6), np.zeros(6), ns.lam,
                                                (0.0, 0.0)), 0.0, rtol=0, atol=1e-12)
    plant = IdealPlant(layout)
    plant.reset(0)
    # delta = 0 at q = 0: the rest length and the plant's length are the same |P Q| rounded by
    # two routes, k eps l0 ~ 1e-12 N (measured: 8e-13 N)
    np.testing.assert_allclose(plant.lam, links.pretension, rtol=0, atol=1e-11)
    command = np.array([0.01, -0.02, 0.005, 0.02, -0.01, 0.03])
    for _ in range(50):
        plant.step(command)
    cords = PredictiveCords(layout, stiffness_scale=1.0)
    np.testing.assert_array_equal(plant.lam, cords.tensions(plant.q))  # the predictive model
    assert np.abs(plant.lam - links.pretension).max() > 1.0  # the tensions did change
    assert cord_link_parameters(Scenario(), 1.0).shape == (0, 9)


def test_three_link_reference_stays_at_rest_without_load():
    scenario = scenarios.replace(_scenario("tripod", load_x=0.0, load_y=0.0),
                                 {"run": {"duration": 1.0}})
    run = reference.simulate(scenario)
    assert run["lam"].shape == (scenario.steps, 3)
    # the pretensions balance gravity to ~1e-12 N (least squares, bench/rig.py): the box moves
    # by at most a t^2 / 2 ~ 1e-15 m in 1 s (measured: 3.6e-16 m)
    assert np.abs(run["q"]).max() < 1e-12
    np.testing.assert_allclose(run["lam"], np.tile(-scenario.links.pretension, (scenario.steps, 1)),
                               rtol=1e-14)  # measured: 2.5e-16 (the rest length's rounding)


def _three_link_energy_drift(dt: float) -> tuple[float, float]:
    """(max |E(t) - E(0.8 s)|, max kinetic energy) of the undamped reference of the 3-link
    tripod with the yaw spring off (it has no potential, tests/test_reference.py), after a
    short strong pulse: E = kinetic + gravity + sum_i (f0_i delta_i + k_i delta_i^2 / 2)."""
    scenario = _scenario("tripod", damping_translational=0.0, damping_rotational=0.0,
                         yaw_stiffness=0.0, load_x=2000.0, load_y=-1500.0, pulse_center=0.3,
                         pulse_width=0.05)
    links = scenario.links
    p, pl, pc, pcl = reference.monolithic_parameters(scenario)
    lp = load_parameters(scenario.ns)
    steps = round(4.0 / dt)
    q, qd, lam = np.zeros((steps, 6)), np.zeros((steps, 6)), np.zeros((steps, 3))
    reference.simulate_nonlinear(p, pl, pc, pcl, lp, steps, dt, q, qd, lam)
    start = round(0.8 / dt)
    k, f0 = links.stiffness, links.pretension
    out = np.zeros(2)
    energy, kinetic = [], []
    for qk, uk, lk in zip(q[start:], qd[start:], lam[start:]):
        gen.energy(p, qk, uk, out)
        delta = (-lk - f0) / k
        kinetic.append(out[0])
        energy.append(out[0] + out[1] + np.sum(f0 * delta + 0.5 * k * delta * delta))
    assert np.abs(q[start:]).max(axis=0).min() > 1e-3  # every coordinate moves
    return np.abs(np.array(energy) - energy[0]).max(), max(kinetic)


def test_three_link_reference_conserves_energy_to_the_order_of_rk4():
    """The tripod's modes are those of the paper's layout in kind (0.47-1.6 Hz): RK4's relative
    energy error t w (w dt)^4 / 120 ~ 1e-9 at DT is a ceiling (as tests/test_reference.py).
    Measured over 3.2 s: drift 1.5e-11 J at DT, 1.7e-13 of the 84 J of kinetic energy; 1.9e-10
    J at 2 DT, a ratio of 13 (RK4: 2^4 = 16; the rounding floor eps E ~ 1e-12 J is near). The
    ratio must beat the 2^3 = 8 of a third-order method."""
    drift_coarse, kinetic = _three_link_energy_drift(2 * DT)
    drift_fine, _ = _three_link_energy_drift(DT)
    assert kinetic > 40.0  # a real motion; measured: 84.4 J
    assert drift_fine < 1e-12 * kinetic
    assert drift_coarse / drift_fine > 8.0, (drift_coarse, drift_fine)


def test_linearized_reference_of_a_layout_matches_central_differences(layout):
    """A of the linearized monolithic system (any layout) against central differences of the
    right-hand side the nonlinear reference integrates, and r0 = 0 (q = 0 is at rest)."""
    model = reference.linearize(layout)
    A, _, _ = model.state_matrices()
    p, pl, pc, pcl = reference.monolithic_parameters(layout)
    n = layout.links.n
    lp = load_parameters(layout.ns)
    lp[1:3] = 0.0  # no load (bench/ns/loads.py: [kind, load_x, load_y, ...])
    buffers = (np.zeros((6, 6)), np.zeros(6), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n),
               np.zeros(n), np.zeros((6, 6)))

    def xdot(x):
        out = np.zeros(12)
        reference._monolithic_derivative(p, pl, pc, pcl, lp, x, 0.0, *buffers, out)
        return out

    A_fd = np.column_stack([(xdot(H_FD * e) - xdot(-H_FD * e)) / (2 * H_FD) for e in np.eye(12)])
    size = 2 * layout.ns.mass * layout.ns.gravity + np.max(layout.links.stiffness)
    tol = FD_ROUNDING_FACTOR * EPS * np.abs(np.linalg.inv(model.M0)).max() * size / H_FD
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=tol)  # measured: 0.21x eps |r| / h
    weight = layout.ns.mass * layout.ns.gravity
    # the balance of the rig's pretensions, to rounding (measured: 3.4e-16 of m g)
    assert np.abs(model.r0).max() < 1e-13 * weight
    assert np.all(model.modal_frequencies() > 0.1)  # every DOF restrained


def _paper_links_explicit() -> Scenario:
    """The paper's four cords written out as ``specimen.links`` (the generic path)."""
    links = Scenario().links
    tables = [{"name": f"c{name}", "anchor": list(a), "fixed": list(o)}
              for name, a, o in zip(links.names, links.anchors, links.fixed)]
    return _scenario_of(tables)


def _scenario_of(tables: list[dict]) -> Scenario:
    return scenarios.replace(Scenario(), {"specimen": {"links": tables}})


def test_paper_cords_as_explicit_links_follow_the_paper_reference():
    """The default 10 s run of the monolithic reference, once through the paper's generated
    code and once through the generic code with the same four cords written out as links:
    the same motion to rounding (the two J differ by 2.2e-16; through 20480 RK4 steps of a
    lightly damped swing, measured: 1.6e-16 m or rad against |q| up to 0.07, and 4.5e-12 N of
    1.7e3 N in lam)."""
    explicit = _paper_links_explicit()
    assert not explicit.links.paper_layout
    np.testing.assert_array_equal(explicit.links.pretension, Scenario().links.pretension)
    paper = reference.simulate(Scenario())
    generic = reference.simulate(explicit)
    assert np.abs(paper["q"]).max() > 0.05
    np.testing.assert_allclose(generic["q"], paper["q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(generic["lam"], paper["lam"], rtol=0, atol=1e-10)


#: Heun's RK2 at DT driven by the reference's interface force (as tests/test_ns_model.py, where
#: the paper's layout gives 1.3e-7): truncation O(DT^2); measured 1.5e-7 for the tripod.
TOL_RK2 = 3e-7


def test_ns_rk2_on_a_tripod_driven_by_the_reference_force_reproduces_it():
    scenario = scenarios.replace(_scenario("tripod"), {"ns": {"integrator": "rk2"}})
    ref = reference.simulate(scenario)
    ns = NumericalSubstructure(scenario)
    ns.reset()
    np.testing.assert_allclose(ns.lam, ref["lam"][0], rtol=1e-14)  # -f0 at rest
    err = np.zeros(6)
    for k in range(scenario.steps - 1):
        ns.step(k, ref["lam"][k + 1])
        err = np.maximum(err, np.abs(ns.q - ref["q"][k + 1]))
    assert np.abs(ref["q"]).max() > 0.05  # a real motion was compared
    assert err.max() < TOL_RK2, err
