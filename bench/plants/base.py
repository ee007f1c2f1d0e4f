"""The protocol every PS + TS stand-in speaks, and the sign conventions of the bench.

Conventions (used by every plant, the NS, the controllers and the metrics):

- ``q`` = [x, y, z, roll, pitch, yaw]: the pose of the table surface (PS) or of the box's top
  face (NS) relative to its neutral pose, x/y/z in metres along the space-fixed axes, the
  angles a space-fixed X-Y-Z Euler sequence in radians (paper eq. (1), App. A). The cord
  support point O sits ``ns.support_height`` above the neutral top face / table surface.
- ``lam_ps`` (n,) is what the load cells read, one per link of the specimen
  (``scenario.links``, in the order of ``links.cell_names``): the axial link force in
  newtons, positive in tension, link i running from its bench anchor to its fixed anchor (the
  paper's cord i from P_i up to O, P1..P4 as in paper eqs (A.3)-(A.4)).
- ``lam_ns`` (n,) is the NS interface force with the paper's sign: the NS feels the
  generalized force ``-J(q)^T lam_ns``, so ``M qdd + f + J^T lam_ns = 0`` (eq. (14)) and the
  coupled system has ``lam_ps + lam_ns = 0`` (eq. (18)), i.e. ``lam_ns = -tension``.

A plant is stepped at the control period DT with a zero-order-held command ``u_ps`` (N_DOF,),
the commanded table pose in the same coordinates as ``q`` (N_DOF = ``bench.rig.N_DOF``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Plant(Protocol):
    """A PS + TS stand-in driven at the control rate.

    After ``reset()`` and after every ``step()``, the attributes hold the measurement the
    coordinator sees at the current control instant (arrays updated in place, never
    reallocated): ``q`` (N_DOF,) pose, ``qd`` (N_DOF,) velocity, ``lam`` (n,) load-cell forces
    (n = ``scenario.links.n``), all after noise and conditioning; and the noise-free truth
    ``q_true`` (N_DOF,), ``lam_true`` (n,) for logging and metrics.
    """

    q: np.ndarray
    qd: np.ndarray
    lam: np.ndarray
    q_true: np.ndarray
    lam_true: np.ndarray

    def reset(self, seed: int = 0) -> None:
        """Return to the neutral pose at rest, t = 0, and reseed every noise stream."""

    def step(self, u_ps: np.ndarray) -> None:
        """Advance one control period DT holding the command ``u_ps`` (N_DOF,)."""
