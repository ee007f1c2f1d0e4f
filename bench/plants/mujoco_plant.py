"""The mujoco plant: the hexapod table, test bench, the specimen's links and their load cells of
models/hexapod.py, behind the transfer system and the measurement chains (docs/design.md §1,
plant 2). Everything per link (cords, cells, fixed anchors) is sized and named from
``scenario.links`` (bench/rig.py): n links, n load cells ``load_cell_<link>``.

One control step (DT) of :meth:`MujocoPlant.step`, in this order:

1. transport delay: the commanded pose u_ps (N_DOF,) enters a ring buffer; DOF i leaves it
   ``transfer.delay_steps[i]`` control steps later (zero-order held in between);
2. leg inverse kinematics turn the delayed pose into leg extensions, clamped to the stroke
   (``stroke_clamped`` counts the clamped legs) and sent to the six PID leg servos;
3. the links' laws (bench/ps/cordlaw.py) are stepped on the link elongations and set the cord
   actuators' controls (and a damper link's native stiffness and damping, its actuator's
   biasprm: bench/ps/linklaws.py's split, the rest in its control);
4. ``hexapod.substeps`` MuJoCo steps;
5. truth: ``q_true`` the table pose from its free joint, ``lam_true`` (n,) the load cells'
   axial force (positive in tension; a damper's cell reads its force, negative in
   compression) from the MuJoCo force sensors, tared for the cells' own
   weight and projected on each link's direction (from its bench anchor to its fixed anchor);
6. measurement: the table pose ``q_legs`` from the leg lengths by forward kinematics (Newton
   iteration, warm-started; ``hexapod.pose_from = "plate"`` takes the plate's pose instead),
   then ``q``, ``qd`` through :class:`bench.ps.sensors.PoseSensor`; ``lam`` through
   :class:`bench.ps.sensors.LoadCells` (noise, hum, quantization, Chebyshev II filter).

With servo-hydraulic legs (``hexapod.actuator = "hydraulic"``) the leg actuators are force
actuators: step 2 keeps the setpoints (and their rate and acceleration), and before each of the
``hexapod.substeps`` MuJoCo steps :func:`bench.plants.hydraulics.step_legs` advances the legs'
controllers, valves and oil columns over that physics step from the stroke joints' position,
velocity and acceleration and sets the piston forces, so that the table, the cords and the NS
coupling load the actuators back. The command-path nonlinearities of ``transfer``
(time-varying delay, rate limit, dead band, backlash; bench/plants/nonlinearities.py) act in
steps 1-2 with either actuator. With the servo legs and every such knob off, a step is the
original one (``_pre``), bit for bit.

The force sensors and the tendon quantities of the last physics step are those MuJoCo computed
at the start of that step (one physics step, DT / substeps, before the control instant).

Speed: every buffer a step touches (the plant's, the cord law's, both sensor chains' and views
of the MjData arrays) is a field of one numba structref, :class:`StepBuffers`, built once at
construction (the arrays are shared, not copied). A step is then two compiled calls around
``mj_step``, ``_pre`` (steps 1-3) and ``_post`` (steps 5-6), each unboxing one object instead
of some thirty arguments and reading its fields by name; only the noise blocks (every 4096
steps) are drawn in Python.
"""

from __future__ import annotations

import math

import mujoco
import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from bench.config import DT, Scenario
from bench.plants import hydraulics, nonlinearities
from bench.plants.hydraulics import step_legs
from bench.plants.nonlinearities import current_delays, leg_setpoints
from bench.ps.cordlaw import CordLaw, cord_step_into
from bench.ps.sensors import (NOISE_BLOCK_STEPS, LoadCells, PoseSensor, read_forces_into,
                              read_pose_into)
from bench.rig import LEG_NAMES, N_DOF, N_LEGS
from models.hexapod import (HexapodKinematics, build_model, euler_xyz, hexapod_geometry,
                            rotation_entries)
from models.scene import fixed_site_names

#: Simulated time the rig settles at construction, from the home keyframe to the rest state
#: (the leg servos' integrators take up the table weight), s (assumed; leaves < 1 um of sag).
SETTLE_TIME = 3.0
#: Integral gain of the leg servos while settling, 1/s (x kp; assumed, time constant 0.25 s).
SETTLE_INTEGRAL = 4.0
#: Newton steps of the forward kinematics per control step (warm start; assumed, see
#: tests/test_mujoco_plant.py for the residual).
FK_ITERATIONS = 2


@numba.njit(cache=True, nogil=True)
def _cord_controls(b):
    """Step 3: the links' laws (bench/ps/cordlaw.py) on the link elongations (n,), their rest
    force into the cord controls."""
    ctrl, cord0, ten0 = b.ctrl, b.cord_ctrl_start, b.cord_tendon_start
    ten_length, rest_length = b.ten_length, b.cord_rest_length
    delta, offset = b.cord_elongation, b.cord_offset
    n = delta.shape[0]
    for i in range(n):
        delta[i] = ten_length[ten0 + i] - rest_length[i]
    cord_step_into(b, b.ten_velocity[ten0:ten0 + n])
    for i in range(n):
        ctrl[cord0 + i] = -offset[i]
    _damper_natives(b)


