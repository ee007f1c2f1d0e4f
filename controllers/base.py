"""The protocol every coordinator speaks, and what it is given.

Coordinators see measurements and predictive-model arrays only; they never import the
bench, the plant or MuJoCo (a test walks the imports). Sign conventions are those of
:mod:`bench.plants.base`: ``lam_ps`` is the load-cell tension (> 0), ``lam_ns`` has the
paper's sign (``M qdd + f + J^T lam_ns = 0``), and the coupled system has
``lam_ps + lam_ns = 0``, eq. (18).

The required protocol is two methods, ``reset()`` and the eight-argument ``step``:

    step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G) -> (u_ps (6,), u_ns (n_links,))

with n_links the number of links of the specimen (one load cell and one interface force
each; the paper's four cords by default, 1 to 16 in a scenario): ``q_ps``, ``qd_ps`` (6,)
the measured table pose and rate (m, rad; m/s, rad/s), ``lam_ps`` (n_links,) the load-cell
tensions (N), ``q_ns``, ``qd_ns`` (6,) and ``lam_ns`` (n_links,) the NS state and its
current interface force, ``ns_terms`` the NS model at that state (:class:`NSTerms`), ``G``
(n_links, 6) the predictive link gain of eq. (30) at the measured pose. It returns the
table command u_ps (6,) applied over the next control period and the NS interface force
u_ns (n_links,) reached at the end of it (eq. (32)). A coordinator takes n_links from these
shapes (``G.shape[0]``) or from :attr:`RunInfo.n_links`; the built-ins are constructed for
it (their parameters' ``n_links``).

Optional, with the defaults of :class:`CoordinatorBase`: ``bind(info)`` is called once per
run before ``reset()`` with a :class:`RunInfo` (the control period, the run length, the
configured per-DOF delays, the known external load, the NS mass, the specimen's layout: its
link names and per-link pretension and model stiffness, and a live :class:`StepClock`);
``solver_failures`` (int) and ``last_status`` (str) feed the solver-failure interlock;
``kernel_state`` lets the loop fuse a compiled step into its own; ``diagnostics(steps)``
returns what it recorded (e.g. online estimates) for the run's files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

__all__ = ["Coordinator", "CoordinatorBase", "NSTerms", "RunInfo", "StepClock", "STEP_ARGS"]

#: The names of the eight arguments of ``step``, in order.
STEP_ARGS = ("q_ps", "qd_ps", "lam_ps", "q_ns", "qd_ns", "lam_ns", "ns_terms", "G")


class NSTerms(NamedTuple):
    """The NS model at the current NS state, as the loop evaluates it (generated NS code).

    M (6, 6) mass matrix; f (6,) force vector of eq. (14); J (n_links, 6) interface Jacobian;
    K_ns (6, 6) = d(M(q) a + f + J(q)^T lam)/dq at the current acceleration a;
    C_ns (6, 6) = df/dqdot. SI units.
    """

    M: np.ndarray
    f: np.ndarray
    J: np.ndarray
    K_ns: np.ndarray
    C_ns: np.ndarray


class Coordinator(Protocol):
    """A coordinator of the RTHT loop, stepped once per control period (Sec. 3.4)."""

    def reset(self) -> None:
        """Forget every internal state (warm starts, last inputs, failure counts)."""
        ...

    def step(self, q_ps: np.ndarray, qd_ps: np.ndarray, lam_ps: np.ndarray, q_ns: np.ndarray,
             qd_ns: np.ndarray, lam_ns: np.ndarray, ns_terms: NSTerms,
             G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The commands (u_ps (6,), u_ns (n_links,)) of this control step."""
        ...


@dataclass
class StepClock:
    """The loop's current step, updated in place before every ``step`` call.

    ``k`` the step index, ``t = k dt`` (s), ``qdd_ns`` (6,) the NS acceleration at its
    current state (m/s^2, rad/s^2). The one live object a coordinator is given: read it
    during ``step``; copy what you keep.
    """

    k: int = 0
    t: float = 0.0
    qdd_ns: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True)
