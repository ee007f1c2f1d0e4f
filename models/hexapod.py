"""The mujoco plant's MJCF: a Stewart-platform hexapod table carrying the test bench, a load
cell per link of the specimen (bench/rig.py; the paper's four bungee cords up to the support
point O by default), the links to their fixed anchors, and the scene around it.

The MJCF text is the package-data template ``models/hexapod.xml.template`` (with the lab and
cords it shares with the twin, ``models/shared.xml.template``, spliced in by
:mod:`models.scene`); this module fills in what varies with the :class:`bench.config.Scenario`
(geometry, masses, servo gains, timestep, solref, the specimen's layout and laws from
``scenario.links``, the leg drive), so each of those
numbers lives in one place, the configuration. The fixed numbers that code uses are the named
constants below; ``models/README.md`` says where each number comes from. The layout (z up,
x longitudinal)::

                    O  support_point (ns.support_height above the table surface)
               .´ /   \\ `.          links: tendons cord_<link> from cord_anchor_<link> to O
             .´  /     \\  `.        (or to a world site fixed_anchor_<link>), driven by the
    P4 ---- P1 ------------- P2 ---- P3     cord_<link> actuators (the law's force);
                                            load_cell_<link> bodies at the bench anchors,
                                            force sensors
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
from numba import njit

from bench.config import HexapodConfig, Scenario
from bench.errors import ConfigError
from bench.rig import LEG_NAMES, N_DOF, N_LEGS
from models.scene import Item, compile_model, fmt, fmt_vec, look_at, render, scene_values

#: Largest leg stroke as a share of the shortest neutral leg length (assumed, see
#: hexapod_geometry).
MAX_STROKE_SHARE = 0.4
#: Largest admissible condition number of the leg Jacobian at the neutral pose (assumed;
#: the default layout has 1.8).
MAX_JACOBIAN_CONDITION = 1e3

#: Name of the packaged scene of the default scenario.
SCENE_FILE = "scene.xml"
#: The rig's MJCF template (package data of ``models``), filled in by :func:`hexapod_values`.
TEMPLATE = "hexapod.xml.template"
#: Length of a leg's cylinder and of its rod, each, as a share of the shortest neutral leg
#: (assumed: with MAX_STROKE_SHARE the rod stays in its cylinder over the whole stroke).
LEG_PART_SHARE = 0.55
#: Radius of a leg cylinder and of a rod, m (assumed; for their inertia and drawing).
CYLINDER_RADIUS = 0.07
ROD_RADIUS = 0.035
#: Half extent of the table plate, m (assumed: carries the 1000 x 1100 mm load-cell layout).
PLATE_HALF = 0.8
#: Height of the test bench frame above the plate, m (assumed).
BENCH_HEIGHT = 0.1
#: Thickness of the table plate, m (assumed).
PLATE_THICKNESS = 0.08
#: Height of the box whose inertia stands for table plate + bench: 2 PLATE_HALF wide, centre
#: of mass half of it below the surface, m (assumed).
TABLE_INERTIA_HEIGHT = 0.3
#: Gap between the bench bars' tops and the table surface, room for the load cells, m (assumed).
BENCH_CLEARANCE = 0.04
#: Half width of a bench bar, m (assumed, drawing only).
BENCH_BAR_HALF_WIDTH = 0.04
#: Length by which the bench rails reach past the load cells in y, m (assumed, drawing only).
BENCH_RAIL_OVERHANG = 0.06
#: Radius r of a load cell's inertia m r^2 / 2 about each of its axes, m (assumed; the cell
#: is tared and its inertia barely matters).
LOAD_CELL_INERTIA_RADIUS = 0.04
#: Radius of the base mount pedestals under the base joints, m (assumed, drawing only).
BASE_MOUNT_RADIUS = 0.1
#: Radius and half length of the hanger drawn above O, m (assumed, drawing only).
HANGER_RADIUS = 0.03
HANGER_HALF_LENGTH = 0.06
#: (position, target) of the cameras ``overview`` (the whole rig) and ``side``, m (assumed).
OVERVIEW_CAMERA = ((5.2, -2.1, 2.9), (0.0, 0.0, 1.3))
SIDE_CAMERA = ((0.0, -5.5, 1.8), (0.0, 0.0, 1.6))


@njit(cache=True, nogil=True)
def rotation_entries(roll: float, pitch: float, yaw: float) -> tuple:
    """The nine entries, row-major, of R = Rz(yaw) Ry(pitch) Rx(roll) of space-fixed X-Y-Z
    Euler angles (rad), the transpose of paper eq. (A.1): the bench's one rotation. The
    plant's compiled kinematics call it (bench/plants/mujoco_plant.py), :func:`rotation_xyz`
    wraps it for Python."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)