@numba.njit(cache=True, nogil=True)
def _damper_natives(b):
    """A damper link's native stiffness k_n and damping c_n of its last sample into its
    actuator's biasprm (k_n l0, -k_n, -c_n) (bench/ps/cordlaw.py); nothing without dampers."""
    bias, cord0, links = b.actuator_biasprm, b.cord_ctrl_start, b.damper_links
    for j in range(links.shape[0]):
        i = links[j]
        k = b.cord_native_k[i]
        bias[cord0 + i, 0] = k * b.cord_rest_length[i]
        bias[cord0 + i, 1] = -k
        bias[cord0 + i, 2] = -b.cord_native_c[i]


@numba.njit(cache=True, nogil=True)
def _command(b, k, u, delays):
    """Steps 1-2 of a control step: delay line, leg inverse kinematics, stroke clamp.

    Writes ``u`` (N_DOF,) into row k of ``b.delay_ring`` (R, N_DOF), reads DOF i from row
    k - delays[i] into ``b.u_applied``; leg extensions (N_LEGS,) of that pose into
    ``b.leg_setpoint``, clamped to +-``b.stroke``. Returns the number of clamped legs.
    """
    ring, u_applied, ext = b.delay_ring, b.u_applied, b.leg_setpoint
    base, plat, surface = b.base_points, b.platform_points, b.surface_centre
    neutral, stroke = b.neutral_lengths, b.stroke
    n = ring.shape[0]
    for i in range(N_DOF):
        ring[k % n, i] = u[i]
    for i in range(N_DOF):
        u_applied[i] = ring[(k - delays[i]) % n, i]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(u_applied[3], u_applied[4],
                                                                   u_applied[5])
    clamped = 0
    for j in range(N_LEGS):
        px, py, pz = plat[j, 0], plat[j, 1], plat[j, 2]
        lx = r00 * px + r01 * py + r02 * pz + surface[0] + u_applied[0] - base[j, 0]
        ly = r10 * px + r11 * py + r12 * pz + surface[1] + u_applied[1] - base[j, 1]
        lz = r20 * px + r21 * py + r22 * pz + surface[2] + u_applied[2] - base[j, 2]
        e = math.sqrt(lx * lx + ly * ly + lz * lz) - neutral[j]
        if e > stroke:
            e = stroke
            clamped += 1
        elif e < -stroke:
            e = -stroke
            clamped += 1
        ext[j] = e
    return clamped


@numba.njit(cache=True, nogil=True)
def _truth(b):
    """Step 5: table pose ``b.q_true`` (N_DOF,) from the free joint; axial load-cell forces
    ``b.lam_true`` (n,).

    The force sensor gives the force of the table on a cell in the cell's site frame; rotated
    to the world, minus the tare (the cell's weight), projected on the unit direction of the
    cell's link from its bench anchor to its fixed anchor (site ``b.fixed_sites[i]``: O or the
    link's own) and negated, it is the link's tension.
    """
    qpos, adr, surface = b.qpos, b.table_qpos_start, b.surface_centre
    sensordata, sensor_adr = b.sensordata, b.cell_sensor_start
    site_xmat, site_xpos = b.site_xmat, b.site_xpos
    cell_sites, anchor_sites, fixed_sites = b.cell_sites, b.anchor_sites, b.fixed_sites
    tare, q, lam = b.cell_tare, b.q_true, b.lam_true
    q[0] = qpos[adr] - surface[0]
    q[1] = qpos[adr + 1] - surface[1]
    q[2] = qpos[adr + 2] - surface[2]
    qw, qx, qy, qz = qpos[adr + 3], qpos[adr + 4], qpos[adr + 5], qpos[adr + 6]
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    q[3] = math.atan2(r21, r22)
    q[4] = -math.asin(max(-1.0, min(1.0, r20)))
    q[5] = math.atan2(r10, r00)
    for i in range(cell_sites.shape[0]):
        s = cell_sites[i]
        a = sensor_adr + 3 * i
        f0, f1, f2 = sensordata[a], sensordata[a + 1], sensordata[a + 2]
        fx = site_xmat[s, 0] * f0 + site_xmat[s, 1] * f1 + site_xmat[s, 2] * f2 - tare[i, 0]
        fy = site_xmat[s, 3] * f0 + site_xmat[s, 4] * f1 + site_xmat[s, 5] * f2 - tare[i, 1]
        fz = site_xmat[s, 6] * f0 + site_xmat[s, 7] * f1 + site_xmat[s, 8] * f2 - tare[i, 2]
        an, fx_site = anchor_sites[i], fixed_sites[i]
        dx = site_xpos[fx_site, 0] - site_xpos[an, 0]
        dy = site_xpos[fx_site, 1] - site_xpos[an, 1]
        dz = site_xpos[fx_site, 2] - site_xpos[an, 2]
        lam[i] = -(fx * dx + fy * dy + fz * dz) / math.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True, nogil=True)
