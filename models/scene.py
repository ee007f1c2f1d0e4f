"""What the hexapod rig and the twin both draw, and how their MJCF templates are filled in.

The MJCF text lives in package-data templates next to this module (dm_control's habit: the
model is a file, code edits only what varies):

- ``shared.xml.template``: the lab both models stand in (floor, key light, overview camera,
  support frame with the support point O) and the specimen's links (tendons ``cord_<link>``
  from the cord anchors to their fixed anchors, their ``cord`` default class and ``cord_<link>``
  actuators, a world site ``fixed_anchor_<link>`` for a fixed anchor other than O);
- ``hexapod.xml.template`` (models/hexapod.py) and ``twin.xml.template`` (models/twin.py):
  the two models, each a whole MJCF file in MuJoCo Menagerie's layout.

A model template takes a section of the shared template where a line holds only
``${scene_<section>}`` (``scene_worldbody``, ``scene_asset``, ...), indented like that line.
Then every repeated block is expanded: the lines between a line holding only ``${each KIND}``
and one holding only ``${end KIND}`` are written once per item of ``values[KIND]`` (a list of
:class:`Item`), in order, with ``${KIND}`` the item's name and ``${KIND.field}`` one of its
fields (six legs, the links, the support posts: one block each instead of hand-unrolled
copies). Last every ``${name}`` is filled in from the values the model's module computes from
the :class:`bench.config.Scenario` (numbers as MJCF text, 10 significant digits; positions of
the specimen exactly, :func:`fmt_exact`). Every placeholder must get a value and every value,
and every field of an item, must have a placeholder (KeyError/ValueError otherwise), so a
template and its module cannot drift apart silently.

Why text blocks and not ``mujoco.MjSpec``: the templates stay the readable MJCF files they
are (Menagerie's layout, diffable, ``scene.xml`` packaged for viewing), the compiled models of
the default scenarios stay identical element for element (tests/test_models.py's fingerprint),
and a block keeps the order of the elements it repeats, which fixes the compiled ids (legs
1..6, then the links in the specimen's order).

The shared template is spliced as text rather than by MuJoCo's ``<include>``: its numbers
(the support frame's height, the cord law) vary with the scenario, and the rig's own
elements must follow the lab's in each section so that the compiled ids stay in order.
"""

from __future__ import annotations

import math
import re
import string
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources

import mujoco
import numpy as np

from bench.config import Scenario
from bench.errors import ConfigError
from bench.rig import DAMPER_LAWS, Specimen

#: The shared template (package data of ``models``).
SHARED_TEMPLATE = "shared.xml.template"
#: Cord actuator force bound, N (numerical bound of the clamp; far above any cord force).
CORD_FORCE_BOUND = 1.0e6
#: Support posts stand at (+-x, +-y) with x = y = this, m (assumed: clear of the table plate).
SUPPORT_POST_OFFSET = 0.95
#: Corners of the support frame's posts, (sign x, sign y) of SUPPORT_POST_OFFSET (assumed).
SUPPORT_POST_SIGNS = ((-1, -1), (1, -1), (1, 1), (-1, 1))
#: Half width of a post's and a beam's square section, m (assumed).
SUPPORT_HALF_SECTION = 0.05
#: Height of the posts' tops above O, m (assumed: room for the hanger above O).
SUPPORT_TOP_ABOVE_O = 0.12
#: The site of the support point O, where a link whose fixed anchor is O ends.
SUPPORT_SITE = "support_point"
#: Characters an MJCF name of a link may carry (the link name is part of element names).
_MJCF_NAME = re.compile(r"[A-Za-z0-9_-]+")

_BLOCK = re.compile(r"^( *)\$\{scene_(\w+)\}\n", re.M)
_SECTION = re.compile(r"^  <(\w+)>\n(.*?)^  </\1>\n", re.M | re.S)
_EACH = re.compile(r"^ *\$\{each (\w+)\}\n(.*?)^ *\$\{end \1\}\n", re.M | re.S)


@dataclass(frozen=True)
class Item:
    """One item of a repeated template block: ``${KIND}`` is ``name``, ``${KIND.f}`` is
    ``fields["f"]`` (MJCF text)."""

    name: str
    fields: Mapping[str, str] = field(default_factory=dict)


def fmt(x: float) -> str:
    """A number as MJCF text (10 significant digits)."""
    return f"{x:.10g}"


def fmt_vec(values) -> str:
    """A vector as MJCF text."""
    return " ".join(fmt(float(x)) for x in values)


def fmt_exact(values) -> str:
    """A vector as MJCF text that reads back as the same floats: 10 significant digits where
    they do (the text of :func:`fmt_vec`), the shortest round-trip form otherwise (a link's
    anchors, so that a tendon's length at q = 0 is the specimen's rest length)."""
    out = []
    for x in values:
        x = float(x)
        text = fmt(x)
        out.append(text if float(text) == x else repr(x))
    return " ".join(out)


