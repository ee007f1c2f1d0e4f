"""The rig as data: the one home of every fact of the test rig that code elsewhere reads.

- The control period (2048 Hz, paper Sec. 2.2) and the names of the six DOFs and six legs.
- The **specimen**: a list of links, each from an anchor on the test bench (a load cell
  carries it) to a fixed anchor (the support, the floor, a wall), with its law and the law's
  parameters. :func:`resolve` turns the ``specimen`` and ``cords`` sections of a scenario into
  a :class:`Specimen` of plain arrays, checks it (``specimen.links[i].<field>`` names a bad
  value) and computes what follows from it (rest lengths, the pretensions that hold the box at
  q = 0). Every other module takes the number of links and their names from it, or from the
  shapes of the arrays it is handed.

Frames. A bench anchor is given in the table frame: origin at the centre of the table surface
(the NS's top face T), x, y along the surface, z up. A fixed anchor is given in the same
frame at the neutral pose (q = 0), so that the support point O of the paper is (0, 0,
``ns.support_height``) and a point on the floor has z = -``hexapod.surface_height``. The NS
(bench/ns/) has its origin at O: its fixed anchors are the same points shifted by
(0, 0, -``ns.support_height``).

The paper's specimen is the default: an empty ``specimen.links`` stands for its four cords
P1..P4 at the corners of the ``ns.width`` x ``ns.depth`` load-cell rectangle (paper eqs
(A.3)-(A.4)), all up to O, every parameter from ``cords.*``. Code that has a generated fast
path for exactly that layout (bench/ns/generated.py) takes it when :attr:`Specimen.paper_layout`
is true.

This module imports nothing of the bench but its errors: the configuration (bench/config.py)
and the MJCF builders (models/) read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from bench.errors import ConfigError

#: Control rate of the bench, 2048 Hz (paper Sec. 2.2); the period DT = 2^-11 s is exact in
#: binary, and time is always k DT with an integer step k.
CONTROL_RATE_HZ = 2048
DT = 1.0 / CONTROL_RATE_HZ

#: The table's and the NS's six DOFs, in the order of every pose array (m and rad).
DOF_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
N_DOF = len(DOF_NAMES)
#: DOFs [0, N_TRANSLATIONS) are translations (m), the rest rotations (rad).
N_TRANSLATIONS = 3
#: The hexapod's legs, in the order of every leg array (lengths, servos, joints).
LEG_NAMES = ("1", "2", "3", "4", "5", "6")
N_LEGS = len(LEG_NAMES)

@dataclass(frozen=True)
class PlantKind:
    """One kind of ``run.plant``: what it is and what builds it; a new plant kind is one
    entry of :data:`PLANTS`.

    ``hybrid``: a PS + TS stand-in a coordinator drives through the loop (else a monolithic
    simulation of the emulated system, run whole); ``builder``: "module:Class" of a hybrid
    plant (bench.plants.base.Plant), or "module:function" of a monolithic simulation
    (``function(scenario, **options)`` returns t, q, qd, lam; ``lam_is_tension``: its lam is
    the links' tension, else the NS interface force); ``truth``: the plant kind whose
    run is this plant's monolithic truth (reference_error), or None; ``hexapod``: the plant is
    the MuJoCo hexapod (legs, leg-stroke interlock, the viewer); ``scene``: "rig" or "twin",
    the MJCF a video of it draws (None: nothing to draw).
    """

    name: str
    description: str
    hybrid: bool
    builder: str
    options: tuple[tuple[str, Any], ...] = ()
    lam_is_tension: bool = False
    truth: str | None = None
    hexapod: bool = False
    scene: str | None = None


#: Every plant kind (``run.plant``), the hybrid ones first.
PLANTS: dict[str, PlantKind] = {kind.name: kind for kind in (
    PlantKind("ideal", "first-order-lag TS with linear cords (paper Sec. 4.1)", hybrid=True,
              builder="bench.plants.ideal:IdealPlant", truth="reference", scene="twin"),
    PlantKind("mujoco", "the MuJoCo hexapod, its legs, load cells, links and sensors",
              hybrid=True, builder="bench.plants.mujoco_plant:MujocoPlant", truth="twin",
              hexapod=True, scene="rig"),
    PlantKind("twin", "monolithic truth of the mujoco plant: the box on the links in MuJoCo",
              hybrid=False, builder="bench.plants.twin:simulate_twin", lam_is_tension=True,
              scene="twin"),
    PlantKind("reference", "monolithic NS on linear-elastic links (the ideal plant's truth)",
              hybrid=False, builder="bench.ns.reference:simulate"),
    PlantKind("reference-linear", "the monolithic system linearized about q = 0",
              hybrid=False, builder="bench.ns.reference:simulate",
              options=(("linear", True),), truth="reference"),
)}
#: The plant kinds that are hybrid tests (a coordinator, a loop) and the monolithic ones.
HYBRID_PLANTS = tuple(name for name, kind in PLANTS.items() if kind.hybrid)
MONOLITHIC_PLANTS = tuple(name for name, kind in PLANTS.items() if not kind.hybrid)

#: Most links a specimen may have (assumed: the predictive models' cost grows with the square
#: of the link count, README "Performance").
MAX_LINKS = 16
#: The cord laws (bench/ps/cordlaw.py): links that hang with a pretension and carry the
#: box's weight at q = 0 (``kelvin_voigt``: a cord-like spring and dashpot in parallel,
#: bench/ps/linklaws.py). ``cords.law`` is one of them.
CORD_LAWS = ("linear", "tension_only", "hysteretic", "kelvin_voigt")
#: The damper laws (bench/ps/linklaws.py): rate-dependent links that carry no static force
#: (pretension 0; the gravity balance is solved over the cord links).
DAMPER_LAWS = ("viscous", "mr_damper")
#: The laws a link may follow.
LINK_LAWS = CORD_LAWS + DAMPER_LAWS
#: Laws whose force is a tension that never pushes (slack at zero); a ``kelvin_voigt`` link
#: with ``tension_only = true`` is one too (:attr:`Specimen.tension_only`). The load-cell
#: slack check covers every cord law (bench/loop/interlocks.py: the paper's linear cords hang
#: in tension too), never a damper (its cell reads its force, negative in compression).
TENSION_ONLY_LAWS = ("tension_only", "hysteretic")
#: The cord fields of a link (``cords.*`` fills in the ones a cord link leaves empty); a
#: damper link takes none of them.
CORD_FIELDS = ("stiffness", "pretension", "damping", "hysteresis", "yield_elongation")
#: The fields each law takes beyond :data:`CORD_FIELDS` (its own, bench/ps/linklaws.py;
#: empty = the law's default there). A field of another law is refused on a link.
LAW_FIELDS: dict[str, tuple[str, ...]] = {
    "linear": (), "tension_only": (), "hysteretic": (), "kelvin_voigt": ("tension_only",),
    "viscous": ("damping", "alpha", "v_lin"),
    "mr_damper": ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "x0", "alpha_a", "alpha_b", "gamma",
                  "beta", "A", "n", "eta", "voltage", "voltage_schedule", "force_scale"),
}
#: Largest MR command voltage, V: the range Spencer et al. (1997) identified their Table 1 on
#: (0-2.25 V; bench/ps/linklaws.py MR_VOLTAGE_MAX, the same number).
MR_VOLTAGE_MAX = 2.25
#: The MR model's Bouc-Wen shape parameters gamma and beta when a link leaves them empty,
#: 1/m^2: Spencer et al. (1997) Table 1, 363 cm^-2 (bench/ps/linklaws.py's defaults, the same
#: numbers), so that |beta| <= gamma is checked before anything runs.
MR_GAMMA_BETA = 363.0e4
#: Every field some law takes beyond the cord fields.
LAW_ONLY_FIELDS = tuple(dict.fromkeys(f for fields in LAW_FIELDS.values() for f in fields
                                      if f not in CORD_FIELDS))
#: Names of the paper's four cords and load cells, P1..P4 (paper Fig. 4).
PAPER_LINK_NAMES = ("1", "2", "3", "4")
#: Corners of the paper's cords as (sign x, sign y) of (w/2, b/2), P1..P4 (paper eqs
#: (A.3)-(A.4)).
PAPER_CORNER_SIGNS = ((-1, 1), (1, 1), (1, -1), (-1, -1))
#: Shortest link at q = 0, m (assumed: a shorter one has no meaningful direction).
MIN_LINK_LENGTH = 0.01
#: Two bench anchors closer than this hold one load cell's place, m (assumed).
MIN_ANCHOR_SPACING = 0.01
#: A pretension solved for gravity must balance the weight to this share of m g (assumed).
BALANCE_TOLERANCE = 1e-9
#: Smallest eigenvalue, relative to the diagonal, of the diagonally scaled stiffness at q = 0
#: that counts as restrained (assumed; the paper's layout has 0.06, a missing restraint 0).
MIN_RELATIVE_STIFFNESS = 1e-6
#: Characters a link name may use (it becomes MJCF names and file columns).
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")


@dataclass(frozen=True, eq=False)
class Specimen:
    """A resolved specimen of n links; every array is read-only, one row or entry per link.

    ``anchors`` (n, 3) m: bench anchors in the table frame; ``fixed`` (n, 3) m: fixed anchors
    in the table frame at q = 0; ``fixed_ns`` (n, 3) m: the same in the NS frame (origin O).
    ``laws`` the law of each link; ``stiffness`` N/m, ``damping`` N/(m/s), ``hysteresis`` (-),
    ``yield_elongation`` m: the cord laws' parameters (a damper link has stiffness, damping
    and pretension 0 here: its law's parameters are ``law_fields``); ``rest_length`` m: the
    length at q = 0 (the zero of the elongation, paper eq. (9)); ``pretension`` N: the tension
    at q = 0 (0 for a damper: it carries no static force). ``law_fields`` per link the
    fields of :data:`LAW_FIELDS` the link gives (a damper's ``damping`` among them; the
    damper laws' defaults are bench/ps/linklaws.py's, filled in by ``build_law`` there);
    ``tension_only`` (n,) bool: the links that never push (the actuator clamps them).
    """

    names: tuple[str, ...]
    laws: tuple[str, ...]
    anchors: np.ndarray
    fixed: np.ndarray
    fixed_ns: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    hysteresis: np.ndarray
    yield_elongation: np.ndarray
    rest_length: np.ndarray
    pretension: np.ndarray
    paper_layout: bool
    law_fields: tuple[dict[str, Any], ...] = ()
    tension_only: np.ndarray | None = None

    @property
    def dampers(self) -> tuple[int, ...]:
        """Indices of the damper links (:data:`DAMPER_LAWS`), in order."""
        return tuple(i for i, law in enumerate(self.laws) if law in DAMPER_LAWS)

    @property
    def n(self) -> int:
        """The number of links (and of load cells)."""
        return len(self.names)

    @property
    def cell_names(self) -> tuple[str, ...]:
        """The load cells' names: a link's cell carries its name."""
        return self.names

    def uniform(self, name: str) -> float | None:
        """The value of the per-link parameter ``name`` if every link has the same, else None."""
        values = getattr(self, name)
        first = float(values[0])
        return first if all(float(v) == first for v in values) else None

    def describe(self) -> str:
        """One line: how many links, which laws."""
        laws = sorted(set(self.laws))
        shape = "the paper's four cords" if self.paper_layout else f"{self.n} links"
        return f"{shape} ({', '.join(laws)})"


def _vector(key: str, value: Any) -> np.ndarray:
    out = np.array(value, dtype=float).reshape(3)
    if not np.all(np.isfinite(out)):
        raise ConfigError(key, f"must be finite, got {list(value)}")
    return out


def _frozen(array) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) of space-fixed X-Y-Z Euler angles (the NS's and the
    table's, models/hexapod.py ``rotation_entries``); for the restraint check only."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    return np.array([[ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
                     [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
                     [-st, sf * ct, cf * ct]])


def _potential(q, anchors, fixed, rest, stiffness, pretension, weight, com_depth, yaw_k):
    """Potential energy (J) of the box on linear-elastic links at pose q (6,), table frame:
    sum k/2 delta^2 + f0 delta over the links, gravity at C (com_depth below T) and the yaw
    spring (paper eq. (5))."""
    R = _rotation(q[3], q[4], q[5])
    points = q[:3] + anchors @ R.T
    delta = np.linalg.norm(fixed - points, axis=1) - rest
    z_c = q[2] - com_depth * R[2, 2]
    return (float(np.sum(0.5 * stiffness * delta ** 2 + pretension * delta))
            + weight * z_c + 0.5 * yaw_k * q[5] ** 2)


def stiffness_at_rest(specimen: Specimen, ns) -> np.ndarray:
    """The monolithic system's stiffness (6, 6) at q = 0 with linear-elastic links of the
    specimen's stiffness and pretension, gravity and the yaw spring: the Hessian of the
    potential, by central differences (step 1e-4 m or rad; accurate to about 1e-8 of its
    entries, enough for the restraint check of :func:`resolve`)."""
    h = 1e-4
    args = (specimen.anchors, specimen.fixed, specimen.rest_length, specimen.stiffness,
            specimen.pretension, ns.mass * ns.gravity, ns.height / 2, ns.yaw_stiffness)
    K = np.zeros((6, 6))
    eye = np.eye(6) * h
    for i in range(6):
        for j in range(i, 6):
            v = (_potential(eye[i] + eye[j], *args) - _potential(eye[i] - eye[j], *args)
                 - _potential(eye[j] - eye[i], *args) + _potential(-eye[i] - eye[j], *args))
            K[i, j] = K[j, i] = v / (4 * h * h)
    return K


def _link_key(i: int, field: str) -> str:
    return f"specimen.links[{i}].{field}"


def _paper_links(ns) -> tuple[list[np.ndarray], list[np.ndarray]]:
    w, b = ns.width, ns.depth
    anchors = [np.array([sx * w / 2, sy * b / 2, 0.0]) for sx, sy in PAPER_CORNER_SIGNS]
    fixed = [np.array([0.0, 0.0, ns.support_height]) for _ in PAPER_CORNER_SIGNS]
    return anchors, fixed


def _lengths(anchors: Sequence[np.ndarray], fixed: Sequence[np.ndarray]) -> np.ndarray:
    """|fixed - anchor| of each link, as sqrt(dx dx + dy dy + dz dz) (the paper's l0 of eq. (9)
    to the last bit for its layout)."""
    out = []
    for a, o in zip(anchors, fixed):
        dx, dy, dz = (float(o[0] - a[0]), float(o[1] - a[1]), float(o[2] - a[2]))
        out.append(math.sqrt(dx * dx + dy * dy + dz * dz))
    return np.array(out)


def _gravity_pretensions(anchors, fixed, lengths, given: list[float | None], ns,
                         paper: bool) -> np.ndarray:
    """Tensions at q = 0 that hold the box at rest there; ``given`` entries stay as they are.

    Equal shares (every link rising the same share of its length, moments balanced by equal
    tensions: the paper's layout, a ring of equal cords) give paper eq. (8) generalized,
    f0 = m g l0 / (n l), written as the paper writes it. Otherwise the free tensions are the
    least-squares (minimum-norm) solution of the equilibrium sum t_i u_i = (0, 0, m g),
    sum t_i (r_i x u_i) = 0 (u_i the unit vector from the bench anchor to the fixed one)."""
    n = len(anchors)
    weight = ns.mass * ns.gravity
    units = [(o - a) / L for a, o, L in zip(anchors, fixed, lengths)]
    wrench = np.array([np.concatenate([u, np.cross(a, u)]) for a, u in zip(anchors, units)]).T
    target = np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0])
    free = [i for i in range(n) if given[i] is None]
    out = np.array([0.0 if g is None else float(g) for g in given])
    if not free:
        return out
    rises = [float(o[2] - a[2]) for a, o in zip(anchors, fixed)]
    if len(free) == n and all(r > 0 for r in rises):
        share = rises[0] / lengths[0]
        if paper or all(abs(r / L - share) <= 1e-12 * share for r, L in zip(rises, lengths)):
            equal = weight * lengths[0] / (n * rises[0])
            if paper or np.allclose(wrench @ np.full(n, equal), target,
                                    atol=BALANCE_TOLERANCE * weight, rtol=0.0):
                return np.full(n, equal)
    rest = target - wrench @ out
    solution, *_ = np.linalg.lstsq(wrench[:, free], rest, rcond=None)
    out[free] = solution
    residual = float(np.max(np.abs(wrench @ out - target)))
    if residual > BALANCE_TOLERANCE * weight * 1e3:
        raise ConfigError("specimen.links", f"the links cannot hold the box at rest at q = 0 "
                          f"(the best pretensions leave {residual:.3g} N or N m unbalanced); "
                          "give each link's pretension, or move the anchors")
    return out


def resolve(links: Sequence[Any], ns, cords) -> Specimen:
    """The :class:`Specimen` of the ``specimen.links`` tables (objects with the fields of
    bench.config.LinkConfig; empty for the paper's four cords), the NS section ``ns`` (box and
    support geometry, mass) and the ``cords`` section (every parameter a link leaves empty).

    Raises ConfigError naming ``specimen.links[i].<field>`` for a bad link: more than
    MAX_LINKS links, a duplicate name, an unknown law, a link shorter than MIN_LINK_LENGTH,
    two load cells on one point, pretensions that cannot hold the box at q = 0, and a layout
    that leaves a DOF unrestrained at q = 0 (the stiffness there not positive definite:
    J rank-deficient where neither gravity nor the NS's own springs hold the box).
    """
    paper = len(links) == 0
    if len(links) > MAX_LINKS:
        raise ConfigError("specimen.links", f"at most {MAX_LINKS} links, got {len(links)}")
    if paper:
        names = PAPER_LINK_NAMES
        anchors, fixed = _paper_links(ns)
        laws = (cords.law,) * len(names)
        per_link = [{} for _ in names]
    else:
        names, anchors, fixed, laws, per_link = [], [], [], [], []
        for i, link in enumerate(links):
            name = link.name
            if not name or not set(name) <= _NAME_CHARS or len(name) > 32:
                raise ConfigError(_link_key(i, "name"), f"must be 1-32 letters, digits, '_' or "
                                  f"'-', got {name!r:.40}")
            if name in names:
                raise ConfigError(_link_key(i, "name"), f"link {name!r} is named twice")
            names.append(name)
            anchors.append(_vector(_link_key(i, "anchor"), link.anchor))
            fixed.append(_vector(_link_key(i, "fixed"), link.fixed) if link.fixed is not None
                         else np.array([0.0, 0.0, ns.support_height]))
            law = link.law or cords.law
            if law not in LINK_LAWS:
                raise ConfigError(_link_key(i, "law"), f"link {name!r}: unknown law {law!r}; "
                                  f"known: {', '.join(LINK_LAWS)}")
            laws.append(law)
            per_link.append(_link_fields(i, name, law, link))
        names, laws = tuple(names), tuple(laws)
    lengths = _lengths(anchors, fixed)
    for i, length in enumerate(lengths):
        if not length >= MIN_LINK_LENGTH:
            raise ConfigError(_link_key(i, "fixed"), f"link {names[i]!r} is {length:.3g} m long "
                              f"at q = 0: its anchors coincide (at least {MIN_LINK_LENGTH} m)")
    for i in range(len(anchors)):
        for j in range(i):
            if np.linalg.norm(anchors[i] - anchors[j]) < MIN_ANCHOR_SPACING:
                raise ConfigError(_link_key(i, "anchor"), f"links {names[j]!r} and {names[i]!r} "
                                  f"have coincident bench anchors (load cells less than "
                                  f"{MIN_ANCHOR_SPACING} m apart)")

    def parameter(field: str, default: float | None) -> list[float | None]:
        return [p.get(field, default) for p in per_link]

    dampers = [law in DAMPER_LAWS for law in laws]

    def cord_parameter(field: str, default: float | None) -> list[float | None]:
        """A cord field per link: a damper's is 0 (its law's parameters are its own)."""
        return [0.0 if d else v for d, v in zip(dampers, parameter(field, default))]

    given = cord_parameter("pretension", cords.pretension)
    pretension = _gravity_pretensions(anchors, fixed, lengths, given, ns, paper)
    law_fields = tuple({f: p[f] for f in LAW_FIELDS[law] if f in p}
                       for law, p in zip(laws, per_link))
    tension_only = np.array([law in TENSION_ONLY_LAWS or bool(f.get("tension_only", False))
                             for law, f in zip(laws, law_fields)], dtype=bool)
    tension_only.setflags(write=False)
    for i, (clamped, t) in enumerate(zip(tension_only, pretension)):
        law = laws[i]
        if clamped and not t > 0:
            raise ConfigError(_link_key(i, "pretension"), f"link {names[i]!r} ({law}) would hang "
                              f"slack at q = 0 (pretension {t:.4g} N): tension-only links need a "
                              "positive pretension; move the anchors or give it")
    specimen = Specimen(
        names=tuple(names), laws=tuple(laws), anchors=_frozen(anchors), fixed=_frozen(fixed),
        fixed_ns=_frozen([o - np.array([0.0, 0.0, ns.support_height]) for o in fixed]),
        stiffness=_frozen(cord_parameter("stiffness", cords.stiffness)),
        damping=_frozen(cord_parameter("damping", cords.damping)),
        hysteresis=_frozen(parameter("hysteresis", cords.hysteresis)),
        yield_elongation=_frozen(parameter("yield_elongation", cords.yield_elongation)),
        rest_length=_frozen(lengths), pretension=_frozen(pretension), paper_layout=paper,
        law_fields=law_fields if not paper else tuple({} for _ in names),
        tension_only=tension_only)
    if not paper:
        _check_restrained(specimen, ns)
    return specimen


def _link_fields(i: int, name: str, law: str, link) -> dict[str, Any]:
    """The fields link i gives (not None), checked against its law: a damper takes no cord
    field but its own ``damping``, a link no field of another law (ConfigError naming
    ``specimen.links[i].<field>`` and the link). The values are checked for unit and range
    by bench.config.LinkConfig; the MR damper's voltage schedule must rise in time here."""
    takes = LAW_FIELDS[law] if law in DAMPER_LAWS else CORD_FIELDS + LAW_FIELDS[law]
    given = {f: getattr(link, f) for f in CORD_FIELDS + LAW_ONLY_FIELDS
             if getattr(link, f, None) is not None}
    for field_name in given:
        if field_name not in takes:
            owners = [k for k, fields in LAW_FIELDS.items() if field_name in fields]
            if field_name in CORD_FIELDS:
                owners = [*CORD_LAWS, *owners]
            raise ConfigError(_link_key(i, field_name), f"link {name!r} ({law}) takes no "
                              f"{field_name}: it is a field of {', '.join(dict.fromkeys(owners))}")
    last = 0.0
    for j, pair in enumerate(given.get("voltage_schedule", ())):
        if len(pair) != 2:
            raise ConfigError(_link_key(i, f"voltage_schedule[{j}]"), f"link {name!r}: a "
                              f"switch is a pair (time s, voltage V), got {len(pair)} entries")
        t, v = pair
        if not 0.0 <= v <= MR_VOLTAGE_MAX:
            raise ConfigError(_link_key(i, f"voltage_schedule[{j}]"), f"link {name!r}: the "
                              f"voltage must be in [0, {MR_VOLTAGE_MAX:g}] V (the range Spencer "
                              f"et al. 1997 identified), got {v:g} V")
        if not t > last:
            raise ConfigError(_link_key(i, f"voltage_schedule[{j}]"), f"link {name!r}: the "
                              f"switch times must be > 0 and increasing, got {t:g} s after "
                              f"{last:g} s")
        last = t
    gamma = given.get("gamma", MR_GAMMA_BETA)
    if law == "mr_damper" and abs(given.get("beta", MR_GAMMA_BETA)) > gamma:
        raise ConfigError(_link_key(i, "beta"), f"link {name!r}: |beta| must not exceed gamma "
                          f"= {gamma:g} (a bounded Bouc-Wen loop), got {given['beta']:g}")
    return given


def _check_restrained(specimen: Specimen, ns) -> None:
    """ConfigError unless the stiffness at q = 0 is positive definite (every DOF held)."""
    K = stiffness_at_rest(specimen, ns)
    scale = np.sqrt(np.abs(np.diag(K)))
    if np.any(scale == 0):
        weak = DOF_NAMES[int(np.argmin(scale))]
        raise ConfigError("specimen.links", f"the layout does not restrain {weak} at q = 0 "
                          "(no link, no gravity and no NS spring resists it)")
    scaled = K / np.outer(scale, scale)
    values, vectors = np.linalg.eigh(scaled)
    if values[0] < MIN_RELATIVE_STIFFNESS:
        weak = DOF_NAMES[int(np.argmax(np.abs(vectors[:, 0])))]
        raise ConfigError("specimen.links", f"the layout does not restrain {weak} at q = 0: the "
                          "stiffness there is singular or negative (J rank-deficient where "
                          "neither gravity nor the NS's own springs hold the box); add or move "
                          "links")
