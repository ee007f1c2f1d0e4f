"""The twin: the monolithic truth of the mujoco plant, simulated in MuJoCo (models/twin.py).

The NS box hangs from the plant's specimen (``scenario.links``: the same links, laws and
:class:`bench.ps.cordlaw.CordLaw` as the rig, models/twin.py) under the NS loads of paper
eq. (5): gravity; translational damping -c_t v^C at C; rotational damping -c_r omega; the
yaw spring -k_psi q_psi a_z (q_psi the space-fixed X-Y-Z yaw angle, a_z the body's z axis);
and the external load (f_x, f_y) at C of :mod:`bench.ns.loads` (by default the
pulse f_x = ns.load_x Gamma(t), f_y = ns.load_y Gamma(t), Gamma(t) = exp(-1/2 ((t -
ns.pulse_center) / ns.pulse_width)^2), evaluated analytically; the other load kinds through
the run's load table, whose DT/2 grid holds the step midpoints), read by the NS's own
:func:`bench.ns.loads.external_load`.

Per control step k (t = k DT): the state is brought up to date (``mj_forward``), q, qd and
the cord tensions recorded, the cord law stepped (a damper link's native stiffness and damping
written into its actuator's biasprm, as the rig's: bench/ps/cordlaw.py), the loads (evaluated at the midpoint of the
step for the pulse, at t_k for the state-dependent ones) held over the step as ``xfrc_applied``
at C, and ``TWIN_SUBSTEPS`` physics steps taken.
"""

from __future__ import annotations

import mujoco
import numpy as np

from bench.config import DT, Scenario
from bench.ns.loads import external_load, load_vector
from bench.ps.cordlaw import CordLaw
from bench.rig import N_DOF
from models.hexapod import euler_rate_matrix, euler_xyz
from models.twin import TOP_FACE_HEIGHT, TWIN_SUBSTEPS, build_twin


#: Control steps between two looks at MuJoCo's bad-value warnings (1/8 s of simulated time:
#: a twin that went unstable is stopped within a fraction of a second of wall time).
BAD_VALUE_CHECK_STEPS = 256
#: MuJoCo's warnings that mean the simulated state stopped meaning anything ("Nan, Inf or
#: huge value in ..."; MuJoCo then resets or zeroes it and runs on).
BAD_VALUE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                      mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)


def _check_bad_values(data, k: int) -> None:
    """ArithmeticError naming the first bad-value warning MuJoCo raised, if any."""
    for kind in BAD_VALUE_WARNINGS:
        if data.warning[kind].number:
            what = kind.name.removeprefix("mjWARN_BAD").lower()
            raise ArithmeticError(f"MuJoCo: Nan, Inf or huge value in {what} (warning "
                                  f"{kind.name} by t = {k * DT:.3f} s); the simulation is "
                                  "unstable")


