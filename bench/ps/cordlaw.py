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

- ``kelvin_voigt``: T = k delta + f0 + c d(delta)/dt (clamped at 0 if its ``tension_only``):
  bench/ps/linklaws.py's Kelvin-Voigt law, stepped here as the cord laws are (the same split:
  k and c native, f0 the offset; tests/test_dampers.py holds the two to one another).

The damper laws (``viscous``, ``mr_damper``: bench/ps/linklaws.py, with its defaults for the
fields a link leaves empty) carry no static force: their cord terms are 0 and, after
:func:`cord_step`, :func:`damper_step` steps them with linklaws' kernels on their own links.
Each control step gives a damper its native stiffness k_n and damping c_n (:attr:`CordLaw.native_k`,
:attr:`CordLaw.native_c`), which the plant and the twin write into its actuator's biasprm
(k_n l0, -k_n, -c_n), so MuJoCo applies them at every physics step, and the remainder
offset = T - k_n delta - c_n d(delta)/dt, held over the control step as ``ctrl = -offset``
(exact at every physics step for the linear dashpot, alpha = 1; linklaws' docstring gives
the error of the others). A damper's tension T is its axial force, positive when it pulls
its anchors together, negative in compression: what its load cell reads. An MR link is
installed where its accumulator spring k1 is unstrained: the model's displacement is
x = x0 + delta, so that k1 (x - x0) = k1 delta and the link carries no force at rest at q = 0
(assumed; Spencer et al.'s x0 would otherwise push the table with k1 x0, 72 N with Table 1).
The first step after :meth:`CordLaw.reset` sets the dampers' state at that sample
(linklaws.law_reset); each later one advances it by DT with the MR command of the schedule at
the previous sample's time.

Adding a cord law is local to this module: an entry of :data:`LAW_TERMS` (what the kernel's
per-link parameters are for it) and, for a law with a state of its own, a branch of
:func:`cord_step` (and its buffers in :meth:`CordLaw.kernel_fields`); a damper law is one of
bench/ps/linklaws.py.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from bench.config import DT, Scenario
from bench.ps import linklaws
from bench.rig import LINK_LAWS, Specimen

#: Per law, the kernel's terms of link i of a specimen: (damping MuJoCo carries, N/(m/s);
#: share of the stiffness on the Bouc-Wen branch, -; tension-only clamp). A damper's are 0:
#: linklaws steps it (:func:`damper_step`).
LAW_TERMS: dict[str, Callable[[Specimen, int], tuple[float, float, bool]]] = {
    "linear": lambda links, i: (0.0, 0.0, False),
    "tension_only": lambda links, i: (float(links.damping[i]), 0.0, True),
    "hysteretic": lambda links, i: (float(links.damping[i]), float(links.hysteresis[i]), True),
    "kelvin_voigt": lambda links, i: (float(links.damping[i]), 0.0,
                                      bool(links.law_fields[i].get("tension_only", False))),
    "viscous": lambda links, i: (0.0, 0.0, False),
    "mr_damper": lambda links, i: (0.0, 0.0, False),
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
                     "cord_gamma", "cord_yield_elongation", "cord_tension_only",
                     "damper_links", "damper_kinds", "damper_params", "damper_state",
                     "damper_times", "damper_volts", "damper_counts", "damper_command",
                     "damper_shift", "damper_delta", "damper_rate", "damper_native_k",
                     "damper_native_c", "damper_offset", "damper_tension", "damper_steps",
                     "cord_native_k", "cord_native_c")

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
        # The damper links (bench/ps/linklaws.py), m of them, indices ``damper_links`` (m,).
        self.damper_links = np.array(links.dampers, dtype=np.int64)
        self.dampers = linklaws.LinkLaws(
            [linklaws.build_law(links.laws[i], links.law_fields[i], f"specimen.links[{i}]")
             for i in links.dampers])
        m = len(links.dampers)
        #: The model's displacement at delta = 0 of each damper (m,), m: x0 for an MR link
        #: (installed where k1 is unstrained), 0 otherwise.
        self.damper_shift = np.array([law.x0 if isinstance(law, linklaws.MRDamper) else 0.0
                                      for law in self.dampers.laws])
        self.damper_delta = np.zeros(m)
        self.damper_rate = np.zeros(m)
        self.damper_steps = np.zeros(1, dtype=np.int64)
        #: Native stiffness (N/m) and damping (N s/m) of every link's actuator (n,): the
        #: cords' constant, a damper's of its last sample (the plant writes them to biasprm).
        self.native_k = self.stiffness.copy()
        self.native_c = self.damping.copy()
        self.reset()

    @property
    def n(self) -> int:
        """The number of links."""
        return self.z.shape[0]

    @property
    def has_dampers(self) -> bool:
        """Whether any link follows a damper law."""
        return self.damper_links.shape[0] > 0

    def reset(self) -> None:
        """Rest state: z = 0, previous elongation 0, tension f0 (0 for a damper, whose native
        k_n, c_n are its law's at rest at delta = 0); the next step starts the dampers' state
        at its sample."""
        self.z[:] = 0.0
        self.last_elongation[:] = 0.0
        self.tension[:] = self.pretension
        self.offset[:] = self.pretension
        self.damper_steps[0] = 0
        if self.has_dampers:
            d = self.dampers
            zero = np.zeros(self.damper_links.shape[0])
            d.reset(zero + self.damper_shift, zero)
            linklaws.resplit(d.native_k, d.native_c, zero, zero, d.tension, d.offset)
            self.native_k[self.damper_links] = d.native_k
            self.native_c[self.damper_links] = d.native_c
            self.offset[self.damper_links] = d.offset
            self.tension[self.damper_links] = d.tension

    def step(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """Advance one sample of ``delta``, ``delta_dot`` (n,); return the tension (n,), N (an
        internal buffer)."""
        cord_step(delta, delta_dot, self.z, self.last_elongation, self.offset, self.tension,
                  self.stiffness, self.damping, self.pretension, self.share, self.beta,
                  self.gamma, self.z_max, self.tension_only)
        if self.has_dampers:
            d = self.dampers
            damper_step(delta, delta_dot, self.offset, self.tension, self.damper_links,
                        d.kinds, d.params, d.state, d.times, d.volts, d.counts, d.command,
                        self.damper_shift, self.damper_delta, self.damper_rate, d.native_k,
                        d.native_c, d.offset, d.tension, self.damper_steps, self.native_k,
                        self.native_c)
        return self.tension

    def kernel_fields(self) -> dict[str, object]:
        """The law's buffers and settings for :func:`cord_step_into`, by field name (the arrays
        themselves, updated in place by both paths)."""
        d = self.dampers
        return {"cord_rest_length": self.rest_length, "cord_elongation": self.elongation,
                "cord_hysteretic_elongation": self.z,
                "cord_last_elongation": self.last_elongation, "cord_offset": self.offset,
                "cord_tension": self.tension, "cord_stiffness": self.stiffness,
                "cord_damping": self.damping, "cord_pretension": self.pretension,
                "cord_hysteretic_share": self.share, "cord_beta": self.beta,
                "cord_gamma": self.gamma, "cord_yield_elongation": self.z_max,
                "cord_tension_only": self.tension_only, "damper_links": self.damper_links,
                "damper_kinds": d.kinds, "damper_params": d.params, "damper_state": d.state,
                "damper_times": d.times, "damper_volts": d.volts, "damper_counts": d.counts,
                "damper_command": d.command, "damper_shift": self.damper_shift,
                "damper_delta": self.damper_delta, "damper_rate": self.damper_rate,
                "damper_native_k": d.native_k, "damper_native_c": d.native_c,
                "damper_offset": d.offset, "damper_tension": d.tension,
                "damper_steps": self.damper_steps, "cord_native_k": self.native_k,
                "cord_native_c": self.native_c}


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
    if b.damper_links.shape[0] > 0:
        damper_step(b.cord_elongation, elongation_rate, b.cord_offset, b.cord_tension,
                    b.damper_links, b.damper_kinds, b.damper_params, b.damper_state,
                    b.damper_times, b.damper_volts, b.damper_counts, b.damper_command,
                    b.damper_shift, b.damper_delta, b.damper_rate, b.damper_native_k,
                    b.damper_native_c, b.damper_offset, b.damper_tension, b.damper_steps,
                    b.cord_native_k, b.cord_native_c)


@numba.njit(cache=True, nogil=True)
def damper_step(delta, delta_dot, offset, tension, links, kinds, params, state, times, volts,
                counts, command, shift, d_delta, d_rate, d_k, d_c, d_offset, d_tension, steps,
                native_k, native_c):
    """One sample of the damper links' laws (bench/ps/linklaws.py), in place.

    ``delta``, ``delta_dot`` (n,) every link's sample; ``links`` (m,) the dampers' indices;
    ``kinds`` .. ``command`` linklaws' arrays of the m dampers; ``shift`` (m,) the model's
    displacement at delta = 0; ``d_*`` (m,) buffers; ``steps`` (1,) the samples since the
    reset. Writes the dampers' entries of ``offset``, ``tension``, ``native_k``, ``native_c``
    (n,), the offset split against the link's own delta (linklaws.resplit)."""
    m = links.shape[0]
    for j in range(m):
        i = links[j]
        d_delta[j] = delta[i] + shift[j]
        d_rate[j] = delta_dot[i]
    k = steps[0]
    if k == 0:
        linklaws.schedule_command(times, volts, counts, 0.0, command)
        linklaws.law_reset(kinds, params, state, d_delta, d_rate, command, d_k, d_c,
                           d_offset, d_tension)
    else:
        linklaws.schedule_command(times, volts, counts, (k - 1) * DT, command)
        linklaws.law_step(kinds, params, state, d_delta, d_rate, command, DT, d_k, d_c,
                          d_offset, d_tension)
    steps[0] = k + 1
    for j in range(m):
        i = links[j]
        native_k[i] = d_k[j]
        native_c[i] = d_c[j]
        tension[i] = d_tension[j]
        offset[i] = d_tension[j] - d_k[j] * delta[i] - d_c[j] * delta_dot[i]
