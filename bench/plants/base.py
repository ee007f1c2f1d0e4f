"""The protocol every PS + TS stand-in speaks, and the sign conventions of the bench.

Conventions (used by every plant, the NS, the controllers and the metrics):

- ``q`` = [x, y, z, roll, pitch, yaw]: the pose of the table surface (PS) or of the box's top
  face (NS) relative to its neutral pose, x/y/z in metres along the space-fixed axes, the
  angles a space-fixed X-Y-Z Euler sequence in radians (paper eq. (1), App. A). The cord
  support point O sits ``ns.support_height`` above the neutral top face / table surface.
- ``lam_ps`` (4,) is what the load cells read: the axial cord force in newtons, positive in
  tension, cord i running from P_i up to O (P1..P4 as in paper eqs (A.3)-(A.4)).
- ``lam_ns`` (4,) is the NS interface force with the paper's sign: the NS feels the
  generalized force ``-J(q)^T lam_ns``, so ``M qdd + f + J^T lam_ns = 0`` (eq. (14)) and the
  coupled system has ``lam_ps + lam_ns = 0`` (eq. (18)), i.e. ``lam_ns = -tension``.

A plant is stepped at the control period DT with a zero-order-held command ``u_ps`` (6,), the
commanded table pose in the same coordinates as ``q``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Plant(Protocol):
    """A PS + TS stand-in driven at the control rate.

    After ``reset()`` and after every ``step()``, the attributes hold the measurement the
    coordinator sees at the current control instant (arrays updated in place, never
    reallocated): ``q`` (6,) pose, ``qd`` (6,) velocity, ``lam`` (4,) load-cell forces, all
    after noise and conditioning; and the noise-free truth ``q_true`` (6,), ``lam_true`` (4,)
    for logging and metrics.
    """

    q: np.ndarray
    qd: np.ndarray
    lam: np.ndarray
    q_true: np.ndarray
    lam_true: np.ndarray

    def reset(self, seed: int = 0) -> None:
        """Return to the neutral pose at rest, t = 0, and reseed every noise stream."""

    def step(self, u_ps: np.ndarray) -> None:
        """Advance one control period DT holding the command ``u_ps`` (6,)."""
