"""Parameters of the regulation MPC of eq. (27) and its closed form, eq. (46).

A frozen, plain copy of what the coordinators need, so that the controllers package never
imports the bench's configuration; the bench builds it from ``controller.*``
(:func:`bench.coordinators.regulation_params`), where every field's unit, range and source
is stated and checked.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RegulationParams:
    """The regulation coordinator's settings (SI units; names as ``controller.*``).

    ``dt`` control period (s); ``backend`` closed_form | osqp | daqp; ``horizon`` N;
    ``prediction_steps`` n (dt_pred = n dt); ``ts_model`` delay | lag, ``tau_model`` (s);
    Q = weight_state diag(1 (q), weight_velocity (qd), weight_force (lam)); W =
    weight_increment I; box bounds ``bound_displacement`` (m), ``bound_rotation`` (rad),
    ``bound_force`` (N).
    """

    dt: float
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
