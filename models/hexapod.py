"""The mujoco plant's MJCF: a Stewart-platform hexapod table carrying the test bench, four load
cells, four bungee cords up to the support point O, and the scene around it.

Everything is generated from a :class:`bench.config.Scenario` (geometry, masses, servo gains,
cord law), so each number lives in one place, the configuration; ``models/README.md`` says
where each one comes from. The layout (z up, x longitudinal)::

                    O  support_point (ns.support_height above the table surface)
               .´ /   \\ `.          cords: tendons cord_i from cord_anchor_i up to O,
             .´  /     \\  `.        driven by the cord_i actuators (the cord law's force)
    P4 ---- P1 ------------- P2 ---- P3     load_cell_i bodies on the test bench, force sensors
    ========= table (free body, origin at the table-surface centre) =========
        \\    /         \\      /      six legs: universal joint at the base (two hinges),
         \\  /           \\    /       prismatic stroke with a PID position servo, spherical
    ======base joints on a circle on the floor======   joint at the plate (a connect equality)

Kinematics of the legs (inverse, and forward by Newton iteration) live here too, in
:class:`HexapodKinematics`, so that the model and the plant share one geometry.

Regenerate the packaged ``models/scene.xml`` (the default ``mujoco`` scenario) with
``python scripts/write_scene.py``; tests/test_models.py checks that it is up to date.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from bench.config import CELL_NAMES, HexapodConfig, Scenario
from bench.errors import ConfigError

#: Largest leg stroke as a share of the shortest neutral leg length (assumed, see
#: hexapod_geometry).
MAX_STROKE_SHARE = 0.4
#: Largest admissible condition number of the leg Jacobian at the neutral pose (assumed;
#: the default layout has 1.8).
MAX_JACOBIAN_CONDITION = 1e3

#: Leg names, in the order of the leg arrays everywhere (leg lengths, servos, joints).
LEG_NAMES = ("1", "2", "3", "4", "5", "6")
#: Name of the packaged scene of the default scenario.
SCENE_FILE = "scene.xml"
#: Half extent of the table plate, m (assumed: carries the 1000 x 1100 mm load-cell layout).
PLATE_HALF = 0.8
#: Height of the test bench frame above the plate, m (assumed).
BENCH_HEIGHT = 0.1
#: Thickness of the table plate, m (assumed).
PLATE_THICKNESS = 0.08
#: Cord actuator force bound, N (numerical bound of the clamp; far above any cord force).
CORD_FORCE_BOUND = 1.0e6


def rotation_xyz(angles: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of space-fixed X-Y-Z Euler angles [roll, pitch, yaw] (rad):
    R = Rz(yaw) Ry(pitch) Rx(roll), the transpose of paper eq. (A.1)."""
    cf, sf = math.cos(angles[0]), math.sin(angles[0])
    ct, st = math.cos(angles[1]), math.sin(angles[1])
    cp, sp = math.cos(angles[2]), math.sin(angles[2])
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])


def euler_xyz(mat: np.ndarray) -> tuple[float, float, float]:
    """Space-fixed X-Y-Z Euler angles (roll, pitch, yaw) of a rotation matrix given as 9
    row-major entries (MuJoCo's ``xmat``) or (3, 3); inverse of :func:`rotation_xyz`."""
    r = mat.reshape(9)
    return (math.atan2(r[7], r[8]), -math.asin(max(-1.0, min(1.0, r[6]))),
            math.atan2(r[3], r[0]))


def euler_rate_matrix(angles: np.ndarray) -> np.ndarray:
    """E (3, 3) with omega = E d[roll, pitch, yaw]/dt, omega the space-fixed angular velocity."""
    ct, st = math.cos(angles[1]), math.sin(angles[1])
    cp, sp = math.cos(angles[2]), math.sin(angles[2])
    return np.array([[ct * cp, -sp, 0.0], [ct * sp, cp, 0.0], [-st, 0.0, 1.0]])


