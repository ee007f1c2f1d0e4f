"""The twin: the monolithic truth of the mujoco plant, simulated in MuJoCo (models/twin.py).

The NS box hangs from the plant's cords (the same :class:`bench.ps.cordlaw.CordLaw`) under the NS
loads of paper eq. (5): gravity; translational damping -c_t v^C at C; rotational damping
-c_r omega; the yaw spring -k_psi q_psi a_z (q_psi the space-fixed X-Y-Z yaw angle, a_z the
body's z axis); and the external load (f_x, f_y) at C of :mod:`bench.ns.loads` (by default the
pulse f_x = ns.load_x Gamma(t), f_y = ns.load_y Gamma(t), Gamma(t) = exp(-1/2 ((t -
ns.pulse_center) / ns.pulse_width)^2), evaluated here as it always was; the other load kinds
through the run's load table, whose DT/2 grid holds the step midpoints).

Per control step k (t = k DT): the state is brought up to date (``mj_forward``), q, qd and
the cord tensions recorded, the cord law stepped, the loads (evaluated at the midpoint of the
step for the pulse, at t_k for the state-dependent ones) held over the step as ``xfrc_applied``
at C, and ``TWIN_SUBSTEPS`` physics steps taken.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from bench.config import CELL_NAMES, DT, Scenario
from bench.ps.cordlaw import CordLaw
from bench.ns.loads import external_load, load_vector
from models.hexapod import euler_rate_matrix, euler_xyz
from models.twin import TOP_FACE_HEIGHT, TWIN_SUBSTEPS, build_twin


def pulse(scenario: Scenario, t: float) -> float:
    """Gamma(t) of the external load, paper eq. (5) (Gaussian shape assumed)."""
    ns = scenario.ns
    return math.exp(-0.5 * ((t - ns.pulse_center) / ns.pulse_width) ** 2)


def simulate_twin(scenario: Scenario, steps: int | None = None,
                  q0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Simulate the twin for ``steps`` control steps (``scenario.steps`` by default) from rest at
    pose ``q0`` (6,) (the neutral pose by default).

    Returns ``t`` (T,) s, ``q`` (T, 6) the top-face pose relative to its neutral pose (0, 0, -l
    below O; m, rad, space-fixed X-Y-Z), ``qd`` (T, 6) its time derivative, ``lam`` (T, 4) the
    cord tensions (N, positive), all at t = k DT, k = 0..T-1, and ``warnings`` the count of
    MuJoCo warnings.
    """
    steps = scenario.steps if steps is None else steps
    ns = scenario.ns
    model = build_twin(scenario)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    adr = int(model.jnt_qposadr[model.joint("box").id])
    vadr = int(model.jnt_dofadr[model.joint("box").id])
    body = model.body("box").id
    ten = np.array([model.tendon(f"cord_{n}").id for n in CELL_NAMES])
    act = np.array([model.actuator(f"cord_{n}").id for n in CELL_NAMES])
    top = np.array([0.0, 0.0, TOP_FACE_HEIGHT])
    if q0 is not None:
        from models.hexapod import rotation_xyz

        data.qpos[adr:adr + 3] = top + q0[:3]
        mujoco.mju_mat2Quat(data.qpos[adr + 3:adr + 7], rotation_xyz(q0[3:6]).ravel())
    law = CordLaw(scenario, len(CELL_NAMES))
    law.reset()
    l0 = scenario.cord_rest_length
    c_t, c_r, k_psi = ns.damping_translational, ns.damping_rotational, ns.yaw_stiffness
    arm_local = np.array([0.0, 0.0, -ns.height / 2])
    lp = None if ns.load_kind == "pulse" else load_vector(scenario)

    t = np.arange(steps) * DT
    q = np.empty((steps, 6))
    qd = np.empty((steps, 6))
    lam = np.empty((steps, 4))
    rot = np.empty(9)
    delta = np.empty(4)
    xfrc = data.xfrc_applied[body]
    for k in range(steps):
        mujoco.mj_forward(model, data)
        pos = data.qpos[adr:adr + 3]
        mujoco.mju_quat2Mat(rot, data.qpos[adr + 3:adr + 7])
        r = rot.reshape(3, 3)
        angles = euler_xyz(rot)
        omega = r @ data.qvel[vadr + 3:vadr + 6]          # free joint: body-frame angular velocity
        v_top = data.qvel[vadr:vadr + 3]                   # velocity of the body origin T
        q[k, :3] = pos - top
        q[k, 3:] = angles
        qd[k, :3] = v_top
        qd[k, 3:] = np.linalg.solve(euler_rate_matrix(np.asarray(angles)), omega)
        np.subtract(data.ten_length[ten], l0, out=delta)
        law.step(delta, data.ten_velocity[ten])
        lam[k] = law.tension
        data.ctrl[act] = -law.offset
        # Loads at C, held over the control step (xfrc_applied acts at the body's centre of mass).
        v_c = v_top + np.cross(omega, r @ arm_local)
        if lp is None:
            gamma = pulse(scenario, (k + 0.5) * DT)
            fx, fy = ns.load_x * gamma, ns.load_y * gamma
        else:
            fx, fy = external_load(lp, (k + 0.5) * DT)
        xfrc[0] = fx - c_t * v_c[0]
        xfrc[1] = fy - c_t * v_c[1]
        xfrc[2] = -c_t * v_c[2]
        xfrc[3:6] = -c_r * omega - k_psi * angles[2] * r[:, 2]
        mujoco.mj_step(model, data, TWIN_SUBSTEPS)
    warnings = int(sum(w.number for w in data.warning))
    return {"t": t, "q": q, "qd": qd, "lam": lam, "warnings": np.array(warnings)}