def rotation_xyz(angles: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of space-fixed X-Y-Z Euler angles [roll, pitch, yaw] (rad):
    R = Rz(yaw) Ry(pitch) Rx(roll), the transpose of paper eq. (A.1) (:func:`rotation_entries`)."""
    return np.array(rotation_entries(float(angles[0]), float(angles[1]),
                                     float(angles[2]))).reshape(3, 3)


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

    ``base_points`` (N_LEGS, 3): base (universal) joint centres in the world frame.
    ``platform_points`` (N_LEGS, 3): platform (spherical) joint centres in the table frame, whose
    origin is the table-surface centre and whose axes are the world axes at the neutral pose.
    ``surface_centre`` (3,): the table-surface centre in the world at the neutral pose.
    ``neutral_lengths`` (N_LEGS,): leg lengths (joint centre to joint centre) at the neutral pose.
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
    # Cylinder and rod are each LEG_PART_SHARE of the shortest neutral leg: a stroke past
    # MAX_STROKE_SHARE of it would pull the rod out of its cylinder (assumed margin).
    if cfg.stroke > MAX_STROKE_SHARE * lengths.min():
        raise ConfigError("hexapod.stroke", f"must be at most {MAX_STROKE_SHARE:g} of the "
                          f"shortest neutral leg ({lengths.min():.3f} m), got {cfg.stroke:g} m")
    for a in (base_points, platform_points, surface_centre, lengths):
        a.setflags(write=False)
    geometry = HexapodGeometry(base_points, platform_points, surface_centre, lengths, cfg.stroke)
    condition = np.linalg.cond(HexapodKinematics(geometry).jacobian(np.zeros(N_DOF)))
    if not condition < MAX_JACOBIAN_CONDITION:
        raise ConfigError("hexapod.base_spread", f"the leg layout is (nearly) singular at the "
                          f"neutral pose (Jacobian condition number {condition:.3g}); change the "
                          "spreads, radii or joint heights")
    return geometry


class HexapodKinematics:
    """Leg inverse and forward kinematics of the table pose q = [x y z roll pitch yaw]
    (table-surface centre relative to its neutral position, space-fixed X-Y-Z Euler angles).

    ``inverse(q) -> (N_LEGS,)`` leg lengths; ``extension(q) -> (N_LEGS,)`` lengths minus
    neutral lengths (the servo setpoints); ``jacobian(q) -> (N_LEGS, N_DOF)`` d lengths / d q;
    ``forward(lengths, guess) -> (N_DOF,)`` the pose by Newton iteration.
    """

    def __init__(self, geometry: HexapodGeometry) -> None:
        self.geometry = geometry
        self._legs = np.empty((N_LEGS, 3))
        self._lengths = np.empty(N_LEGS)

    def _leg_vectors(self, q: np.ndarray) -> np.ndarray:
        g = self.geometry
        rot = rotation_xyz(q[3:6])
        np.matmul(g.platform_points, rot.T, out=self._legs)
        self._legs += g.surface_centre + q[:3] - g.base_points
        return rot

    def inverse(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Leg lengths (N_LEGS,), m, of the pose ``q`` (N_DOF,)."""
        self._leg_vectors(q)
        out = np.empty(N_LEGS) if out is None else out
        np.sqrt(np.einsum("ij,ij->i", self._legs, self._legs), out=out)
        return out

    def extension(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Leg extensions (N_LEGS,), m: lengths minus the neutral lengths."""
        out = self.inverse(q, out)
        out -= self.geometry.neutral_lengths
        return out

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """d lengths / d q (N_LEGS, N_DOF): row j is n_j^T [I, ((R p_j) x n_j)^T E(q)], n_j the
        unit leg."""
        rot = self._leg_vectors(q)
        lengths = np.linalg.norm(self._legs, axis=1)
        n = self._legs / lengths[:, None]
        arm = self.geometry.platform_points @ rot.T
        jac = np.empty((N_LEGS, N_DOF))
        jac[:, :3] = n
        jac[:, 3:] = np.cross(arm, n) @ euler_rate_matrix(q[3:6])
        return jac

    def forward(self, lengths: np.ndarray, guess: np.ndarray | None = None, tol: float = 1e-13,
                max_iter: int = 30) -> np.ndarray:
        """Pose (N_DOF,) whose leg lengths are ``lengths`` (N_LEGS,), by Newton iteration from
        ``guess`` (the neutral pose by default). Raises RuntimeError if it does not converge."""
        q = np.zeros(N_DOF) if guess is None else np.array(guess, dtype=float)
        for _ in range(max_iter):
            residual = self.inverse(q) - lengths
            step = np.linalg.solve(self.jacobian(q), residual)
            q -= step
            if np.max(np.abs(step)) < tol:
                return q
        raise RuntimeError(f"forward kinematics did not converge (residual {np.max(np.abs(residual)):.3g} m)")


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


def servo_gains(hx: HexapodConfig) -> tuple[float, float, float]:
    """(kp, kv, ki) of the leg servos from the loop's natural frequency and damping ratio.

    The effective mass a leg moves is its rod plus a sixth of the table (assumed, the legs
    share the table about equally): kp = m w^2, kv = 2 zeta m w, ki = kp * servo_integral.
    """
    leg_mass = hx.rod_mass + hx.table_mass / N_LEGS
    omega = 2 * math.pi * hx.servo_frequency
    kp = leg_mass * omega ** 2
    return kp, 2 * hx.servo_damping * leg_mass * omega, kp * hx.servo_integral


def _cylinder_inertia(mass: float, radius: float, length: float) -> str:
    """diaginertia (transverse, transverse, axial) of a solid cylinder about its centre."""
    transverse = mass * (3 * radius ** 2 + length ** 2) / 12
    return fmt_vec((transverse, transverse, 0.5 * mass * radius ** 2))


def hexapod_values(scenario: Scenario) -> dict[str, str]:
    """Every number of ``hexapod.xml.template`` (and of the shared scene) for ``scenario``."""
    hx, ns = scenario.hexapod, scenario.ns
    geo = hexapod_geometry(hx)
    surface = geo.surface_centre
    o_point = surface + np.array([0.0, 0.0, ns.support_height])
    solref = fmt_vec((hx.loop_timeconst * hx.timestep, 1.0))
    kp, kv, ki = servo_gains(hx)
    part = LEG_PART_SHARE * float(np.min(geo.neutral_lengths))
    plate_width = 2 * PLATE_HALF
    table_roll_pitch = hx.table_mass * (plate_width ** 2 + TABLE_INERTIA_HEIGHT ** 2) / 12
    table_yaw = hx.table_mass * 2 * plate_width ** 2 / 12
    rail_half_height = BENCH_HEIGHT / 2 - BENCH_CLEARANCE / 2
    rail_z = -BENCH_HEIGHT / 2 - BENCH_CLEARANCE / 2
    w2, b2 = ns.width / 2, ns.depth / 2
    values = {
        "timestep": fmt(hx.timestep),
        "gravity": fmt_vec((0.0, 0.0, -ns.gravity)),
        "stroke_range": fmt_vec((-hx.stroke, hx.stroke)),
        "loop_solref": solref,
        "servo_kp": fmt(kp), "servo_kv": fmt(kv), "servo_ki": fmt(ki),
        "side_pos": fmt_vec(SIDE_CAMERA[0]), "side_xyaxes": look_at(*SIDE_CAMERA),
        "support_hanger_size": fmt_vec((HANGER_RADIUS, HANGER_HALF_LENGTH)),
        "support_hanger": fmt_vec((o_point[0], o_point[1], o_point[2] + HANGER_HALF_LENGTH)),
        "table_pos": fmt_vec(surface),
        "table_com": fmt_vec((0.0, 0.0, -TABLE_INERTIA_HEIGHT / 2)),
        "table_mass": fmt(hx.table_mass),
        "table_inertia": fmt_vec((table_roll_pitch, table_roll_pitch, table_yaw)),
        "plate_size": fmt_vec((PLATE_HALF, PLATE_HALF, PLATE_THICKNESS / 2)),
        "plate_pos": fmt_vec((0.0, 0.0, -BENCH_HEIGHT - PLATE_THICKNESS / 2)),
        "bench_rail_size": fmt_vec((BENCH_BAR_HALF_WIDTH, b2 + BENCH_RAIL_OVERHANG,
                                    rail_half_height)),
        "bench_rail_x_pos": fmt_vec((w2, 0.0, rail_z)),
        "bench_rail_x_neg": fmt_vec((-w2, 0.0, rail_z)),
        "bench_cross_size": fmt_vec((w2, BENCH_BAR_HALF_WIDTH, rail_half_height)),
        "bench_cross_pos": fmt_vec((0.0, 0.0, rail_z)),
        "load_cell_mass": fmt(hx.load_cell_mass),
        "load_cell_inertia": fmt_vec((hx.load_cell_mass * LOAD_CELL_INERTIA_RADIUS ** 2 / 2,) * 3),
        "cylinder_com": fmt_vec((0.0, 0.0, part / 2)),
        "cylinder_mass": fmt(hx.cylinder_mass),
        "cylinder_inertia": _cylinder_inertia(hx.cylinder_mass, CYLINDER_RADIUS, part),
        "cylinder_size": fmt_vec((CYLINDER_RADIUS, part / 2)),
        "rod_mass": fmt(hx.rod_mass),
        "rod_inertia": _cylinder_inertia(hx.rod_mass, ROD_RADIUS, part),
        "rod_size": fmt_vec((ROD_RADIUS, part / 2)),
        "leg_actuator": "general" if hx.actuator == "hydraulic" else "pid",
        "leg_class": "leg_hydraulic" if hx.actuator == "hydraulic" else "leg_servo",
        "home_ctrl": fmt_vec([0.0] * N_LEGS + [-t for t in scenario.links.pretension]),
        "leg": [_leg_item(name, j, geo, part) for j, name in enumerate(LEG_NAMES)],
    }
    values.update(scene_values(scenario, surface, *OVERVIEW_CAMERA))
    return values


def _leg_item(name: str, j: int, geo: HexapodGeometry, part: float) -> Item:
    """The numbers of leg ``j`` (named ``name``) in the template's ``leg`` blocks."""
    base = geo.base_points[j]
    length = float(geo.neutral_lengths[j])
    return Item(name, {
        "mount_size": fmt_vec((BASE_MOUNT_RADIUS, base[2] / 2)),
        "mount": fmt_vec((base[0], base[1], base[2] / 2)),
        "joint": fmt_vec(geo.platform_points[j]),
        "base": fmt_vec(base),
        "quat": fmt_vec(_quat_z_to(geo.surface_centre + geo.platform_points[j] - base)),
        "rod_com": fmt_vec((0.0, 0.0, length - part / 2)),
        "tip": fmt_vec((0.0, 0.0, length))})


def hexapod_xml(scenario: Scenario) -> str:
    """The whole MJCF (hexapod, bench, load cells, links, support, scene) of ``scenario``:
    ``hexapod.xml.template`` filled in by :func:`hexapod_values`."""
    return render(TEMPLATE, hexapod_values(scenario))


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the hexapod rig of ``scenario`` (ConfigError naming the link for a layout the
    MJCF cannot represent, :func:`models.scene.compile_model`)."""
    return compile_model(hexapod_xml(scenario), scenario.links)


def packaged_scene() -> str:
    """Text of the packaged ``models/scene.xml`` (the default scenario's rig)."""
    return resources.files("models").joinpath(SCENE_FILE).read_text()