@dataclass(frozen=True)
class HexapodGeometry:
    """Joint positions of the hexapod, in metres.

    ``base_points`` (6, 3): base (universal) joint centres in the world frame.
    ``platform_points`` (6, 3): platform (spherical) joint centres in the table frame, whose
    origin is the table-surface centre and whose axes are the world axes at the neutral pose.
    ``surface_centre`` (3,): the table-surface centre in the world at the neutral pose.
    ``neutral_lengths`` (6,): leg lengths (joint centre to joint centre) at the neutral pose.
    """

    base_points: np.ndarray
    platform_points: np.ndarray
    surface_centre: np.ndarray
    neutral_lengths: np.ndarray
    stroke: float


def hexapod_geometry(cfg: HexapodConfig) -> HexapodGeometry:
    """Stewart layout: three joint pairs 120 degrees apart on each circle; leg 2p runs from
    base angle 120p - spread/2 to platform angle 120p - 60 + spread/2, leg 2p + 1 from
    120p + spread/2 to 120p + 60 - spread/2 (degrees), so neighbouring legs cross over."""
    base, plat = [], []
    z_plat = cfg.platform_joint_height - cfg.surface_height
    for p in range(3):
        centre = 2 * math.pi * p / 3
        for sign in (-1.0, 1.0):
            beta = centre + sign * cfg.base_spread / 2
            gamma = centre + sign * (math.pi / 3 - cfg.platform_spread / 2)
            base.append((cfg.base_radius * math.cos(beta), cfg.base_radius * math.sin(beta),
                         cfg.base_joint_height))
            plat.append((cfg.platform_radius * math.cos(gamma), cfg.platform_radius * math.sin(gamma),
                         z_plat))
    base_points = np.array(base)
    platform_points = np.array(plat)
    surface_centre = np.array([0.0, 0.0, cfg.surface_height])
    lengths = np.linalg.norm(surface_centre + platform_points - base_points, axis=1)
    # Cylinder and rod are each 0.55 of the shortest neutral leg (hexapod_xml): a stroke past
    # 0.4 of it would pull the rod out of its cylinder (assumed margin).
    if cfg.stroke > MAX_STROKE_SHARE * lengths.min():
        raise ConfigError("hexapod.stroke", f"must be at most {MAX_STROKE_SHARE:g} of the "
                          f"shortest neutral leg ({lengths.min():.3f} m), got {cfg.stroke:g} m")
    for a in (base_points, platform_points, surface_centre, lengths):
        a.setflags(write=False)
    geometry = HexapodGeometry(base_points, platform_points, surface_centre, lengths, cfg.stroke)
    condition = np.linalg.cond(HexapodKinematics(geometry).jacobian(np.zeros(6)))
    if not condition < MAX_JACOBIAN_CONDITION:
        raise ConfigError("hexapod.base_spread", f"the leg layout is (nearly) singular at the "
                          f"neutral pose (Jacobian condition number {condition:.3g}); change the "
                          "spreads, radii or joint heights")
    return geometry


