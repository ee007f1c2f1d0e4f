"""Parameters of the regulation MPC of eq. (27) and its closed form, eq. (46).

A frozen, plain copy of what the coordinators need, so that the controllers package never
imports the bench's configuration; the bench builds it from ``controller.*``
(:func:`bench.coordinators.regulation_params`), where every field's unit, range and source
is stated and checked.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass


@dataclass(frozen=True)
class RegulationParams:
    """The regulation coordinator's settings (SI units; names as ``controller.*``).

    ``dt`` control period (s); ``n_links`` the specimen's links, one interface force each
    (the bench's ``scenario.links.n``: G is (n_links, 6), lam and u_NS (n_links,), and every
    workspace is sized for it); ``backend`` closed_form | osqp | daqp; ``horizon`` N;
    ``prediction_steps`` n (dt_pred = n dt); ``ts_model`` delay | lag, ``tau_model`` (s);
    Q = weight_state diag(1 (q), weight_velocity (qd), weight_force (lam)); W =
    weight_increment I (6 + n_links); box bounds ``bound_displacement`` (m),
    ``bound_rotation`` (rad), ``bound_force`` (N).
    """

    dt: float
    n_links: int
    backend: str = "closed_form"
    horizon: int = 1
    prediction_steps: int = 92
    ts_model: str = "delay"
    tau_model: float = 0.045
    weight_state: float = 1.0e6
    weight_velocity: float = 1.0
    weight_force: float = 1.0
    weight_increment: float = 0.0
    bound_displacement: float = 0.2
    bound_rotation: float = 0.35
    bound_force: float = 2.0e4

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_links", link_count(self.n_links))


def link_count(value) -> int:
    """``value`` as a number of links (an int >= 1); ValueError naming ``n_links`` otherwise."""
    try:
        n = operator.index(value)
    except TypeError:
        raise ValueError(f"n_links must be an integer, got {value!r}") from None
    if n < 1:
        raise ValueError(f"n_links must be at least 1, got {n}")
    return n