def _leg_pose(b):
    """Table pose ``b.q_legs`` (N_DOF,) from the leg lengths (the stroke joints), by Newton
    iteration from its value, updated in place: ``b.fk_iterations`` steps of
    q -= J^-1 (l(q) - l_measured), J = d l / d q (rows n_j^T [I, ((R p_j) x n_j)^T E(q)], as
    :meth:`models.hexapod.HexapodKinematics.jacobian`).
    """
    qpos, leg_adr, neutral = b.qpos, b.leg_qpos, b.neutral_lengths
    base, plat, surface = b.base_points, b.platform_points, b.surface_centre
    q, jac, res = b.q_legs, b.fk_jacobian, b.fk_residual
    for _ in range(b.fk_iterations):
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(q[3], q[4], q[5])
        # E: omega = E d(angles)/dt, columns Rz Ry x (= R's first column), Rz y, z.
        cp, sp = math.cos(q[5]), math.sin(q[5])
        e00, e01 = r00, -sp
        e10, e11 = r10, cp
        e20 = r20
        for j in range(N_LEGS):
            px, py, pz = plat[j, 0], plat[j, 1], plat[j, 2]
            ax = r00 * px + r01 * py + r02 * pz
            ay = r10 * px + r11 * py + r12 * pz
            az = r20 * px + r21 * py + r22 * pz
            lx = ax + surface[0] + q[0] - base[j, 0]
            ly = ay + surface[1] + q[1] - base[j, 1]
            lz = az + surface[2] + q[2] - base[j, 2]
            length = math.sqrt(lx * lx + ly * ly + lz * lz)
            nx, ny, nz = lx / length, ly / length, lz / length
            res[j] = length - (neutral[j] + qpos[leg_adr[j]])
            cx = ay * nz - az * ny
            cy = az * nx - ax * nz
            cz = ax * ny - ay * nx
            jac[j, 0], jac[j, 1], jac[j, 2] = nx, ny, nz
            jac[j, 3] = cx * e00 + cy * e10 + cz * e20
            jac[j, 4] = cx * e01 + cy * e11
            jac[j, 5] = cz
        _solve6(jac, res)
        for i in range(N_DOF):
            q[i] -= res[i]


@numba.njit(cache=True, nogil=True)
def _solve6(a, b):
    """Solve a x = b in place (b <- x, a destroyed), Gaussian elimination with partial
    pivoting; no allocation."""
    n = b.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for j in range(n):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for j in range(c, n):
                a[r, j] -= f * a[c, j]
            b[r] -= f * b[c]
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for j in range(r + 1, n):
            acc -= a[r, j] * b[j]
        b[r] = acc / a[r, r]


@structref.register
class _StepBuffersType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class StepBuffers(structref.StructRefProxy):
    """Every buffer and setting of one plant step, as fields of one compiled object.

    Built by :meth:`MujocoPlant._step_buffers` from the plant's arrays and the MjData views
    (the fields of ``_PLANT_FIELDS``) and from the :meth:`kernel_fields` of the cord law
    (``cord_*``, bench/ps/cordlaw.py) and of both sensor chains (``pose_*``, ``force_*``,
    bench/ps/sensors.py): the same arrays, so that Python-side code such as
    :meth:`MujocoPlant.reset` and the kernels see one state. Every kernel takes the structref
    and reads its fields by name; each block's own kernel (:func:`bench.ps.cordlaw.cord_step_into`,
    :func:`bench.ps.sensors.read_pose_into`, :func:`bench.ps.sensors.read_forces_into`) reads only
    its block's fields and its named input.
    """


#: Field names of StepBuffers, in constructor order (the cord law's and the sensor chains'
#: come last, from their own ``KERNEL_FIELDS``).
_PLANT_FIELDS = (
    # transport delay and leg inverse kinematics
    "delay_ring", "delay_steps", "u_applied", "base_points", "platform_points",
    "surface_centre", "neutral_lengths", "stroke", "leg_setpoint",
    # MjData views and the ids into them
    "qpos", "ctrl", "sensordata", "site_xmat", "site_xpos", "ten_length", "ten_velocity",
    "actuator_biasprm",
    "leg_ctrl_start", "cord_ctrl_start", "cord_tendon_start", "table_qpos_start",
    "cell_sensor_start", "cell_sites", "anchor_sites", "fixed_sites", "leg_qpos",
    # truth and forward kinematics
    "cell_tare", "q_true", "lam_true", "pose_from_legs", "q_legs", "fk_jacobian",
    "fk_residual", "fk_iterations",
    # measurement outputs
    "q", "qd", "lam",
    # command-path nonlinearities (bench/plants/nonlinearities.py)
    "general_step", "delays_now", "delay_jitter", "delay_drift", "delay_drift_period_steps",
    "delay_rng", "max_delay", "rate_state", "play_state", "rate_limit_step", "dead_band",
    "backlash",
    # hydraulic legs (bench/plants/hydraulics.py)
    "hydraulic", "hydraulic_params", "hydraulic_state", "qvel", "qacc", "leg_dof",
    "setpoint_previous", "setpoint_rate", "setpoint_acceleration", "leg_force", "physics_dt")