class HexapodKinematics:
    """Leg inverse and forward kinematics of the table pose q = [x y z roll pitch yaw]
    (table-surface centre relative to its neutral position, space-fixed X-Y-Z Euler angles).

    ``inverse(q) -> (6,)`` leg lengths; ``extension(q) -> (6,)`` lengths minus neutral
    lengths (the servo setpoints); ``jacobian(q) -> (6, 6)`` d lengths / d q;
    ``forward(lengths, guess) -> (6,)`` the pose by Newton iteration.
    """

    def __init__(self, geometry: HexapodGeometry) -> None:
        self.geometry = geometry
        self._legs = np.empty((6, 3))
        self._lengths = np.empty(6)

    def _leg_vectors(self, q: np.ndarray) -> np.ndarray:
        g = self.geometry
        rot = rotation_xyz(q[3:6])
        np.matmul(g.platform_points, rot.T, out=self._legs)
        self._legs += g.surface_centre + q[:3] - g.base_points
        return rot

    def inverse(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Leg lengths (6,), m, of the pose ``q`` (6,)."""
        self._leg_vectors(q)
        out = np.empty(6) if out is None else out
        np.sqrt(np.einsum("ij,ij->i", self._legs, self._legs), out=out)
        return out

    def extension(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Leg extensions (6,), m: lengths minus the neutral lengths."""
        out = self.inverse(q, out)
        out -= self.geometry.neutral_lengths
        return out

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """d lengths / d q (6, 6): row j is n_j^T [I, ((R p_j) x n_j)^T E(q)], n_j the unit leg."""
        rot = self._leg_vectors(q)
        lengths = np.linalg.norm(self._legs, axis=1)
        n = self._legs / lengths[:, None]
        arm = self.geometry.platform_points @ rot.T
        jac = np.empty((6, 6))
        jac[:, :3] = n
        jac[:, 3:] = np.cross(arm, n) @ euler_rate_matrix(q[3:6])
        return jac

    def forward(self, lengths: np.ndarray, guess: np.ndarray | None = None, tol: float = 1e-13,
                max_iter: int = 30) -> np.ndarray:
        """Pose (6,) whose leg lengths are ``lengths`` (6,), by Newton iteration from ``guess``
        (the neutral pose by default). Raises RuntimeError if it does not converge."""
        q = np.zeros(6) if guess is None else np.array(guess, dtype=float)
        for _ in range(max_iter):
            residual = self.inverse(q) - lengths
            step = np.linalg.solve(self.jacobian(q), residual)
            q -= step
            if np.max(np.abs(step)) < tol:
                return q
        raise RuntimeError(f"forward kinematics did not converge (residual {np.max(np.abs(residual)):.3g} m)")


def fmt(x: float) -> str:
    """A number as MJCF text (10 significant digits)."""
    return f"{x:.10g}"


def fmt_vec(values) -> str:
    """A vector as MJCF text."""
    return " ".join(fmt(float(x)) for x in values)


def _quat_z_to(direction: np.ndarray) -> np.ndarray:
    """Unit quaternion (w x y z) turning the z axis onto ``direction``."""
    u = direction / np.linalg.norm(direction)
    axis = np.cross([0.0, 0.0, 1.0], u)
    s = np.linalg.norm(axis)
    angle = math.atan2(s, u[2])
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis /= s
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def look_at(pos, target) -> str:
    """xyaxes of a camera at ``pos`` looking at ``target`` with z up."""
    fwd = np.asarray(target, float) - np.asarray(pos, float)
    fwd /= np.linalg.norm(fwd)
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    return fmt_vec(np.concatenate([x, y]))


def cord_anchor_points(scenario: Scenario) -> np.ndarray:
    """P1..P4 (4, 3) relative to the table-surface centre (paper eqs (A.3)-(A.4))."""
    w, b = scenario.ns.width, scenario.ns.depth
    return np.array([[-w / 2, b / 2, 0.0], [w / 2, b / 2, 0.0], [w / 2, -b / 2, 0.0],
                     [-w / 2, -b / 2, 0.0]])


def cord_actuator_xml(scenario: Scenario) -> tuple[str, str]:
    """(default-class attributes, per-cord bias) of the cord actuators, shared with the twin.

    A cord actuator is a ``general`` actuator on the cord tendon with force
    ``ctrl + k l0 - k L - c dL/dt`` (L the tendon length): the elastic and viscous parts of the
    cord law act at every physics step, and ``ctrl`` carries the rest (pretension, hysteresis,
    clamp), set once per control step by :class:`bench.cordlaw.CordLaw`. A positive tendon force
    pushes, so the tension is minus the actuator force. Tension-only laws clamp the force to
    ``<= 0`` (never pushes when slack, at every physics step).
    """
    cords = scenario.cords
    k = cords.stiffness
    c = 0.0 if cords.law == "linear" else cords.damping
    l0 = scenario.cord_rest_length
    limited = "false" if cords.law == "linear" else "true"
    attrs = (f'gainprm="1" biastype="affine" biasprm="{fmt(k * l0)} {fmt(-k)} {fmt(-c)}" '
             f'ctrllimited="false" forcelimited="{limited}" forcerange="{fmt(-CORD_FORCE_BOUND)} 0"')
    return attrs, ""


def hexapod_xml(scenario: Scenario) -> str:
    """The whole MJCF (hexapod, bench, load cells, cords, support, scene) of ``scenario``."""
    hx, ns = scenario.hexapod, scenario.ns
    geo = hexapod_geometry(hx)
    dt = hx.timestep
    kinem = geo.neutral_lengths
    surface = geo.surface_centre
    o_point = surface + np.array([0.0, 0.0, ns.support_height])
    anchors = cord_anchor_points(scenario)

    # Leg servo gains from the loop's natural frequency: the effective mass a leg moves is its
    # rod plus a sixth of the table (assumed, the legs share the table about equally).
    leg_mass = hx.rod_mass + hx.table_mass / 6
    omega = 2 * math.pi * hx.servo_frequency
    kp = leg_mass * omega ** 2
    kv = 2 * hx.servo_damping * leg_mass * omega
    ki = kp * hx.servo_integral
    hydraulic = hx.actuator == "hydraulic"

    cyl_len = 0.55 * float(np.min(kinem))
    rod_len = 0.55 * float(np.min(kinem))
    cyl_r, rod_r = 0.07, 0.035
    i_cyl_ax = 0.5 * hx.cylinder_mass * cyl_r ** 2
    i_cyl_tr = hx.cylinder_mass * (3 * cyl_r ** 2 + cyl_len ** 2) / 12
    i_rod_ax = 0.5 * hx.rod_mass * rod_r ** 2
    i_rod_tr = hx.rod_mass * (3 * rod_r ** 2 + rod_len ** 2) / 12
    # Table plate + bench as a box 2 PLATE_HALF wide and 0.3 m tall (assumed), centre of mass
    # 0.15 m below the surface.
    tb_h = 0.3
    i_tab_x = hx.table_mass * ((2 * PLATE_HALF) ** 2 + tb_h ** 2) / 12
    i_tab_z = hx.table_mass * 2 * (2 * PLATE_HALF) ** 2 / 12
    lc = hx.load_cell_mass
    i_lc = lc * 0.04 ** 2 / 2
    plate_top = -BENCH_HEIGHT
    plate_z = plate_top - PLATE_THICKNESS / 2
    z_pj = float(geo.platform_points[0, 2])
    post = 0.95
    top_z = float(o_point[2]) + 0.12
    cord_attrs, _ = cord_actuator_xml(scenario)
    cam_pos = (5.2, -2.1, 2.9)
    cam_target = (0.0, 0.0, 1.3)

    lines: list[str] = []
    add = lines.append
    add(f'<mujoco model="hexapod_rig">')
    add(f'  <compiler angle="radian" autolimits="true"/>')
    add(f'  <option timestep="{fmt(dt)}" integrator="implicitfast" gravity="0 0 {fmt(-ns.gravity)}">')
    add(f'    <flag contact="disable"/>')
    add(f'  </option>')
    add(f'  <statistic center="0 0 1.3" extent="3.5"/>')
    add(f'  <visual>')
    add(f'    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>')
    add(f'    <global azimuth="135" elevation="-20" offwidth="1280" offheight="720"/>')
    add(f'  </visual>')
    add(f'  <default>')
    add(f'    <default class="rig">')
    add(f'      <geom contype="0" conaffinity="0"/>')
    add(f'      <default class="visual">')
    add(f'        <geom group="2" density="0" material="steel"/>')
    add(f'      </default>')
    add(f'      <default class="collision">')
    add(f'        <geom group="3" contype="1" conaffinity="1"/>')
    add(f'      </default>')
    add(f'      <default class="universal">')
    add(f'        <joint type="hinge" armature="0.1" damping="10"/>')
    add(f'      </default>')
    add(f'      <default class="stroke">')
    add(f'        <joint type="slide" axis="0 0 1" range="{fmt(-hx.stroke)} {fmt(hx.stroke)}" armature="0.1" '
        f'solreflimit="{fmt(hx.loop_timeconst * dt)} 1"/>')
    add(f'      </default>')
    add(f'      <default class="loop_closure">')
    add(f'        <equality solref="{fmt(hx.loop_timeconst * dt)} 1" solimp="0.95 0.99 0.001 0.5 2"/>')
    add(f'      </default>')
    if hydraulic:
        # The piston force of bench/plants/hydraulics.py, set every physics step (N).
        add(f'      <default class="leg_hydraulic">')
        add(f'        <general gainprm="1" ctrllimited="false"/>')
        add(f'      </default>')
    else:
        add(f'      <default class="leg_servo">')
        add(f'        <pid kp="{fmt(kp)}" kv="{fmt(kv)}" ki="{fmt(ki)}" input="pos" '
            f'ctrlrange="{fmt(-hx.stroke)} {fmt(hx.stroke)}"/>')
        add(f'      </default>')
    add(f'      <default class="cord">')
    add(f'        <general {cord_attrs}/>')
    add(f'      </default>')
    add(f'      <default class="load_cell">')
    add(f'        <site size="0.02" rgba="0.9 0.6 0.1 1" group="4"/>')
    add(f'      </default>')
    add(f'    </default>')
    add(f'  </default>')
    add(f'  <asset>')
    add(f'    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.12 0.15" '
        f'width="512" height="512"/>')
    add(f'    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.3" '
        f'width="512" height="512"/>')
    add(f'    <material name="floor" texture="grid" texrepeat="8 8"/>')
    add(f'    <material name="steel" rgba="0.62 0.64 0.68 1"/>')
    add(f'    <material name="table" rgba="0.25 0.42 0.62 1"/>')
    add(f'    <material name="bench" rgba="0.85 0.55 0.15 1"/>')
    add(f'    <material name="cylinder" rgba="0.3 0.3 0.33 1"/>')
    add(f'    <material name="rod" rgba="0.85 0.86 0.9 1"/>')
    add(f'    <material name="load_cell" rgba="0.8 0.15 0.15 1"/>')
    add(f'    <material name="support" rgba="0.45 0.5 0.4 1"/>')
    add(f'  </asset>')
    add(f'  <worldbody>')
    add(f'    <light name="key" pos="3 -3 6" dir="-0.45 0.45 -0.77" directional="true" castshadow="false"/>')
    add(f'    <light name="fill" pos="-3 3 5" dir="0.5 -0.5 -0.7" directional="true" diffuse="0.3 0.3 0.3" '
        f'castshadow="false"/>')
    add(f'    <camera name="overview" pos="{fmt_vec(cam_pos)}" xyaxes="{look_at(cam_pos, cam_target)}"/>')
    side = (0.0, -5.5, 1.8)
    add(f'    <camera name="side" pos="{fmt_vec(side)}" xyaxes="{look_at(side, (0, 0, 1.6))}"/>')
    add(f'    <geom name="floor" class="collision" group="0" type="plane" size="0 0 0.05" material="floor"/>')
    add(f'    <site name="support_point" pos="{fmt_vec(o_point)}" size="0.03" rgba="0.9 0.9 0.2 1"/>')
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)), start=1):
        add(f'    <geom name="support_post_{i}" class="visual" type="box" material="support" '
            f'size="0.05 0.05 {fmt(top_z / 2)}" pos="{fmt(sx * post)} {fmt(sy * post)} {fmt(top_z / 2)}"/>')
    diag = math.hypot(post, post)
    for i, yaw in enumerate((math.pi / 4, -math.pi / 4), start=1):
        add(f'    <geom name="support_beam_{i}" class="visual" type="box" material="support" '
            f'size="{fmt(diag)} 0.05 0.05" pos="0 0 {fmt(top_z + 0.05)}" euler="0 0 {fmt(yaw)}"/>')
    add(f'    <geom name="support_hanger" class="visual" type="cylinder" material="support" size="0.03 0.06" '
        f'pos="{fmt(o_point[0])} {fmt(o_point[1])} {fmt(o_point[2] + 0.06)}"/>')
    for j, name in enumerate(LEG_NAMES):
        bp = geo.base_points[j]
        add(f'    <geom name="base_mount_{name}" class="visual" type="cylinder" size="0.1 {fmt(bp[2] / 2)}" '
            f'pos="{fmt(bp[0])} {fmt(bp[1])} {fmt(bp[2] / 2)}" material="cylinder"/>')
    # The table: a free body; its frame is the table surface (origin at the surface centre).
    add(f'    <body name="table" pos="{fmt_vec(surface)}">')
    add(f'      <freejoint name="table"/>')
    add(f'      <inertial pos="0 0 {fmt(-tb_h / 2)}" mass="{fmt(hx.table_mass)}" '
        f'diaginertia="{fmt(i_tab_x)} {fmt(i_tab_x)} {fmt(i_tab_z)}"/>')
    add(f'      <geom name="table_plate" class="visual" type="box" material="table" '
        f'size="{fmt(PLATE_HALF)} {fmt(PLATE_HALF)} {fmt(PLATE_THICKNESS / 2)}" pos="0 0 {fmt(plate_z)}"/>')
    w2, b2 = ns.width / 2, ns.depth / 2
    add(f'      <geom name="bench_rail_x_pos" class="visual" type="box" material="bench" '
        f'size="0.04 {fmt(b2 + 0.06)} {fmt(BENCH_HEIGHT / 2 - 0.02)}" pos="{fmt(w2)} 0 {fmt(-BENCH_HEIGHT / 2 - 0.02)}"/>')
    add(f'      <geom name="bench_rail_x_neg" class="visual" type="box" material="bench" '
        f'size="0.04 {fmt(b2 + 0.06)} {fmt(BENCH_HEIGHT / 2 - 0.02)}" pos="{fmt(-w2)} 0 {fmt(-BENCH_HEIGHT / 2 - 0.02)}"/>')
    add(f'      <geom name="bench_cross" class="visual" type="box" material="bench" '
        f'size="{fmt(w2)} 0.04 {fmt(BENCH_HEIGHT / 2 - 0.02)}" pos="0 0 {fmt(-BENCH_HEIGHT / 2 - 0.02)}"/>')
    add(f'      <site name="table_surface" pos="0 0 0" size="0.02" rgba="0.2 0.9 0.2 1" group="4"/>')
    for j, name in enumerate(LEG_NAMES):
        pp = geo.platform_points[j]
        add(f'      <site name="table_joint_{name}" pos="{fmt_vec(pp)}" size="0.03" group="4"/>')
        add(f'      <geom name="table_clevis_{name}" class="visual" type="sphere" size="0.06" pos="{fmt_vec(pp)}"/>')
    for i, name in enumerate(CELL_NAMES):
        p = anchors[i]
        add(f'      <body name="load_cell_{name}" pos="{fmt_vec(p)}">')
        add(f'        <inertial pos="0 0 0" mass="{fmt(lc)}" diaginertia="{fmt(i_lc)} {fmt(i_lc)} {fmt(i_lc)}"/>')
        add(f'        <geom name="load_cell_{name}" class="visual" type="cylinder" size="0.045 0.03" '
            f'pos="0 0 -0.03" material="load_cell"/>')
        add(f'        <site name="load_cell_{name}" class="load_cell"/>')
        add(f'        <site name="cord_anchor_{name}" size="0.015" rgba="0.1 0.1 0.1 1"/>')
        add(f'      </body>')
    add(f'    </body>')
    # Legs: a cylinder on a universal joint at the base, a rod sliding in it; the rod tip is
    # the spherical joint at the plate (connect equality below).
    for j, name in enumerate(LEG_NAMES):
        bp = geo.base_points[j]
        tip = surface + geo.platform_points[j]
        quat = _quat_z_to(tip - bp)
        length = float(kinem[j])
        add(f'    <body name="leg_{name}_cylinder" pos="{fmt_vec(bp)}" quat="{fmt_vec(quat)}">')
        add(f'      <joint name="leg_{name}_base_x" class="universal" axis="1 0 0"/>')
        add(f'      <joint name="leg_{name}_base_y" class="universal" axis="0 1 0"/>')
        add(f'      <inertial pos="0 0 {fmt(cyl_len / 2)}" mass="{fmt(hx.cylinder_mass)}" '
            f'diaginertia="{fmt(i_cyl_tr)} {fmt(i_cyl_tr)} {fmt(i_cyl_ax)}"/>')
        add(f'      <geom name="leg_{name}_cylinder" class="visual" type="cylinder" material="cylinder" '
            f'size="{fmt(cyl_r)} {fmt(cyl_len / 2)}" pos="0 0 {fmt(cyl_len / 2)}"/>')
        add(f'      <body name="leg_{name}_rod">')
        add(f'        <joint name="leg_{name}_stroke" class="stroke"/>')
        add(f'        <inertial pos="0 0 {fmt(length - rod_len / 2)}" mass="{fmt(hx.rod_mass)}" '
            f'diaginertia="{fmt(i_rod_tr)} {fmt(i_rod_tr)} {fmt(i_rod_ax)}"/>')
        add(f'        <geom name="leg_{name}_rod" class="visual" type="cylinder" material="rod" '
            f'size="{fmt(rod_r)} {fmt(rod_len / 2)}" pos="0 0 {fmt(length - rod_len / 2)}"/>')
        add(f'        <site name="leg_{name}_tip" pos="0 0 {fmt(length)}" size="0.02" group="4"/>')
        add(f'      </body>')
        add(f'    </body>')
    add(f'  </worldbody>')
    add(f'  <tendon>')
    for name in CELL_NAMES:
        add(f'    <spatial name="cord_{name}" width="0.012" rgba="0.1 0.1 0.1 1">')
        add(f'      <site site="cord_anchor_{name}"/>')
        add(f'      <site site="support_point"/>')
        add(f'    </spatial>')
    add(f'  </tendon>')
    add(f'  <equality>')
    for name in LEG_NAMES:
        add(f'    <connect name="leg_{name}_ball" class="loop_closure" site1="leg_{name}_tip" '
            f'site2="table_joint_{name}"/>')
    add(f'  </equality>')
    add(f'  <actuator>')
    for name in LEG_NAMES:
        if hydraulic:
            add(f'    <general name="leg_{name}" class="leg_hydraulic" joint="leg_{name}_stroke"/>')
        else:
            add(f'    <pid name="leg_{name}" class="leg_servo" joint="leg_{name}_stroke"/>')
    for name in CELL_NAMES:
        add(f'    <general name="cord_{name}" class="cord" tendon="cord_{name}"/>')
    add(f'  </actuator>')
    add(f'  <sensor>')
    for name in CELL_NAMES:
        add(f'    <force name="load_cell_{name}" site="load_cell_{name}"/>')
    for name in LEG_NAMES:
        add(f'    <jointpos name="leg_{name}_stroke" joint="leg_{name}_stroke"/>')
    add(f'  </sensor>')
    home_ctrl = [0.0] * len(LEG_NAMES) + [-scenario.pretension] * len(CELL_NAMES)
    add(f'  <keyframe>')
    add(f'    <key name="home" ctrl="{fmt_vec(home_ctrl)}"/>')
    add(f'  </keyframe>')
    add(f'</mujoco>')
    return "\n".join(lines) + "\n"


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the hexapod rig of ``scenario``."""
    return mujoco.MjModel.from_xml_string(hexapod_xml(scenario))


def packaged_scene() -> str:
    """Text of the packaged ``models/scene.xml`` (the default scenario's rig)."""
    return resources.files("models").joinpath(SCENE_FILE).read_text()
