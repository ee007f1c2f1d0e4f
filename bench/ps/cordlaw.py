"""Force laws of the specimen's links (``scenario.links.laws``; the plant's links and the twin's).

With elongation delta = L - l0 (paper eq. (9)), stiffness k, pretension f0 and damping c,
each link with its own (``scenario.links``: ``stiffness``, ``pretension``, ``damping``,
``hysteresis``, ``yield_elongation``, ``rest_length`` l0, from its ``[[specimen.links]]``
table or ``cords.*``):

- ``linear``: T = k delta + f0, the predictive model of paper eqs (8)-(9); can push.
- ``tension_only``: T = max(0, k delta + f0 + c d(delta)/dt); never pushes when slack.
- ``hysteretic``: T = max(0, f0 + (1 - a) k delta + a k z + c d(delta)/dt), a = the link's
  ``hysteresis``, with a Bouc-Wen hysteretic elongation z (A = 1, n = 1,
  beta = gamma = 1 / (2 delta_y), delta_y = its ``yield_elongation``)::

      dz = d(delta) - beta |d(delta)| z - gamma d(delta) |z|,   |z| <= delta_y,

  stepped with the elongation increment of each control step. For small motions z follows
  delta and the stiffness is k (the predictive model's); beyond delta_y the branch saturates,
  the loop opens and each cycle dissipates energy (a force-elongation loop like the paper's
  Fig. 15). MuJoCo's own ``springyield`` is ideal elasto-plasticity (a permanent set, no
  loop), so the Bouc-Wen branch is ours.

In MuJoCo (models/hexapod.py, models/twin.py) a link is a tendon driven by a ``general``
actuator of force ``ctrl + k l0 - k L - c dL/dt`` (c = 0 for ``linear``), clamped to <= 0 for
the tension-only laws: the elastic and viscous parts and the clamp act at every physics step,
and once per control step the law sets ``ctrl = -offset``, the part of the tension MuJoCo does
not carry: f0 for ``linear`` and ``tension_only``, f0 + a k (z - delta) for ``hysteretic``.

Adding a law is local to this module: an entry of :data:`LAW_TERMS` (what the kernel's
per-link parameters are for it) and, for a law with a state of its own, a branch of
:func:`cord_step` (and its buffers in :meth:`CordLaw.kernel_fields`).
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from bench.config import Scenario
from bench.rig import LINK_LAWS, Specimen

#: Per law, the kernel's terms of link i of a specimen: (damping MuJoCo carries, N/(m/s);
#: share of the stiffness on the Bouc-Wen branch, -; tension-only clamp).
LAW_TERMS: dict[str, Callable[[Specimen, int], tuple[float, float, bool]]] = {
    "linear": lambda links, i: (0.0, 0.0, False),
    "tension_only": lambda links, i: (float(links.damping[i]), 0.0, True),
    "hysteretic": lambda links, i: (float(links.damping[i]), float(links.hysteresis[i]), True),
}
LAWS = tuple(LAW_TERMS)
assert set(LAWS) == set(LINK_LAWS), "every law of bench.rig needs its terms here"


class CordLaw:
    """The force laws of a scenario's n links (``scenario.links``), with their internal
    (Bouc-Wen) state; every parameter and state is an array (n,), one entry per link.

    ``reset()`` returns to the rest state (z = 0 at delta = 0). ``step(delta, delta_dot)``
    advances the laws by one sample of elongation (m) and elongation rate (m/s), arrays (n,),
    updates :attr:`tension` (n,) and :attr:`offset` (n,) in place (N) and returns
    :attr:`tension`. :attr:`stiffness` (N/m) and :attr:`damping` (N/(m/s)) are the parts
    MuJoCo's actuators carry natively; :attr:`tension_only` (bool) says which laws clamp.
    :attr:`pretension` (N), :attr:`rest_length` (m) and the Bouc-Wen parameters :attr:`share`
    (of the stiffness on the hysteretic branch, 0 without one), :attr:`beta`, :attr:`gamma`
    (1/m) and :attr:`z_max` (m) are public: the plant's compiled step runs the same laws on
    them (bench/plants/mujoco_plant.py), on the fields of :meth:`kernel_fields`.
    """

    #: Names of :meth:`kernel_fields`, in order.
    KERNEL_FIELDS = ("cord_rest_length", "cord_elongation", "cord_hysteretic_elongation",
                     "cord_last_elongation", "cord_offset", "cord_tension", "cord_stiffness",
                     "cord_damping", "cord_pretension", "cord_hysteretic_share", "cord_beta",
                     "cord_gamma", "cord_yield_elongation", "cord_tension_only")

    def __init__(self, scenario: Scenario) -> None:
        links = scenario.links
        n = links.n
        terms = [LAW_TERMS[law](links, i) for i, law in enumerate(links.laws)]
        #: The law of each link (names of :data:`LAWS`).
        self.laws = links.laws
        self.stiffness = np.array(links.stiffness, dtype=float)
        self.damping = np.array([t[0] for t in terms], dtype=float)
        self.share = np.array([t[1] for t in terms], dtype=float)
        self.tension_only = np.array([t[2] for t in terms], dtype=bool)
        self.pretension = np.array(links.pretension, dtype=float)
        self.rest_length = np.array(links.rest_length, dtype=float)
        self.z_max = np.array(links.yield_elongation, dtype=float)
        self.beta = 0.5 / self.z_max
        self.gamma = 0.5 / self.z_max
        self.z = np.zeros(n)
        self.tension = np.zeros(n)
        self.offset = np.zeros(n)
        #: The elongation of the previous sample (n,), m (the Bouc-Wen increment's origin).
        self.last_elongation = np.zeros(n)
        #: An elongation buffer (n,), m, for a compiled caller (:func:`cord_step_into`).
        self.elongation = np.zeros(n)
        self.reset()

    @property
    def n(self) -> int:
        """The number of links."""
        return self.z.shape[0]

    def reset(self) -> None:
        """Rest state: z = 0, previous elongation 0, tension f0."""
        self.z[:] = 0.0
        self.last_elongation[:] = 0.0
        self.tension[:] = self.pretension
        self.offset[:] = self.pretension

    def step(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """Advance one sample of ``delta``, ``delta_dot`` (n,); return the tension (n,), N (an
        internal buffer)."""
        cord_step(delta, delta_dot, self.z, self.last_elongation, self.offset, self.tension,
                  self.stiffness, self.damping, self.pretension, self.share, self.beta,
                  self.gamma, self.z_max, self.tension_only)
        return self.tension

    def kernel_fields(self) -> dict[str, object]:
        """The law's buffers and settings for :func:`cord_step_into`, by field name (the arrays
        themselves, updated in place by both paths)."""
        return {"cord_rest_length": self.rest_length, "cord_elongation": self.elongation,
                "cord_hysteretic_elongation": self.z,
                "cord_last_elongation": self.last_elongation, "cord_offset": self.offset,
                "cord_tension": self.tension, "cord_stiffness": self.stiffness,
                "cord_damping": self.damping, "cord_pretension": self.pretension,
                "cord_hysteretic_share": self.share, "cord_beta": self.beta,
                "cord_gamma": self.gamma, "cord_yield_elongation": self.z_max,
                "cord_tension_only": self.tension_only}


@numba.njit(cache=True, nogil=True)
def cord_step(delta, delta_dot, z, last, offset, tension, k, c, f0, share, beta, gamma,
              z_max, clamped):
    """One sample of every link's law, in place (see the module docstring).

    ``delta``, ``delta_dot`` (n,) m, m/s; ``z``, ``last`` (n,): Bouc-Wen state and previous
    elongation; ``offset``, ``tension`` (n,) outputs, N; per link (n,): ``k``, ``c``, ``f0``,
    ``share`` (0 turns the hysteretic branch off), ``beta``, ``gamma``, ``z_max`` and
    ``clamped`` (tension-only).
    """
    for i in range(delta.shape[0]):
        d = delta[i]
        ki = k[i]
        si = share[i]
        if si > 0.0:
            inc = d - last[i]
            last[i] = d
            zi = z[i]
            zi += inc - beta[i] * abs(inc) * zi - gamma[i] * inc * abs(zi)
            zm = z_max[i]
            if zi > zm:
                zi = zm
            elif zi < -zm:
                zi = -zm
            z[i] = zi
            offset[i] = f0[i] + si * ki * (zi - d)
        else:
            offset[i] = f0[i]
        t = ki * d + c[i] * delta_dot[i] + offset[i]
        if clamped[i] and t < 0.0:
            t = 0.0
        tension[i] = t


@numba.njit(cache=True, nogil=True)
def cord_step_into(b, elongation_rate):
    """One sample of the laws on the fields ``cord_*`` of the structref ``b`` (from
    :meth:`CordLaw.kernel_fields`): elongation ``b.cord_elongation``, its rate
    ``elongation_rate`` (n,); the outputs are ``b.cord_offset``, ``b.cord_tension``."""
    cord_step(b.cord_elongation, elongation_rate, b.cord_hysteretic_elongation,
              b.cord_last_elongation, b.cord_offset, b.cord_tension, b.cord_stiffness,
              b.cord_damping, b.cord_pretension, b.cord_hysteretic_share, b.cord_beta,
              b.cord_gamma, b.cord_yield_elongation, b.cord_tension_only)