_BLOCK_FIELDS = CordLaw.KERNEL_FIELDS + PoseSensor.KERNEL_FIELDS + LoadCells.KERNEL_FIELDS
structref.define_proxy(StepBuffers, _StepBuffersType, list(_PLANT_FIELDS + _BLOCK_FIELDS))


@numba.njit(cache=True)
def _new_step_buffers(*fields):
    """StepBuffers(*fields), compiled once and cached (the proxy's own constructor is
    recompiled in every process, about a second for this many fields)."""
    return StepBuffers(*fields)


@numba.njit(cache=True, nogil=True)
def _pre(b, k, u):
    """Steps 1-3 of control step k with the command ``u`` (N_DOF,), on the StepBuffers ``b``.
    Returns the number of clamped legs."""
    n_clamped = _command(b, k, u, b.delay_steps)
    ctrl, leg0, ext = b.ctrl, b.leg_ctrl_start, b.leg_setpoint
    for j in range(N_LEGS):
        ctrl[leg0 + j] = ext[j]
    _cord_controls(b)
    return n_clamped


@numba.njit(cache=True, nogil=True)
def _pre_general(b, k, u):
    """Steps 1-3 with the command-path nonlinearities and either leg actuator: time-varying
    delays, IK and clamp, rate limit / dead band / backlash of the leg setpoints; the servo
    setpoints into ``ctrl`` (servo) or the setpoint rate and acceleration (hydraulic, whose
    forces :func:`_legs` sets every physics step); the cord law. Returns the clamped legs."""
    current_delays(k, b.delay_steps, b.delays_now, b.delay_jitter, b.delay_drift,
                   b.delay_drift_period_steps, b.delay_rng, b.max_delay)
    n_clamped = _command(b, k, u, b.delays_now)
    ext = b.leg_setpoint
    leg_setpoints(ext, b.rate_state, b.play_state, b.rate_limit_step, b.dead_band, b.backlash)
    if b.hydraulic:
        previous, setpoint_rate, acceleration = (b.setpoint_previous, b.setpoint_rate,
                                                 b.setpoint_acceleration)
        for j in range(N_LEGS):
            rate = (ext[j] - previous[j]) / DT
            acceleration[j] = (rate - setpoint_rate[j]) / DT
            setpoint_rate[j] = rate
            previous[j] = ext[j]
    else:
        ctrl, leg0 = b.ctrl, b.leg_ctrl_start
        for j in range(N_LEGS):
            ctrl[leg0 + j] = ext[j]
    _cord_controls(b)
    return n_clamped


@numba.njit(cache=True, nogil=True)
def _legs(b):
    """The hydraulic legs over one physics step: their forces into the leg actuators' ctrl."""
    step_legs(b.hydraulic_params, b.hydraulic_state, b.qpos, b.leg_qpos, b.qvel, b.qacc,
              b.leg_dof, b.leg_setpoint, b.setpoint_rate, b.setpoint_acceleration, b.ctrl,
              b.leg_ctrl_start, b.leg_force, b.physics_dt)


@numba.njit(cache=True, nogil=True)
def _post(b, k, pose_row, force_row):
    """Steps 5-6 after the physics of a step, at control step k (the new one): truth, leg
    forward kinematics, both sensor chains (noise rows ``pose_row``, ``force_row``) and
    ``q``, ``qd``, ``lam`` filled in place."""
    _truth(b)
    if b.pose_from_legs:
        _leg_pose(b)
    else:
        for i in range(b.q_legs.shape[0]):
            b.q_legs[i] = b.q_true[i]
    read_pose_into(b, pose_row)
    for i in range(b.q.shape[0]):
        b.q[i] = b.pose_reading[i]
        b.qd[i] = b.pose_velocity_reading[i]
    read_forces_into(b, k, force_row)
    for i in range(b.lam.shape[0]):
        b.lam[i] = b.force_reading[i]


def _is_command(u) -> bool:
    """Whether ``u`` has the type the step kernels are compiled for: float64 (N_DOF,), C order."""
    return (isinstance(u, np.ndarray) and u.dtype == np.float64 and u.shape == (N_DOF,)
            and u.flags.c_contiguous)


