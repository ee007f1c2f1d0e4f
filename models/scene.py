"""What the hexapod rig and the twin both draw, and how their MJCF templates are filled in.

The MJCF text lives in package-data templates next to this module (dm_control's habit: the
model is a file, code edits only what varies):

- ``shared.xml.template``: the lab both models stand in (floor, key light, overview camera,
  support frame with the support point O) and the four cords (tendons ``cord_i`` from the
  cord anchors up to O, their ``cord`` default class and ``cord_i`` actuators);
- ``hexapod.xml.template`` (models/hexapod.py) and ``twin.xml.template`` (models/twin.py):
  the two models, each a whole MJCF file in MuJoCo Menagerie's layout.

A model template takes a section of the shared template where a line holds only
``${scene_<section>}`` (``scene_worldbody``, ``scene_asset``, ...), indented like that line;
then every ``${name}`` is filled in from the values the model's module computes from the
:class:`bench.config.Scenario` (numbers as MJCF text, 10 significant digits). Every
placeholder must get a value and every value must have a placeholder (KeyError/ValueError
otherwise), so a template and its module cannot drift apart silently.

The shared template is spliced as text rather than by MuJoCo's ``<include>``: its numbers
(the support frame's height, the cord law) vary with the scenario, and the rig's own
elements must follow the lab's in each section so that the compiled ids stay in order.
"""

from __future__ import annotations

import math
import re
import string
import textwrap
from collections.abc import Mapping
from importlib import resources

import numpy as np

from bench.config import Scenario

#: The shared template (package data of ``models``).
SHARED_TEMPLATE = "shared.xml.template"
#: Cord actuator force bound, N (numerical bound of the clamp; far above any cord force).
CORD_FORCE_BOUND = 1.0e6
#: Support posts stand at (+-x, +-y) with x = y = this, m (assumed: clear of the table plate).
SUPPORT_POST_OFFSET = 0.95
#: Half width of a post's and a beam's square section, m (assumed).
SUPPORT_HALF_SECTION = 0.05
#: Height of the posts' tops above O, m (assumed: room for the hanger above O).
SUPPORT_TOP_ABOVE_O = 0.12

_BLOCK = re.compile(r"^( *)\$\{scene_(\w+)\}\n", re.M)
_SECTION = re.compile(r"^  <(\w+)>\n(.*?)^  </\1>\n", re.M | re.S)


def fmt(x: float) -> str:
    """A number as MJCF text (10 significant digits)."""
    return f"{x:.10g}"


def fmt_vec(values) -> str:
    """A vector as MJCF text."""
    return " ".join(fmt(float(x)) for x in values)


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


def cord_values(scenario: Scenario) -> dict[str, str]:
    """The ``cord`` default class's numbers.

    A cord actuator is a ``general`` actuator on the cord tendon with force
    ``ctrl + k l0 - k L - c dL/dt`` (L the tendon length): the elastic and viscous parts of the
    cord law act at every physics step, and ``ctrl`` carries the rest (pretension, hysteresis,
    clamp), set once per control step by :class:`bench.ps.cordlaw.CordLaw`. A positive tendon force
    pushes, so the tension is minus the actuator force. Tension-only laws clamp the force to
    ``<= 0`` (never pushes when slack, at every physics step).
    """
    cords = scenario.cords
    k = cords.stiffness
    c = 0.0 if cords.law == "linear" else cords.damping
    l0 = scenario.cord_rest_length
    return {"cord_biasprm": fmt_vec((k * l0, -k, -c)),
            "cord_forcelimited": "false" if cords.law == "linear" else "true",
            "cord_forcerange": fmt_vec((-CORD_FORCE_BOUND, 0.0))}


def scene_values(scenario: Scenario, support_point: np.ndarray, overview_pos, overview_target
                 ) -> dict[str, str]:
    """Every number of the shared template: the support frame around ``support_point`` (O,
    world frame), the overview camera at ``overview_pos`` looking at ``overview_target``, and
    the cords."""
    top = float(support_point[2]) + SUPPORT_TOP_ABOVE_O
    half = SUPPORT_HALF_SECTION
    post = SUPPORT_POST_OFFSET
    values = {"overview_pos": fmt_vec(overview_pos),
              "overview_xyaxes": look_at(overview_pos, overview_target),
              "support_point": fmt_vec(support_point),
              "support_post_size": fmt_vec((half, half, top / 2)),
              "support_beam_size": fmt_vec((math.hypot(post, post), half, half)),
              "support_beam_pos": fmt_vec((0.0, 0.0, top + half))}
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)), start=1):
        values[f"support_post_{i}"] = fmt_vec((sx * post, sy * post, top / 2))
    values.update(cord_values(scenario))
    return values


def read_template(name: str) -> str:
    """Text of the package-data template ``name``."""
    return resources.files("models").joinpath(name).read_text()


def shared_sections() -> dict[str, str]:
    """The sections of the shared template, ``{"worldbody": inner lines, ...}``, dedented to
    column 0."""
    return {tag: textwrap.dedent(body)
            for tag, body in _SECTION.findall(read_template(SHARED_TEMPLATE))}


def render(template: str, values: Mapping[str, str]) -> str:
    """The model template ``template`` with the shared sections spliced in and ``values``
    filled in. Raises KeyError for a placeholder without a value, ValueError for a value
    without a placeholder."""
    sections = shared_sections()
    text = _BLOCK.sub(lambda m: textwrap.indent(sections[m.group(2)], m.group(1)),
                      read_template(template))
    filled = string.Template(text)
    unused = set(values) - set(filled.get_identifiers())
    if unused:
        raise ValueError(f"{template}: no placeholder for {sorted(unused)}")
    return filled.substitute(values)