def look_at(pos, target) -> str:
    """xyaxes of a camera at ``pos`` looking at ``target`` with z up."""
    fwd = np.asarray(target, float) - np.asarray(pos, float)
    fwd /= np.linalg.norm(fwd)
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    return fmt_vec(np.concatenate([x, y]))


def _link_key(i: int, name: str) -> str:
    return f"specimen.links[{i}].{name}"


def check_links(links: Specimen) -> None:
    """ConfigError naming ``specimen.links[i].<field>`` for a link the MJCF cannot carry: a
    name that is not a valid part of an MJCF element name, a non-finite anchor."""
    for i, name in enumerate(links.names):
        if not _MJCF_NAME.fullmatch(name):
            raise ConfigError(_link_key(i, "name"), f"link {name!r:.40} cannot name MJCF "
                              "elements (letters, digits, '_' and '-' only)")
        for what, points in (("anchor", links.anchors), ("fixed", links.fixed)):
            if not np.all(np.isfinite(points[i])):
                raise ConfigError(_link_key(i, what), f"link {name!r} has a non-finite {what}")


def fixed_at_support(links: Specimen, support_height: float) -> np.ndarray:
    """(n,) bool: which links end at the support point O (their fixed anchor is exactly O,
    ``support_height`` above the table surface), and so at the site ``support_point``."""
    o_point = np.array([0.0, 0.0, support_height])
    return np.array([np.array_equal(f, o_point) for f in links.fixed], dtype=bool)


def fixed_site_names(links: Specimen, support_height: float) -> tuple[str, ...]:
    """The site each link's tendon ends at: ``support_point`` (O) or ``fixed_anchor_<link>``."""
    at_o = fixed_at_support(links, support_height)
    return tuple(SUPPORT_SITE if o else f"fixed_anchor_{name}"
                 for name, o in zip(links.names, at_o))


def _law_attributes(k: float, l0: float, c: float, clamped: bool) -> str:
    """The cord actuator's law attributes: force ctrl + k l0 - k L - c dL/dt, clamped to <= 0
    for the tension-only links."""
    return (f'biasprm="{fmt_vec((k * l0, -k, -c))}" forcelimited='
            f'"{"true" if clamped else "false"}"')


def cord_values(scenario: Scenario) -> dict[str, object]:
    """The links' numbers: the ``cord`` default class and the ``link`` items.

    A cord actuator is a ``general`` actuator on the cord tendon with force
    ``ctrl + k l0 - k L - c dL/dt`` (L the tendon length): the elastic and viscous parts of the
    link's law act at every physics step, and ``ctrl`` carries the rest (pretension,
    hysteresis), set once per control step by :class:`bench.ps.cordlaw.CordLaw`. A positive
    tendon force pushes, so the tension is minus the actuator force. Tension-only laws clamp
    the force to ``<= 0`` (never pushes when slack, at every physics step). The law's numbers
    (k l0, -k, -c and the clamp) sit in the ``cord`` class when every link shares them (the
    paper's cords), on each actuator otherwise.

    A damper link (``viscous``, ``mr_damper``) is the same actuator with biasprm 0 here: its
    native stiffness and damping depend on its law's state (bench/ps/linklaws.py's split), so
    the plant and the twin write them into its biasprm at reset and every control step
    (bench/ps/cordlaw.py) and its ``ctrl`` carries the rest. Its force is never clamped: a
    damper pushes in compression.
    """
    links = scenario.links
    check_links(links)
    laws = []
    for i, law in enumerate(links.laws):
        damper = law in DAMPER_LAWS
        c = 0.0 if law == "linear" or damper else float(links.damping[i])
        k = 0.0 if damper else float(links.stiffness[i])
        laws.append(_law_attributes(k, float(links.rest_length[i]), c,
                                    bool(links.tension_only[i])))
    shared = all(a == laws[0] for a in laws)
    sites = fixed_site_names(links, scenario.ns.support_height)
    items = [Item(name, {"anchor": fmt_exact(links.anchors[i]), "fixed_site": sites[i],
                         "law": "" if shared else " " + laws[i]})
             for i, name in enumerate(links.names)]
    return {"cord_law": " " + laws[0] if shared else "",
            "cord_forcerange": fmt_vec((-CORD_FORCE_BOUND, 0.0)), "link": items}