class MujocoPlant:
    """PS + TS stand-in on the MuJoCo hexapod; implements :class:`bench.plants.base.Plant`.

    Attributes (updated in place; n = ``links.n``, the specimen's links and load cells, in
    the order of ``cell_names``): ``q`` (N_DOF,), ``qd`` (N_DOF,), ``lam`` (n,) the
    measurement; ``q_true`` (N_DOF,), ``lam_true`` (n,) the truth; ``q_legs`` (N_DOF,) the pose
    from the leg lengths (before noise and filter); ``u_applied`` (N_DOF,) the delayed
    command; ``leg_setpoint`` (N_LEGS,) the servo setpoints (m, about the neutral lengths);
    ``stroke_clamped`` the number of leg setpoints clamped to the stroke so far; ``k`` the
    control step index. ``links`` is the specimen (``scenario.links``), ``cell_names`` its
    load cells' names, ``rest_length`` (n,) m its links' lengths at q = 0, ``cord_law`` the
    links' laws (:class:`bench.ps.cordlaw.CordLaw`), ``load_cells`` and ``pose_sensor`` the
    measurement chains; ``model`` and ``data`` are the MuJoCo model and data.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        hx = scenario.hexapod
        self.substeps = hx.substeps
        self.model = build_model(scenario)
        self.data = mujoco.MjData(self.model)
        m = self.model
        # The MJCF text rounds the timestep to 10 digits (DT/3, DT/64 are not exact there);
        # hexapod.timestep is DT / substeps within 1e-9 (bench/config.py), so the physics
        # steps are exactly that division of the control period.
        m.opt.timestep = DT / self.substeps
        self.geometry = hexapod_geometry(hx)
        self.pose_from_legs = hx.pose_from == "legs"
        self.kinematics = HexapodKinematics(self.geometry)
        self.links = links = scenario.links
        self.cell_names = links.cell_names
        n = links.n
        self.cord_law = CordLaw(scenario)
        self.rest_length = self.cord_law.rest_length

        # Ids, resolved once.
        self._table_qpos = int(m.jnt_qposadr[m.joint("table").id])
        self._leg_qpos = np.array([m.jnt_qposadr[m.joint(f"leg_{n}_stroke").id] for n in LEG_NAMES])
        self._leg_act = np.array([m.actuator(f"leg_{n}").id for n in LEG_NAMES])
        self._cord_act = np.array([m.actuator(f"cord_{c}").id for c in self.cell_names])
        self._cord_ten = np.array([m.tendon(f"cord_{c}").id for c in self.cell_names])
        if not (np.all(np.diff(self._leg_act) == 1) and np.all(np.diff(self._cord_act) == 1)
                and np.all(np.diff(self._cord_ten) == 1)):
            raise RuntimeError("leg and cord actuators / tendons must be contiguous in the model")
        self._leg_slice = slice(int(self._leg_act[0]), int(self._leg_act[-1]) + 1)
        self._cord_slice = slice(int(self._cord_act[0]), int(self._cord_act[-1]) + 1)
        self._ten_slice = slice(int(self._cord_ten[0]), int(self._cord_ten[-1]) + 1)
        sens = [m.sensor(f"load_cell_{c}") for c in self.cell_names]
        adr = [int(m.sensor_adr[s.id]) for s in sens]
        if adr != list(range(adr[0], adr[0] + 3 * len(adr), 3)):
            raise RuntimeError("load-cell force sensors must be contiguous in the model")
        self._sens_slice = slice(adr[0], adr[0] + 3 * len(adr))
        self._cell_site = np.array([m.site(f"load_cell_{c}").id for c in self.cell_names])
        self._anchor_site = np.array([m.site(f"cord_anchor_{c}").id for c in self.cell_names])
        # Each link's fixed anchor: the support point O or the link's own world site.
        self._fixed_site = np.array([m.site(name).id for name in
                                     fixed_site_names(links, scenario.ns.support_height)])
        self._tip_site = np.array([m.site(f"leg_{n}_tip").id for n in LEG_NAMES])
        self._joint_site = np.array([m.site(f"table_joint_{n}").id for n in LEG_NAMES])
        self._table_body = m.body("table").id
        cell_bodies = [m.body(f"load_cell_{c}").id for c in self.cell_names]
        # Tare: the cells' own weight, as the world-frame force the table exerts on them at rest.
        self._tare = np.zeros((n, 3))
        self._tare[:, 2] = -m.body_mass[cell_bodies] * m.opt.gravity[2]

        # Views of the MjData buffers used every step (MjData never reallocates them).
        d = self.data
        self._qpos, self._ctrl, self._sensordata = d.qpos, d.ctrl, d.sensordata
        self._site_xmat, self._site_xpos = d.site_xmat, d.site_xpos
        self._ten_length, self._ten_velocity = d.ten_length, d.ten_velocity

        # Transport delay ring buffer (per DOF), long enough for the jitter and drift.
        tr = scenario.transfer
        self.delay_steps = np.array(tr.delay_steps, dtype=np.int64)
        self._max_delay = int(self.delay_steps.max()) + tr.delay_jitter + math.ceil(tr.delay_drift)
        self._ring_len = self._max_delay + 1
        self._ring = np.zeros((self._ring_len, N_DOF))
        # Leg actuators and the command-path nonlinearities: the original step unless needed.
        self.hydraulic = hx.actuator == "hydraulic"
        knobs = (tr.delay_jitter > 0 or tr.delay_drift > 0 or tr.dead_band > 0
                 or tr.backlash > 0 or tr.rate_limit is not None)
        self.general_step = self.hydraulic or knobs
        self.delays_now = self.delay_steps.copy()
        self._rng = nonlinearities.seed_state(scenario.run.seed)
        self._rate_state = np.zeros(N_LEGS)
        self._play_state = np.zeros(N_LEGS)
        self.hydraulic_params = hydraulics.leg_params(scenario.hydraulic, hx.stroke)
        self.hydraulic_state = hydraulics.initial_state(self.hydraulic_params)
        self.leg_force = np.zeros(N_LEGS)
        self._setpoint_previous = np.zeros(N_LEGS)
        self._setpoint_rate = np.zeros(N_LEGS)
        self._setpoint_acceleration = np.zeros(N_LEGS)
        self._leg_dof = np.array([m.jnt_dofadr[m.joint(f"leg_{n}_stroke").id] for n in LEG_NAMES])

        # Preallocated buffers.
        self.q = np.zeros(N_DOF)
        self.qd = np.zeros(N_DOF)
        self.lam = np.zeros(n)
        self.q_true = np.zeros(N_DOF)
        self.q_legs = np.zeros(N_DOF)
        self._fk_jacobian = np.zeros((N_LEGS, N_DOF))
        self._fk_residual = np.zeros(N_LEGS)
        self.lam_true = np.zeros(n)
        self.u_applied = np.zeros(N_DOF)
        self.leg_setpoint = np.zeros(N_LEGS)
        self.stroke_clamped = 0
        self.k = 0

        self.load_cells = LoadCells(scenario.sensors, scenario.run.seed, n_cells=n)
        self.pose_sensor = PoseSensor(scenario.sensors, scenario.run.seed)
        self._bufs = self._step_buffers()
        # Load the step kernels this plant uses now, not in the first step, as compiled entry
        # points for the types of their arguments (a call skips the dispatcher's typing of
        # the structref, ~0.5 us); a command of another type goes through the dispatcher.
        pre = _pre_general if self.general_step else _pre
        self._pre_entry = pre.compile(tuple(numba.typeof(a) for a in (self._bufs, 0,
                                                                      self.u_applied)))
        self._post_entry = _post.compile(tuple(numba.typeof(a) for a in (self._bufs, 0, 0, 0)))
        self._legs_entry = (_legs.compile((numba.typeof(self._bufs),)) if self.hydraulic
                            else None)
        self._command_seen = None
        #: Both sensor chains draw their noise in blocks of NOISE_BLOCK_STEPS (bench/ps/sensors.py):
        #: the first step at or past ``_noise_next`` has them draw the next one.
        self._noisy = bool(scenario.sensors.enabled)
        self._noise_next = 0
        self._rest_state = self._settle()
        self.reset(scenario.run.seed)

    def _step_buffers(self) -> StepBuffers:
        """The StepBuffers of this plant (shared arrays; scalars as float / int / bool)."""
        g, law = self.geometry, self.cord_law
        tr = self.scenario.transfer
        plant = dict(
            delay_ring=self._ring, delay_steps=self.delay_steps, u_applied=self.u_applied,
            base_points=g.base_points, platform_points=g.platform_points,
            surface_centre=g.surface_centre, neutral_lengths=g.neutral_lengths,
            stroke=float(g.stroke), leg_setpoint=self.leg_setpoint,
            qpos=self._qpos, ctrl=self._ctrl, sensordata=self._sensordata,
            site_xmat=self._site_xmat, site_xpos=self._site_xpos, ten_length=self._ten_length,
            ten_velocity=self._ten_velocity, actuator_biasprm=self.model.actuator_biasprm, leg_ctrl_start=int(self._leg_slice.start),
            cord_ctrl_start=int(self._cord_slice.start),
            cord_tendon_start=int(self._ten_slice.start),
            table_qpos_start=int(self._table_qpos),
            cell_sensor_start=int(self._sens_slice.start), cell_sites=self._cell_site,
            anchor_sites=self._anchor_site, fixed_sites=self._fixed_site,
            leg_qpos=self._leg_qpos,
            cell_tare=self._tare, q_true=self.q_true, lam_true=self.lam_true,
            pose_from_legs=bool(self.pose_from_legs), q_legs=self.q_legs,
            fk_jacobian=self._fk_jacobian, fk_residual=self._fk_residual,
            fk_iterations=int(FK_ITERATIONS), q=self.q, qd=self.qd, lam=self.lam,
            general_step=bool(self.general_step), delays_now=self.delays_now,
            delay_jitter=int(tr.delay_jitter), delay_drift=float(tr.delay_drift),
            delay_drift_period_steps=float(tr.delay_drift_period / DT), delay_rng=self._rng,
            max_delay=int(self._max_delay), rate_state=self._rate_state,
            play_state=self._play_state,
            rate_limit_step=math.inf if tr.rate_limit is None else float(tr.rate_limit * DT),
            dead_band=float(tr.dead_band), backlash=float(tr.backlash),
            hydraulic=bool(self.hydraulic), hydraulic_params=self.hydraulic_params,
            hydraulic_state=self.hydraulic_state, qvel=self.data.qvel, qacc=self.data.qacc,
            leg_dof=self._leg_dof, setpoint_previous=self._setpoint_previous,
            setpoint_rate=self._setpoint_rate,
            setpoint_acceleration=self._setpoint_acceleration, leg_force=self.leg_force,
            physics_dt=float(self.model.opt.timestep))
        blocks = {**law.kernel_fields(), **self.pose_sensor.kernel_fields(),
                  **self.load_cells.kernel_fields()}
        if tuple(plant) != _PLANT_FIELDS or tuple(blocks) != _BLOCK_FIELDS:
            raise RuntimeError("StepBuffers fields out of step with the plant, cord law or "
                               "sensors")
        return _new_step_buffers(*plant.values(), *blocks.values())
    # -- construction --------------------------------------------------------------------
    def _settle(self) -> np.ndarray:
        """Full physics state at rest: home keyframe, then SETTLE_TIME at the neutral command."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        self.cord_law.reset()
        d.ctrl[self._cord_slice] = -self.cord_law.offset
        _damper_natives(self._bufs)
        # Settle with a fast integrator (SETTLE_INTEGRAL), then hand over to the operating
        # integral gain with the same integral force (act scaled by the gain ratio), so that
        # a slow operating integrator starts with the table weight already taken up.
        if self.hydraulic:
            return self._settle_hydraulic()
        legs = self._leg_slice
        ki = m.actuator_gainprm[legs, 0].copy()
        kp = -m.actuator_biasprm[legs, 1]
        if np.all(ki > 0):
            m.actuator_gainprm[legs, 0] = kp * SETTLE_INTEGRAL
        mujoco.mj_step(m, d, round(SETTLE_TIME / m.opt.timestep))
        if np.all(ki > 0):
            act = m.actuator_actadr[legs]
            d.act[act] *= kp * SETTLE_INTEGRAL / ki
            m.actuator_gainprm[legs, 0] = ki
        spec = mujoco.mjtState.mjSTATE_PHYSICS
        state = np.empty(mujoco.mj_stateSize(m, spec))
        d.qvel[:] = 0.0
        mujoco.mj_getState(m, d, state, spec)
        return state

    def _settle_hydraulic(self) -> np.ndarray:
        """Settling of the hydraulic legs: SETTLE_TIME of their table controllers at the neutral
        setpoint (the chambers take up the table weight); their state is kept with the rest
        state (``_rest_hydraulic``)."""
        m, d = self.model, self.data
        self.hydraulic_state[:] = hydraulics.initial_state(self.hydraulic_params)
        self.leg_setpoint[:] = 0.0
        self._setpoint_rate[:] = 0.0
        self._setpoint_acceleration[:] = 0.0
        mujoco.mj_forward(m, d)
        b = self._bufs
        for _ in range(round(SETTLE_TIME / m.opt.timestep)):
            _legs(b)
            mujoco.mj_step(m, d)
        self._rest_hydraulic = self.hydraulic_state.copy()
        self._rest_ctrl = d.ctrl[self._leg_slice].copy()
        spec = mujoco.mjtState.mjSTATE_PHYSICS
        state = np.empty(mujoco.mj_stateSize(m, spec))
        d.qvel[:] = 0.0
        mujoco.mj_getState(m, d, state, spec)
        return state

    # -- protocol ------------------------------------------------------------------------
    def reset(self, seed: int = 0) -> None:
        """Rest at the neutral pose, t = 0, empty delay line, reseeded sensors."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        mujoco.mj_setState(m, d, self._rest_state, mujoco.mjtState.mjSTATE_PHYSICS)
        d.time = 0.0
        self.cord_law.reset()
        d.ctrl[self._leg_slice] = 0.0
        if self.hydraulic:
            self.hydraulic_state[:] = self._rest_hydraulic
            d.ctrl[self._leg_slice] = self._rest_ctrl
            self.leg_force[:] = self._rest_ctrl
        d.ctrl[self._cord_slice] = -self.cord_law.offset
        _damper_natives(self._bufs)
        mujoco.mj_forward(m, d)
        self._rng[:] = nonlinearities.seed_state(seed)
        self.delays_now[:] = self.delay_steps
        self._rate_state[:] = 0.0
        self._play_state[:] = 0.0
        self._setpoint_previous[:] = 0.0
        self._setpoint_rate[:] = 0.0
        self._setpoint_acceleration[:] = 0.0
        self._ring[:] = 0.0
        self.u_applied[:] = 0.0
        self.leg_setpoint[:] = 0.0
        self.stroke_clamped = 0
        self.k = 0
        self._noise_next = 0
        self._update_truth()
        self.load_cells.reset(seed, self.lam_true)
        self.q_legs[:] = self.q_true
        self._measure_pose()
        self.pose_sensor.reset(seed, self.q_legs)
        self.q[:] = self.q_legs
        self.qd[:] = 0.0
        self.lam[:] = self.lam_true

    def step(self, u_ps: np.ndarray) -> None:
        """Advance one control period DT holding the command ``u_ps`` (N_DOF,)."""
        b, k = self._bufs, self.k
        if u_ps is self._command_seen or self._takes(u_ps):
            clamped = self._pre_entry(b, k, u_ps)
        else:
            clamped = (_pre_general if self.general_step else _pre)(b, k, u_ps)
        if clamped:
            self.stroke_clamped += clamped
        if self.hydraulic:
            m, d, legs = self.model, self.data, self._legs_entry
            for _ in range(self.substeps):
                legs(b)
                mujoco.mj_step(m, d)
        else:
            mujoco.mj_step(self.model, self.data, self.substeps)
        k += 1
        self.k = k
        if k >= self._noise_next:
            self._next_noise_block(k)
        row = k % NOISE_BLOCK_STEPS if self._noisy else 0
        self._post_entry(b, k, row, row)

    def _takes(self, u_ps) -> bool:
        """Whether the compiled entry point takes the new command array ``u_ps`` (it has the
        compiled type); remembers it, so that the same array is not checked again."""
        self._command_seen = u_ps if _is_command(u_ps) else None
        return self._command_seen is u_ps

    def _next_noise_block(self, k: int) -> None:
        """Both sensor chains draw the noise block of step k; inside a block, step k's row is
        k mod NOISE_BLOCK_STEPS."""
        self.pose_sensor.noise_row(k)
        self.load_cells.noise_row(k)
        self._noise_next = (k // NOISE_BLOCK_STEPS + 1) * NOISE_BLOCK_STEPS

    # -- truth ---------------------------------------------------------------------------
    def _measure_pose(self) -> None:
        """``q_legs``: the table pose from the leg lengths (as the table controller measures it),
        warm-started from the previous one; two Newton steps reach ~1e-12 m at these speeds."""
        if self.pose_from_legs:
            _leg_pose(self._bufs)
        else:
            self.q_legs[:] = self.q_true

    def _update_truth(self) -> None:
        _truth(self._bufs)

    # -- named accessors (rendering, tests) ------------------------------------------------
    def table_pose(self) -> np.ndarray:
        """True table pose (N_DOF,) [x y z roll pitch yaw] relative to the neutral pose (a copy)."""
        return self.q_true.copy()

    def table_pose_from_body(self) -> np.ndarray:
        """Table pose (N_DOF,) from the table body's xpos / xmat (MuJoCo's kinematics, a copy)."""
        d = self.data
        b = self._table_body
        out = np.empty(N_DOF)
        out[:3] = d.xpos[b] - self.geometry.surface_centre
        out[3:] = euler_xyz(d.xmat[b])
        return out

    def leg_lengths(self) -> np.ndarray:
        """Leg lengths (N_LEGS,), m: neutral lengths plus the stroke joints' positions."""
        return self.geometry.neutral_lengths + self.data.qpos[self._leg_qpos]

    def leg_extensions(self) -> np.ndarray:
        """Stroke joint positions (N_LEGS,), m, about the neutral leg lengths."""
        return self.data.qpos[self._leg_qpos].copy()

    def cord_lengths(self) -> np.ndarray:
        """Link (tendon) lengths (n,), m, at the last physics step."""
        return self.data.ten_length[self._ten_slice].copy()

    def cord_elongations(self) -> np.ndarray:
        """Link elongations delta (n,) = L - l0, m, at the last physics step (paper eq. (9))."""
        return self.data.ten_length[self._ten_slice] - self.rest_length

    def cord_elongation_rates(self) -> np.ndarray:
        """Link elongation rates d(delta)/dt (n,), m/s, at the last physics step (a copy)."""
        return self.data.ten_velocity[self._ten_slice].copy()

    def cord_tensions(self) -> np.ndarray:
        """Link tensions (n,), N, from the cord actuators (minus their force), last physics step."""
        return -self.data.actuator_force[self._cord_slice]

    def loop_gap(self) -> float:
        """Largest loop-closure gap (m) between a leg tip and its table joint."""
        d = self.data
        gap = d.site_xpos[self._tip_site] - d.site_xpos[self._joint_site]
        return float(np.sqrt(np.max(np.einsum("ij,ij->i", gap, gap))))

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when none)."""
        return {mujoco.mjtWarning(i).name: int(w.number)
                for i, w in enumerate(self.data.warning) if w.number}

    @property
    def time(self) -> float:
        """Simulated time k DT, s."""
        return self.k * DT


def benchmark(scenario: Scenario, calls: int = 3000, warmup: int = 500) -> dict[str, float]:
    """Median wall time of one plant step and of one bare ``mj_step`` of the same rig, in
    microseconds, after ``warmup`` steps; for ``rtht bench`` (timings are not asserted in tests).

    Returns ``plant_step_us``, ``mj_step_us``, ``ratio`` (plant step / (substeps x mj_step))
    and ``realtime_factor`` of the plant alone (DT / plant step).
    """
    import time

    plant = MujocoPlant(scenario)
    rng = np.random.default_rng(0)
    commands = rng.normal(0.0, 1e-3, (warmup + calls, N_DOF))
    for k in range(warmup):
        plant.step(commands[k])
    times = np.empty(calls)
    for k in range(calls):
        start = time.perf_counter_ns()
        plant.step(commands[warmup + k])
        times[k] = time.perf_counter_ns() - start
    plant_us = float(np.median(times)) / 1e3
    m, d = plant.model, plant.data
    for k in range(calls):
        start = time.perf_counter_ns()
        mujoco.mj_step(m, d)
        times[k] = time.perf_counter_ns() - start
    step_us = float(np.median(times)) / 1e3
    return {"plant_step_us": plant_us, "mj_step_us": step_us,
            "ratio": plant_us / (plant.substeps * step_us),
            "realtime_factor": DT * 1e6 / plant_us}
