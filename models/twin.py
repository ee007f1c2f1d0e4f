"""MJCF of the twin: the monolithic truth of the mujoco plant (docs/design.md §1, plant 3).

The NS box itself hangs from the same four cords up to O: no table, no delay, no noise::

                 O  support_point, ns.support_height above the top face at q = 0
              .´/ \\`.
    P4 ---- P1 ----- P2 ---- P3   cord anchors on the top face (paper eqs (A.3)-(A.4))
    |            T            |   body frame: origin T, the top-face centre
    |            C            |   centre of mass C, h/2 below T (paper eq. (A.2))
    +-------------------------+   w (x) = ns.width, b (y) = ns.depth, h = ns.height

Mass ns.mass, inertia about C m/12 diag(b^2 + h^2, w^2 + h^2, w^2 + b^2) (the physical box,
docs/design.md §4). The cords are tendons with the cord actuators of models/hexapod.py
(:func:`models.hexapod.cord_actuator_xml`); damping, the yaw spring and the pulse load of
paper eq. (5) are applied by bench/plants/twin.py.
"""

from __future__ import annotations

import mujoco
import numpy as np

from bench.config import CELL_NAMES, DT, Scenario
from models.hexapod import cord_actuator_xml, cord_anchor_points, fmt, fmt_vec, look_at

#: Physics steps of the twin per control step (assumed; the twin is cheap, so it is stepped
#: finer than the plant: DT / 4).
TWIN_SUBSTEPS = 4
#: Height of the box's top face above the floor at q = 0, m (assumed, as the table surface).
TOP_FACE_HEIGHT = 1.45


def twin_xml(scenario: Scenario) -> str:
    """The twin's MJCF for ``scenario``."""
    ns = scenario.ns
    m, w, b, h = ns.mass, ns.width, ns.depth, ns.height
    inertia = (m / 12 * (b * b + h * h), m / 12 * (w * w + h * h), m / 12 * (w * w + b * b))
    top = np.array([0.0, 0.0, TOP_FACE_HEIGHT])
    o_point = top + np.array([0.0, 0.0, ns.support_height])
    anchors = cord_anchor_points(scenario)
    cord_attrs, _ = cord_actuator_xml(scenario)
    cam = (4.6, -1.9, 2.6)
    post = 0.95
    top_z = float(o_point[2]) + 0.12
    home_ctrl = [-scenario.pretension] * len(CELL_NAMES)
    L = []
    add = L.append
    add('<mujoco model="hexapod_twin">')
    add('  <compiler angle="radian" autolimits="true"/>')
    add(f'  <option timestep="{fmt(DT / TWIN_SUBSTEPS)}" integrator="implicitfast" '
        f'gravity="0 0 {fmt(-ns.gravity)}">')
    add('    <flag contact="disable"/>')
    add('  </option>')
    add('  <statistic center="0 0 1.4" extent="3"/>')
    add('  <visual>')
    add('    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>')
    add('    <global azimuth="135" elevation="-20" offwidth="1280" offheight="720"/>')
    add('  </visual>')
    add('  <default>')
    add('    <default class="twin">')
    add('      <geom contype="0" conaffinity="0"/>')
    add('      <default class="visual">')
    add('        <geom group="2" density="0" material="steel"/>')
    add('      </default>')
    add('      <default class="collision">')
    add('        <geom group="3" contype="1" conaffinity="1"/>')
    add('      </default>')
    add('      <default class="cord">')
    add(f'        <general {cord_attrs}/>')
    add('      </default>')
    add('    </default>')
    add('  </default>')
    add('  <asset>')
    add('    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.12 0.15" '
        'width="512" height="512"/>')
    add('    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.3" '
        'width="512" height="512"/>')
    add('    <material name="floor" texture="grid" texrepeat="8 8"/>')
    add('    <material name="steel" rgba="0.62 0.64 0.68 1"/>')
    add('    <material name="box" rgba="0.25 0.42 0.62 1"/>')
    add('    <material name="support" rgba="0.45 0.5 0.4 1"/>')
    add('  </asset>')
    add('  <worldbody>')
    add('    <light name="key" pos="3 -3 6" dir="-0.45 0.45 -0.77" directional="true" castshadow="false"/>')
    add(f'    <camera name="overview" pos="{fmt_vec(cam)}" xyaxes="{look_at(cam, (0, 0, 1.4))}"/>')
    add('    <geom name="floor" class="collision" group="0" type="plane" size="0 0 0.05" material="floor"/>')
    add(f'    <site name="support_point" pos="{fmt_vec(o_point)}" size="0.03" rgba="0.9 0.9 0.2 1"/>')
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)), start=1):
        add(f'    <geom name="support_post_{i}" class="visual" type="box" material="support" '
            f'size="0.05 0.05 {fmt(top_z / 2)}" pos="{fmt(sx * post)} {fmt(sy * post)} {fmt(top_z / 2)}"/>')
    diag = float(np.hypot(post, post))
    for i, yaw in enumerate((np.pi / 4, -np.pi / 4), start=1):
        add(f'    <geom name="support_beam_{i}" class="visual" type="box" material="support" '
            f'size="{fmt(diag)} 0.05 0.05" pos="0 0 {fmt(top_z + 0.05)}" euler="0 0 {fmt(yaw)}"/>')
    add(f'    <body name="box" pos="{fmt_vec(top)}">')
    add('      <freejoint name="box"/>')
    add(f'      <inertial pos="0 0 {fmt(-h / 2)}" mass="{fmt(m)}" diaginertia="{fmt_vec(inertia)}"/>')
    add(f'      <geom name="box" class="visual" type="box" material="box" size="{fmt(w / 2)} {fmt(b / 2)} '
        f'{fmt(h / 2)}" pos="0 0 {fmt(-h / 2)}"/>')
    add('      <site name="top_face" pos="0 0 0" size="0.02" group="4"/>')
    for i, name in enumerate(CELL_NAMES):
        add(f'      <site name="cord_anchor_{name}" pos="{fmt_vec(anchors[i])}" size="0.015"/>')
    add('    </body>')
    add('  </worldbody>')
    add('  <tendon>')
    for name in CELL_NAMES:
        add(f'    <spatial name="cord_{name}" width="0.012" rgba="0.1 0.1 0.1 1">')
        add(f'      <site site="cord_anchor_{name}"/>')
        add('      <site site="support_point"/>')
        add('    </spatial>')
    add('  </tendon>')
    add('  <actuator>')
    for name in CELL_NAMES:
        add(f'    <general name="cord_{name}" class="cord" tendon="cord_{name}"/>')
    add('  </actuator>')
    add('  <keyframe>')
    add(f'    <key name="home" ctrl="{fmt_vec(home_ctrl)}"/>')
    add('  </keyframe>')
    add('</mujoco>')
    return "\n".join(L) + "\n"


def build_twin(scenario: Scenario) -> mujoco.MjModel:
    """Compile the twin of ``scenario``."""
    return mujoco.MjModel.from_xml_string(twin_xml(scenario))
