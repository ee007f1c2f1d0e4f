"""Force laws of the bungee cords, selected by ``cords.law`` (the plant's cords and the twin's).

With elongation delta = L - l0 (paper eq. (9)), stiffness k, pretension f0 and damping c
(all per cord, from :class:`bench.config.CordsConfig` and ``Scenario.pretension``):

- ``linear``: T = k delta + f0, the predictive model of paper eqs (8)-(9); can push.
- ``tension_only``: T = max(0, k delta + f0 + c d(delta)/dt); never pushes when slack.
- ``hysteretic``: T = max(0, f0 + (1 - a) k delta + a k z + c d(delta)/dt), a =
  ``cords.hysteresis``, with a Bouc-Wen hysteretic elongation z (A = 1, n = 1,
  beta = gamma = 1 / (2 delta_y), delta_y = ``cords.yield_elongation``)::

      dz = d(delta) - beta |d(delta)| z - gamma d(delta) |z|,   |z| <= delta_y,

  stepped with the elongation increment of each control step. For small motions z follows
  delta and the stiffness is k (the predictive model's); beyond delta_y the branch saturates,
  the loop opens and each cycle dissipates energy (a force-elongation loop like the paper's
  Fig. 15). MuJoCo's own ``springyield`` is ideal elasto-plasticity (a permanent set, no
  loop), so the Bouc-Wen branch is ours.

In MuJoCo (models/hexapod.py, models/twin.py) a cord is a tendon driven by a ``general``
actuator of force ``ctrl + k l0 - k L - c dL/dt`` (c = 0 for ``linear``), clamped to <= 0 for
the tension-only laws: the elastic and viscous parts and the clamp act at every physics step,
and once per control step the law sets ``ctrl = -offset``, the part of the tension MuJoCo does
not carry: f0 for ``linear`` and ``tension_only``, f0 + a k (z - delta) for ``hysteretic``.
"""

from __future__ import annotations

import numba
import numpy as np

from bench.config import Scenario

LAWS = ("linear", "tension_only", "hysteretic")


class CordLaw:
    """The cord force law of a scenario for ``n`` cords, with its internal (Bouc-Wen) state.

    ``reset()`` returns to the rest state (z = 0 at delta = 0). ``step(delta, delta_dot)``
    advances the law by one sample of elongation (m) and elongation rate (m/s), arrays (n,),
    updates :attr:`tension` (n,) and :attr:`offset` (n,) in place (N) and returns
    :attr:`tension`. :attr:`stiffness` and :attr:`damping` are the parts MuJoCo's actuator
    carries natively; :attr:`clamped` says whether the law is tension-only. The Bouc-Wen
    parameters :attr:`share` (of the stiffness on the hysteretic branch), :attr:`beta`,
    :attr:`gamma` (1/m) and :attr:`z_max` (m) are public: the plant's compiled step runs the
    same law on them (bench/plants/mujoco_plant.py), on the fields of :meth:`kernel_fields`.
    """

    #: Names of :meth:`kernel_fields`, in order.
    KERNEL_FIELDS = ("cord_rest_length", "cord_elongation", "cord_hysteretic_elongation",
                     "cord_last_elongation", "cord_offset", "cord_tension", "cord_stiffness",
                     "cord_damping", "cord_pretension", "cord_hysteretic_share", "cord_beta",
                     "cord_gamma", "cord_yield_elongation", "cord_tension_only")

    def __init__(self, scenario: Scenario, n: int = 4) -> None:
        cords = scenario.cords
        self.law = cords.law
        self.stiffness = cords.stiffness
        self.damping = 0.0 if cords.law == "linear" else cords.damping
        self.pretension = scenario.pretension
        self.rest_length = scenario.cord_rest_length
        self.clamped = cords.law != "linear"
        self.share = cords.hysteresis if cords.law == "hysteretic" else 0.0
        self.z_max = cords.yield_elongation
        self.beta = 0.5 / cords.yield_elongation
        self.gamma = 0.5 / cords.yield_elongation
        self.z = np.zeros(n)
        self.tension = np.zeros(n)
        self.offset = np.zeros(n)
        #: The elongation of the previous sample (n,), m (the Bouc-Wen increment's origin).
        self.last_elongation = np.zeros(n)
        #: An elongation buffer (n,), m, for a compiled caller (:func:`cord_step_into`).
        self.elongation = np.zeros(n)
        self.reset()

    def reset(self) -> None:
        """Rest state: z = 0, previous elongation 0, tension f0."""
        self.z[:] = 0.0
        self.last_elongation[:] = 0.0
        self.tension[:] = self.pretension
        self.offset[:] = self.pretension

    def step(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """Advance one sample; return the tension (n,), N (an internal buffer)."""
        cord_step(delta, delta_dot, self.z, self.last_elongation, self.offset, self.tension,
                  self.stiffness, self.damping, self.pretension, self.share, self.beta,
                  self.gamma, self.z_max, self.clamped)
        return self.tension

    def kernel_fields(self) -> dict[str, object]:
        """The law's buffers and settings for :func:`cord_step_into`, by field name (the arrays
        themselves, updated in place by both paths)."""
        return {"cord_rest_length": float(self.rest_length), "cord_elongation": self.elongation,
                "cord_hysteretic_elongation": self.z,
                "cord_last_elongation": self.last_elongation, "cord_offset": self.offset,
                "cord_tension": self.tension, "cord_stiffness": float(self.stiffness),
                "cord_damping": float(self.damping), "cord_pretension": float(self.pretension),
                "cord_hysteretic_share": float(self.share), "cord_beta": float(self.beta),
                "cord_gamma": float(self.gamma), "cord_yield_elongation": float(self.z_max),
                "cord_tension_only": bool(self.clamped)}


@numba.njit(cache=True, nogil=True)
def cord_step(delta, delta_dot, z, last, offset, tension, k, c, f0, share, beta, gamma,
              z_max, clamped):
    """One sample of the cord law for every cord, in place (see the module docstring).

    ``z``, ``last`` (n,): Bouc-Wen state and previous elongation; ``offset``, ``tension`` (n,)
    outputs, N. ``share`` = 0 turns the hysteretic branch off.
    """
    for i in range(delta.shape[0]):
        d = delta[i]
        if share > 0.0:
            inc = d - last[i]
            last[i] = d
            zi = z[i]
            zi += inc - beta * abs(inc) * zi - gamma * inc * abs(zi)
            if zi > z_max:
                zi = z_max
            elif zi < -z_max:
                zi = -z_max
            z[i] = zi
            offset[i] = f0 + share * k * (zi - d)
        else:
            offset[i] = f0
        t = k * d + c * delta_dot[i] + offset[i]
        if clamped and t < 0.0:
            t = 0.0
        tension[i] = t


@numba.njit(cache=True, nogil=True)
def cord_step_into(b, elongation_rate):
    """One sample of the law on the fields ``cord_*`` of the structref ``b`` (from
    :meth:`CordLaw.kernel_fields`): elongation ``b.cord_elongation``, its rate
    ``elongation_rate`` (n,); the outputs are ``b.cord_offset``, ``b.cord_tension``."""
    cord_step(b.cord_elongation, elongation_rate, b.cord_hysteretic_elongation,
              b.cord_last_elongation, b.cord_offset, b.cord_tension, b.cord_stiffness,
              b.cord_damping, b.cord_pretension, b.cord_hysteretic_share, b.cord_beta,
              b.cord_gamma, b.cord_yield_elongation, b.cord_tension_only)