class RunInfo:
    """What a run tells its coordinator once, before it starts (SI units; arrays read-only).

    ``dt`` control period (s); ``steps`` control steps of the run; ``delay_steps`` (6,) the
    configured per-DOF lag from command to measured pose, control steps (the plant's
    calibration target, e.g. paper Table 4; it is what ``rtht identify`` would measure);
    ``load`` (steps + 1, 3) the known external force on the NS at its centre of mass C in the
    fixed frame at t_k, row k at t = k dt, columns (F_x, F_y, F_z) in N (paper eq. (5); the
    bench's load cases are horizontal, F_z = 0); ``mass`` the NS mass (kg); the specimen:
    ``link_names`` one name per link (its load cell's, in the order of every per-link array:
    ``lam_*``, ``u_ns``, the rows of G and J), ``pretension`` (n_links,) the tension of each
    link at q = 0 (N), ``link_stiffness`` (n_links,) the stiffness of each link in the
    coordinator's predictive model (N/m; the plant's times ``controller.stiffness_scale``);
    ``clock`` the live :class:`StepClock`.
    """

    dt: float
    steps: int
    delay_steps: tuple[int, ...]
    load: np.ndarray
    mass: float
    link_names: tuple[str, ...]
    pretension: np.ndarray
    link_stiffness: np.ndarray
    clock: StepClock = field(default_factory=StepClock)

    def __post_init__(self) -> None:
        n = len(self.link_names)
        for name in ("pretension", "link_stiffness"):
            value = np.array(getattr(self, name), dtype=float).reshape(-1)
            if value.shape != (n,):
                raise ValueError(f"RunInfo.{name} needs one value per link ({n}), got "
                                 f"{value.shape[0]}")
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        object.__setattr__(self, "link_names", tuple(self.link_names))

    @property
    def n_links(self) -> int:
        """The number of links (and load cells, interface forces, rows of G)."""
        return len(self.link_names)

    @property
    def cord_stiffness(self) -> float:
        """The model stiffness (N/m) shared by every link, for a coordinator written for a
        specimen of equal cords (the paper's); ValueError if the links differ (read
        ``link_stiffness``)."""
        first = float(self.link_stiffness[0])
        if np.any(self.link_stiffness != first):
            raise ValueError("the links have different stiffnesses: read "
                             "RunInfo.link_stiffness (one per link)")
        return first


class CoordinatorBase:
    """Defaults of the optional members; built-in coordinators derive from it.

    ``solver_failures`` counts failed solves (the interlock aborts after a streak),
    ``last_status`` names the last outcome ("solved" when all went well), ``kernel_state``
    is None unless the coordinator offers a compiled step for the loop to fuse.
    """

    solver_failures: int = 0
    last_status: str = "solved"
    kernel_state = None

    def bind(self, info: RunInfo) -> None:
        """Called once per run, before :meth:`reset`; the default keeps ``info``."""
        self.info = info

    def diagnostics(self, steps: int) -> tuple[dict[str, np.ndarray], dict]:
        """What the coordinator recorded over the first ``steps`` steps of a run.

        Returns (series, summary): arrays with ``steps`` rows along axis 0, written to
        timeseries.npz as ``coordinator_<name>``, and plain data (numbers, strings, lists)
        written to metrics.json under ``"coordinator"``. The default records nothing.
        """
        return {}, {}

    def reset(self) -> None:
        raise NotImplementedError

    def reset_outputs(self) -> None:
        """Zero the command buffers ``u_ps`` (6,) and ``u_ns`` (n_links,) and the failure count:
        the part of ``reset()`` every built-in shares."""
        self.u_ps[:] = 0.0
        self.u_ns[:] = 0.0
        self.solver_failures = 0
        self.last_status = "solved"

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        raise NotImplementedError