def simulate_twin(scenario: Scenario, steps: int | None = None,
                  q0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Simulate the twin for ``steps`` control steps (``scenario.steps`` by default) from rest at
    pose ``q0`` (N_DOF,) (the neutral pose by default).

    Returns ``t`` (T,) s, ``q`` (T, N_DOF) the top-face pose relative to its neutral pose
    (0, 0, -l below O; m, rad, space-fixed X-Y-Z), ``qd`` (T, N_DOF) its time derivative,
    ``lam`` (T, n) the tensions of the specimen's n links (N, positive; in the order of
    ``scenario.links.names``), all at t = k DT, k = 0..T-1, and ``warnings`` the count of MuJoCo
    warnings.
    """
    steps = scenario.steps if steps is None else steps
    ns = scenario.ns
    model = build_twin(scenario)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    adr = int(model.jnt_qposadr[model.joint("box").id])
    vadr = int(model.jnt_dofadr[model.joint("box").id])
    body = model.body("box").id
    links = scenario.links
    ten = np.array([model.tendon(f"cord_{name}").id for name in links.names])
    act = np.array([model.actuator(f"cord_{name}").id for name in links.names])
    top = np.array([0.0, 0.0, TOP_FACE_HEIGHT])
    if q0 is not None:
        from models.hexapod import rotation_xyz

        data.qpos[adr:adr + 3] = top + q0[:3]
        mujoco.mju_mat2Quat(data.qpos[adr + 3:adr + 7], rotation_xyz(q0[3:6]).ravel())
    law = CordLaw(scenario)
    law.reset()
    l0 = law.rest_length
    # The damper links' actuators (their native k, c per control step; none by default).
    dampers = law.damper_links
    damper_bias = law.has_dampers
    if law.has_dampers:
        _damper_bias(model, act[dampers], law, dampers, l0)
    c_t, c_r, k_psi = ns.damping_translational, ns.damping_rotational, ns.yaw_stiffness
    arm_local = np.array([0.0, 0.0, -ns.height / 2])
    lp = load_vector(scenario)

    t = np.arange(steps) * DT
    q = np.empty((steps, N_DOF))
    qd = np.empty((steps, N_DOF))
    lam = np.empty((steps, links.n))
    omegas = np.empty((steps, 3))
    rot = np.empty(9)
    delta = np.empty(links.n)
    xfrc = data.xfrc_applied[body]
    qpos, qvel = data.qpos, data.qvel
    ten_length, ten_velocity, ctrl = data.ten_length, data.ten_velocity, data.ctrl
    top_x, top_y, top_z = (float(v) for v in top)
    arm = float(arm_local[2])
    # Scalar arithmetic in the order numpy's elementwise operations round (each product and
    # sum rounded once), so the twin is the same bit for bit as with 3-vector temporaries.
    # r @ arm_local is r[:, 2] * arm exactly (the other two products are zeros).
    for k in range(steps):
        mujoco.mj_forward(model, data)
        mujoco.mju_quat2Mat(rot, qpos[adr + 3:adr + 7])
        r = rot.reshape(3, 3)
        roll, pitch, yaw = euler_xyz(rot)
        omega = r @ qvel[vadr + 3:vadr + 6]               # free joint: body-frame angular velocity
        omegas[k] = omega
        wx, wy, wz = omega.tolist()
        vx, vy, vz = qvel[vadr:vadr + 3].tolist()          # velocity of the body origin T
        px, py, pz = qpos[adr:adr + 3].tolist()
        row = q[k]
        row[0], row[1], row[2] = px - top_x, py - top_y, pz - top_z
        row[3], row[4], row[5] = roll, pitch, yaw
        row = qd[k]
        row[0], row[1], row[2] = vx, vy, vz
        np.subtract(ten_length[ten], l0, out=delta)
        law.step(delta, ten_velocity[ten])
        lam[k] = law.tension
        ctrl[act] = -law.offset
        if damper_bias:
            _damper_bias(model, act[dampers], law, dampers, l0)
        # Loads at C, held over the control step (xfrc_applied acts at the body's centre of mass):
        # v_c = v_top + omega x (r arm_local).
        r02, r12, r22 = rot[2], rot[5], rot[8]
        ax, ay, az = r02 * arm, r12 * arm, r22 * arm
        vcx = vx + (wy * az - wz * ay)
        vcy = vy + (wz * ax - wx * az)
        vcz = vz + (wx * ay - wy * ax)
        fx, fy = external_load(lp, (k + 0.5) * DT)
        spring = k_psi * yaw
        xfrc[0] = fx - c_t * vcx
        xfrc[1] = fy - c_t * vcy
        xfrc[2] = -c_t * vcz
        xfrc[3] = -c_r * wx - spring * r02
        xfrc[4] = -c_r * wy - spring * r12
        xfrc[5] = -c_r * wz - spring * r22
        mujoco.mj_step(model, data, TWIN_SUBSTEPS)
        if k % BAD_VALUE_CHECK_STEPS == 0:
            _check_bad_values(data, k)
    _check_bad_values(data, steps)
    # The Euler-angle rates, solved for every step at once: omega = E(angles) d(angles)/dt
    # (the same LAPACK solve per step as one call per step; the rates do not feed back).
    rates = np.empty((steps, 3, 3))
    for k, (pitch, yaw) in enumerate(q[:, 4:6].tolist()):
        rates[k] = euler_rate_matrix((0.0, pitch, yaw))
    if steps:
        qd[:, 3:] = np.linalg.solve(rates, omegas[:, :, None])[:, :, 0]
    warnings = int(sum(w.number for w in data.warning))
    return {"t": t, "q": q, "qd": qd, "lam": lam, "warnings": np.array(warnings)}


def _damper_bias(model: mujoco.MjModel, actuators: np.ndarray, law: CordLaw,
                 dampers: np.ndarray, rest_length: np.ndarray) -> None:
    """biasprm (k_n l0, -k_n, -c_n) of the damper links' actuators from their last sample."""
    k = law.native_k[dampers]
    model.actuator_biasprm[actuators, 0] = k * rest_length[dampers]
    model.actuator_biasprm[actuators, 1] = -k
    model.actuator_biasprm[actuators, 2] = -law.native_c[dampers]