def scene_values(scenario: Scenario, surface: np.ndarray, overview_pos, overview_target
                 ) -> dict[str, object]:
    """Every number of the shared template: the support frame around O (``ns.support_height``
    above ``surface``, the world position of the table surface / top face at q = 0), the
    overview camera at ``overview_pos`` looking at ``overview_target``, the links and the
    world sites of their fixed anchors other than O."""
    support_point = surface + np.array([0.0, 0.0, scenario.ns.support_height])
    top = float(support_point[2]) + SUPPORT_TOP_ABOVE_O
    half = SUPPORT_HALF_SECTION
    post = SUPPORT_POST_OFFSET
    links = scenario.links
    at_o = fixed_at_support(links, scenario.ns.support_height)
    values = {"overview_pos": fmt_vec(overview_pos),
              "overview_xyaxes": look_at(overview_pos, overview_target),
              "support_point": fmt_vec(support_point),
              "support_post_size": fmt_vec((half, half, top / 2)),
              "support_beam_size": fmt_vec((math.hypot(post, post), half, half)),
              "support_beam_pos": fmt_vec((0.0, 0.0, top + half)),
              "post": [Item(str(i), {"pos": fmt_vec((sx * post, sy * post, top / 2))})
                       for i, (sx, sy) in enumerate(SUPPORT_POST_SIGNS, start=1)],
              "fixed": [Item(name, {"pos": fmt_exact(surface + links.fixed[i])})
                        for i, name in enumerate(links.names) if not at_o[i]]}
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


def _expand(template: str, text: str, items: Mapping[str, Sequence[Item]]) -> str:
    """Every ``${each KIND}`` block of ``text`` written once per item of ``items[KIND]``."""
    used: dict[str, set[str]] = {}  # the fields each kind's blocks use

    def block(match: re.Match) -> str:
        kind, body = match.group(1), match.group(2)
        if kind not in items:
            raise KeyError(f"{template}: no items for the block {kind!r}")
        pattern = re.compile(r"\$\{" + kind + r"(?:\.(\w+))?\}")
        used.setdefault(kind, set()).update(m.group(1) for m in pattern.finditer(body)
                                            if m.group(1))

        def one(m: re.Match, item: Item) -> str:
            return item.name if m.group(1) is None else item.fields[m.group(1)]

        return "".join(pattern.sub(lambda m, item=item: one(m, item), body)
                       for item in items[kind])

    text = _EACH.sub(block, text)
    for kind, kind_items in items.items():
        if kind not in used:
            raise ValueError(f"{template}: no block for the items {kind!r}")
        for item in kind_items:
            unused = set(item.fields) - used[kind]
            if unused:
                raise ValueError(f"{template}: no placeholder for {kind}.{sorted(unused)}")
    return text


def render(template: str, values: Mapping[str, object]) -> str:
    """The model template ``template`` with the shared sections spliced in, its repeated blocks
    expanded (a value that is a list of :class:`Item` feeds the block of its name) and the
    other ``values`` (str) filled in. Raises KeyError for a placeholder or a block without a
    value, ValueError for a value or an item field without a placeholder."""
    sections = shared_sections()
    text = _BLOCK.sub(lambda m: textwrap.indent(sections[m.group(2)], m.group(1)),
                      read_template(template))
    items = {k: v for k, v in values.items() if isinstance(v, list)}
    text = _expand(template, text, items)
    filled = string.Template(text)
    scalars = {k: v for k, v in values.items() if k not in items}
    unused = set(scalars) - set(filled.get_identifiers())
    if unused:
        raise ValueError(f"{template}: no placeholder for {sorted(unused)}")
    return filled.substitute(scalars)


#: Prefixes of the MJCF elements of a link (longest first): its cord anchor site, fixed anchor
#: site, load cell (body, geom, site, sensor) and cord (tendon, actuator).
LINK_ELEMENT_PREFIXES = ("cord_anchor_", "fixed_anchor_", "load_cell_", "cord_")


def link_of_element(name: str, links: Specimen) -> int | None:
    """Index of the link whose MJCF element is named ``name``, or None."""
    for prefix in LINK_ELEMENT_PREFIXES:
        if name.startswith(prefix) and name[len(prefix):] in links.names:
            return links.names.index(name[len(prefix):])
    return None


def _elements_named_in(message: str, text: str) -> list[str]:
    """The element names a MuJoCo compiler message points at: the one it names, and the
    nearest named element at or above the line it gives."""
    names = re.findall(r"Element name '([^']*)'", message)
    line = re.search(r"line (\d+)", message)
    if line:
        for row in reversed(text.splitlines()[:int(line.group(1))]):
            found = re.search(r' name="([^"]+)"', row)
            if found:
                names.append(found.group(1))
                break
    return names


def compile_model(text: str, links: Specimen) -> mujoco.MjModel:
    """Compile the MJCF ``text`` of a model carrying ``links``; a compiler error on an element
    of a link (:data:`LINK_ELEMENT_PREFIXES` + its name) is a ConfigError naming
    ``specimen.links[i]``, not a traceback; any other error is raised as it is."""
    try:
        return mujoco.MjModel.from_xml_string(text)
    except ValueError as error:
        message = str(error).strip()
        for element in _elements_named_in(message, text):
            i = link_of_element(element, links)
            if i is not None:
                first = message.splitlines()[0] if message else "error"
                raise ConfigError(f"specimen.links[{i}]", f"link {links.names[i]!r}: the MJCF "
                                  f"cannot represent it (MuJoCo: {first})") from None
        raise
