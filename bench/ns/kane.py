r"""Symbolic model of the numerical substructure and of the predictive cords, by Kane's method.

The system (paper Sec. 2.3, Fig. 4, App. A)::

                         O   (support point, origin of N; n_z up)
                      .´/ \`.
             cord 1 .´ /   \ `. cord 2        the paper's cords i = 1..4 run from P_i up to O
                  .´  /     \  `.
           P4 +--P1--/-------\--P2--+ P3       top face, pose q = [x y z roll pitch yaw]
              |          T          |          (T: top-face centre, l below O at q = 0)
              |          C          | h        C: centre of mass, h/2 below T
              +---------------------+
                   w (a_x) x b (a_y)

Generalized coordinates q = [q_x q_y q_z q_phi q_theta q_psi] (eq. (1)) at the top face,
orientation by a space-fixed X-Y-Z Euler sequence; generalized speeds u = dq/dt.
Loads on the NS (eq. (5)): gravity, f_x, f_y at C, translational damping c_t on v^C,
rotational damping c_r on omega^A, yaw spring -k_psi q_psi a_z. The interface enters through
J (eq. (12)): J[i, j] = (d v^{P_i} / d u_j) . l_i, l_i the unit vector from P_i to O (eq. (13)),
and the NS equation of motion reads (eq. (14))

    M(q) qdd + f(q, qd, F) + J(q)^T lam_ns = 0,

so the NS feels -J^T lam_ns and the cords' pull is lam_ns = -tension (bench.plants.base).

Any other specimen (bench/rig.py) is n links, link i from its bench anchor P_i (r_i in A
components from T) to its fixed anchor Q_i (o_i in N components from O). The rigid body (M, f,
C and K_rigid = d(M a + f)/dq) does not depend on the layout; each link adds its row J_i
(eqs (12)-(13) with l_i the unit vector from P_i to Q_i) and d(J_i^T lam_i)/dq to K, and, as a
predictive linear-elastic link, its tension k_i (|P_i Q_i| - l0_i) + f0_i. One generic link
with symbolic r, o is derived here; the generated code loops over a table of them, so no
layout is ever derived or generated on its own.

:func:`derive` returns every expression the bench evaluates numerically; code generation
(:mod:`bench.ns.codegen`) turns them into straight-line compiled code. Nothing here runs at
import time of the bench: the generated module is committed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from bench.rig import PAPER_CORNER_SIGNS

if TYPE_CHECKING:  # derive() imports sympy: only regenerating the model needs it (~0.8 s)
    import sympy as sm

#: Order of the numeric parameter vector ``p`` of the generated NS code.
NS_PARAMETERS = ("mass", "gravity", "damping_translational", "damping_rotational",
                 "yaw_stiffness", "width", "depth", "height", "support_height")
#: Order of the numeric parameter vector of the predictive cord model.
CORD_PARAMETERS = ("width", "depth", "support_height", "stiffness", "pretension", "rest_length")
#: Order of a row of the link table ``pl`` of the generic NS code: the bench anchor r (A frame,
#: from T, m) and the fixed anchor o (N frame, from O, m); bench.rig.Specimen ``anchors`` and
#: ``fixed_ns``.
LINK_PARAMETERS = ("anchor_x", "anchor_y", "anchor_z", "fixed_x", "fixed_y", "fixed_z")
#: Order of a row of the link table ``pcl`` of the generic predictive-cord code: the link's
#: anchors as in LINK_PARAMETERS, then its stiffness k (N/m), its pretension f0 (N, the tension
#: at q = 0) and its rest length l0 (m, its length at q = 0).
CORD_LINK_PARAMETERS = LINK_PARAMETERS + ("stiffness", "pretension", "rest_length")


@dataclass(frozen=True)
class NSSymbolic:
    """Symbolic NS model and predictive cords.

    Shapes: ``M`` (6,6), ``f`` (6,), ``J`` (4,6), ``K`` (6,6) = d(M a + f + J^T lam)/dq,
    ``C`` (6,6) = df/du, ``tension`` (4,) linear-elastic cord tensions k delta + f0 (eqs (8)-(9)),
    ``K_ps`` (6,6) = -d(J^T tension)/dq (positive tangent stiffness of the predictive cords),
    ``d_tension`` (4,6) = d tension / dq, ``dcm`` (3,3) the paper's matrix (A.1).

    The generic link (any layout: the model of n links is the rigid body plus n of them):
    ``K_rigid`` (6,6) = d(M a + f)/dq; for one link with parameters ``link_params`` (bench
    anchor r in A, fixed anchor o in N) and interface force ``lam_link`` (scalar):
    ``J_link`` (1,6) its row of J (eqs (12)-(13)), ``K_link`` (6,6) = d(J_link^T lam)/dq, so
    that K = K_rigid + sum_i K_link(r_i, o_i, lam_i); with ``cord_link_params`` (r, o, k, f0,
    l0): ``tension_link`` (1,1) = k (|P Q| - l0) + f0, ``d_tension_link`` (1,6) and
    ``K_ps_link`` (6,6) = -d(J_link^T tension)/dq.
    """

    q: tuple[sm.Symbol, ...]
    u: tuple[sm.Symbol, ...]
    a: tuple[sm.Symbol, ...]
    lam: tuple[sm.Symbol, ...]
    loads: tuple[sm.Symbol, sm.Symbol]
    params: tuple[sm.Symbol, ...]
    cord_params: tuple[sm.Symbol, ...]
    M: sm.Matrix
    f: sm.Matrix
    J: sm.Matrix
    K: sm.Matrix
    C: sm.Matrix
    tension: sm.Matrix
    d_tension: sm.Matrix
    K_ps: sm.Matrix
    dcm: sm.Matrix
    corners: sm.Matrix
    energy_kinetic: sm.Expr
    energy_gravity: sm.Expr
    lam_link: sm.Symbol
    link_params: tuple[sm.Symbol, ...]
    cord_link_params: tuple[sm.Symbol, ...]
    K_rigid: sm.Matrix
    J_link: sm.Matrix
    K_link: sm.Matrix
    tension_link: sm.Matrix
    d_tension_link: sm.Matrix
    K_ps_link: sm.Matrix


def derive() -> NSSymbolic:
    """Derive the NS equations of motion with :class:`sympy.physics.mechanics.KanesMethod`:
    the paper's four cords (``J``, ``K``, the cord terms) and one generic link (the ``*_link``
    fields, the rigid-body ``K_rigid``) from the same rigid body."""
    import sympy as sm
    import sympy.physics.mechanics as me

    qs = me.dynamicsymbols("q_x q_y q_z q_phi q_theta q_psi")
    us = me.dynamicsymbols("u_x u_y u_z u_phi u_theta u_psi")
    m, g, c_t, c_r, k_psi, w, b, h, l = sm.symbols(
        "m g c_t c_r k_psi w b h l", positive=True)
    f_x, f_y = sm.symbols("f_x f_y", real=True)

    frame_n = me.ReferenceFrame("N")
    frame_a = frame_n.orientnew("A", "Space", qs[3:], "XYZ")
    frame_a.set_ang_vel(frame_n, frame_a.ang_vel_in(frame_n).subs(
        {sm.diff(qi, me.dynamicsymbols._t): ui for qi, ui in zip(qs, us)}))

    point_o = me.Point("O")
    point_o.set_vel(frame_n, 0)
    top = point_o.locatenew("T", qs[0] * frame_n.x + qs[1] * frame_n.y + (qs[2] - l) * frame_n.z)
    centre = top.locatenew("C", -h / 2 * frame_a.z)  # eq. (A.2)
    corners = [top.locatenew(f"P{i + 1}", sx * w / 2 * frame_a.x + sy * b / 2 * frame_a.y)
               for i, (sx, sy) in enumerate(PAPER_CORNER_SIGNS)]  # P1..P4, eqs (A.3)-(A.4)
    # One generic link: bench anchor P at r (A components, from T), fixed anchor Q at o
    # (N components, from O).
    r_x, r_y, r_z, o_x, o_y, o_z = sm.symbols("r_x r_y r_z o_x o_y o_z", real=True)
    anchor = top.locatenew("P", r_x * frame_a.x + r_y * frame_a.y + r_z * frame_a.z)
    fixed = point_o.locatenew("Q", o_x * frame_n.x + o_y * frame_n.y + o_z * frame_n.z)
    speeds = {sm.diff(qi, me.dynamicsymbols._t): ui for qi, ui in zip(qs, us)}
    for point in (top, centre, *corners, anchor):
        point.set_vel(frame_n, point.pos_from(point_o).dt(frame_n).subs(speeds))

    # Inertia about C, box with extents w, b, h along a_x, a_y, a_z (docs/design.md §4: eq. (4) as
    # printed pairs w with I_xx; the physical box has I_xx = m/12 (b^2 + h^2)).
    inertia = me.inertia(frame_a, m / 12 * (b**2 + h**2), m / 12 * (w**2 + h**2),
                         m / 12 * (w**2 + b**2))
    body = me.RigidBody("box", centre, frame_a, m, (inertia, centre))

    omega = frame_a.ang_vel_in(frame_n)
    force_c = f_x * frame_n.x + f_y * frame_n.y - g * m * frame_n.z - c_t * centre.vel(frame_n)
    torque_a = -k_psi * qs[5] * frame_a.z - c_r * omega  # eq. (5)
    loads = [(centre, force_c), (frame_a, torque_a)]

    kd = [qd - ui for qd, ui in zip(sm.Matrix(qs).diff(me.dynamicsymbols._t), us)]
    kane = me.KanesMethod(frame_n, q_ind=qs, u_ind=us, kd_eqs=kd)
    kane.kanes_equations([body], loads)

    q_syms = sm.symbols("q0:6", real=True)
    u_syms = sm.symbols("u0:6", real=True)
    a_syms = sm.symbols("a0:6", real=True)
    lam_syms = sm.symbols(f"lam0:{len(corners)}", real=True)
    plain = dict(zip(qs, q_syms)) | dict(zip(us, u_syms))

    def to_plain(expr):
        return sm.Matrix(expr).subs(plain)

    M = to_plain(kane.mass_matrix)
    f = -to_plain(kane.forcing)

    directions = []
    J = sm.zeros(len(corners), len(us))
    lengths = []
    for i, corner in enumerate(corners):
        r = point_o.pos_from(corner)  # from P_i to O
        length = sm.sqrt(r.dot(r))
        unit = r / length
        lengths.append(length)
        directions.append(unit)
        for j, uj in enumerate(us):
            J[i, j] = corner.vel(frame_n).diff(uj, frame_n).dot(unit)
    J = to_plain(J)

    a_vec = sm.Matrix(a_syms)
    lam_vec = sm.Matrix(lam_syms)
    residual = M * a_vec + f + J.T * lam_vec
    K = residual.jacobian(sm.Matrix(q_syms))
    C = f.jacobian(sm.Matrix(u_syms))

    k, f0, l0 = sm.symbols("k f_0 l_0", positive=True)
    tension = sm.Matrix([k * (to_plain(sm.Matrix([length]))[0] - l0) + f0 for length in lengths])
    d_tension = tension.jacobian(sm.Matrix(q_syms))
    K_ps = -(J.T * tension).jacobian(sm.Matrix(q_syms))

    dcm = to_plain(frame_a.dcm(frame_n))
    corner_pos = sm.Matrix([[corner.pos_from(point_o).dot(axis) for axis in frame_n]
                            for corner in corners])
    corner_pos = to_plain(corner_pos)
    v_c = centre.vel(frame_n)
    kinetic = (m * v_c.dot(v_c) / 2 + omega.dot(inertia.dot(omega)) / 2)
    kinetic = to_plain(sm.Matrix([kinetic]))[0]
    gravity = to_plain(sm.Matrix([m * g * centre.pos_from(point_o).dot(frame_n.z)]))[0]

    # The generic link (eqs (12)-(13) for one link): J_link (1,6), its share of K, and the
    # predictive linear-elastic link (eqs (8)-(9)) of stiffness k, pretension f0, rest length l0.
    # Every vector in N components, so that |P Q| is the norm of one (3,) column.
    lam_link = sm.Symbol("lam", real=True)
    span = to_plain(fixed.pos_from(anchor).to_matrix(frame_n))  # from P to Q
    link_length = sm.sqrt(span.dot(span))
    J_link = sm.Matrix([[to_plain(anchor.vel(frame_n).diff(uj, frame_n).to_matrix(frame_n))
                         .dot(span) / link_length for uj in us]])
    q_vec = sm.Matrix(q_syms)
    K_rigid = (M * a_vec + f).jacobian(q_vec)
    K_link = (J_link.T * lam_link).jacobian(q_vec)
    tension_link = sm.Matrix([k * (link_length - l0) + f0])
    d_tension_link = tension_link.jacobian(q_vec)
    K_ps_link = -(J_link.T * tension_link).jacobian(q_vec)

    return NSSymbolic(
        q=q_syms, u=u_syms, a=a_syms, lam=lam_syms, loads=(f_x, f_y),
        params=(m, g, c_t, c_r, k_psi, w, b, h, l), cord_params=(w, b, l, k, f0, l0),
        M=M, f=f, J=J, K=K, C=C, tension=tension, d_tension=d_tension, K_ps=K_ps,
        dcm=dcm, corners=corner_pos, energy_kinetic=kinetic, energy_gravity=gravity,
        lam_link=lam_link, link_params=(r_x, r_y, r_z, o_x, o_y, o_z),
        cord_link_params=(r_x, r_y, r_z, o_x, o_y, o_z, k, f0, l0), K_rigid=K_rigid,
        J_link=J_link, K_link=K_link, tension_link=tension_link,
        d_tension_link=d_tension_link, K_ps_link=K_ps_link)
