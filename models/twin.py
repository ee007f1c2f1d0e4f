"""MJCF of the twin: the monolithic truth of the mujoco plant (docs/design.md §1, plant 3).

The NS box itself hangs from the plant's specimen (``scenario.links``: the same links, bench
anchors on its top face, fixed anchors in the world; the paper's four cords up to O by
default): no table, no delay, no noise::

                 O  support_point, ns.support_height above the top face at q = 0
              .´/ \\`.
    P4 ---- P1 ----- P2 ---- P3   cord anchors on the top face (paper eqs (A.3)-(A.4))
    |            T            |   body frame: origin T, the top-face centre
    |            C            |   centre of mass C, h/2 below T (paper eq. (A.2))
    +-------------------------+   w (x) = ns.width, b (y) = ns.depth, h = ns.height

Mass ns.mass, inertia about C m/12 diag(b^2 + h^2, w^2 + h^2, w^2 + b^2) (the physical box,
docs/design.md §4). The MJCF text is ``models/twin.xml.template``; the links (tendons, their
actuators, the ``cord`` default class and the fixed anchors' sites), the floor, light, camera
and support frame are the ones the rig draws too (``models/shared.xml.template``,
:mod:`models.scene`). Damping, the yaw spring and the pulse load of paper eq. (5) are applied
by bench/plants/twin.py.
"""

from __future__ import annotations

import mujoco
import numpy as np

from bench.config import DT, Scenario
from models.scene import compile_model, fmt, fmt_vec, render, scene_values

#: Physics steps of the twin per control step (assumed; the twin is cheap, so it is stepped
#: finer than the plant: DT / 4).
TWIN_SUBSTEPS = 4
#: Height of the box's top face above the floor at q = 0, m (assumed, as the table surface).
TOP_FACE_HEIGHT = 1.45
#: The twin's MJCF template (package data of ``models``), filled in by :func:`twin_values`.
TEMPLATE = "twin.xml.template"
#: (position, target) of the camera ``overview``, m (assumed).
OVERVIEW_CAMERA = ((4.6, -1.9, 2.6), (0.0, 0.0, 1.4))


def twin_values(scenario: Scenario) -> dict[str, str]:
    """Every number of ``twin.xml.template`` (and of the shared scene) for ``scenario``."""
    ns = scenario.ns
    m, w, b, h = ns.mass, ns.width, ns.depth, ns.height
    top = np.array([0.0, 0.0, TOP_FACE_HEIGHT])
    values = {
        "timestep": fmt(DT / TWIN_SUBSTEPS),
        "gravity": fmt_vec((0.0, 0.0, -ns.gravity)),
        "box_pos": fmt_vec(top),
        "box_com": fmt_vec((0.0, 0.0, -h / 2)),
        "box_mass": fmt(m),
        "box_inertia": fmt_vec((m / 12 * (b * b + h * h), m / 12 * (w * w + h * h),
                                m / 12 * (w * w + b * b))),
        "box_size": fmt_vec((w / 2, b / 2, h / 2)),
        "home_ctrl": fmt_vec([-t for t in scenario.links.pretension]),
    }
    values.update(scene_values(scenario, top, *OVERVIEW_CAMERA))
    return values


def twin_xml(scenario: Scenario) -> str:
    """The twin's MJCF for ``scenario``: ``twin.xml.template`` filled in by :func:`twin_values`."""
    return render(TEMPLATE, twin_values(scenario))


def build_twin(scenario: Scenario) -> mujoco.MjModel:
    """Compile the twin of ``scenario`` (ConfigError naming the link for a layout the MJCF
    cannot represent, :func:`models.scene.compile_model`)."""
    return compile_model(twin_xml(scenario), scenario.links)
