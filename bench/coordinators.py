"""The coordinator registry: ``controller.kind`` -> a coordinator instance.

``controller.kind`` names a built-in (:data:`BUILDERS`, listed by ``rtht list``) or a plug-in,
``"package.module:Class"`` (imported) or ``"path/to/file.py:Class"`` (a file, relative to the
working directory). A plug-in is the user's own code and runs as such, in this process; its
constructor receives the resolved :class:`bench.config.Scenario`, and it speaks the
protocol of :mod:`controllers.base` (``reset()`` and the eight-argument ``step``; ``bind``,
``solver_failures`` and ``last_status`` optional).

Every coordinator the loop runs goes through :func:`as_coordinator`: a built-in (a
:class:`controllers.base.CoordinatorBase`) is used as it is; anything else is wrapped in
:class:`PluginCoordinator`, which gives it the optional members' defaults, hands it copies
of its inputs (safe to store), and checks what it returns (two arrays of 6 and n_links
numbers, n_links = ``scenario.links.n``); a plug-in that raises or returns anything else
ends the run with a clear "aborted: divergence controller error ..." status, its results
written. A non-finite command is caught by the
interlocks like any other ("non-finite command", naming the channel).

The loop is the only other module that knows what a coordinator is; this is the only one
that maps configuration onto one.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.config import DT, ControllerConfig, Scenario
from bench.errors import ConfigError
from bench.rig import PAPER_LINK_NAMES
from controllers.base import CoordinatorBase, NSTerms, RunInfo, StepClock
from controllers.params import RegulationParams

__all__ = ["BUILDERS", "CoordinatorError", "PluginCoordinator", "adaptive_params",
           "as_coordinator", "make_coordinator", "regulation_params", "run_info"]


class CoordinatorError(ValueError):
    """A coordinator raised, or returned something that is not a command; the run aborts."""


def _links(n_links: int | None) -> int:
    """``n_links``, or the paper's four cords when None (a caller without a scenario)."""
    return len(PAPER_LINK_NAMES) if n_links is None else int(n_links)


def regulation_params(cfg: ControllerConfig, dt: float = DT,
                      n_links: int | None = None) -> RegulationParams:
    """The regulation coordinator's parameters from ``controller.*`` for a specimen of
    ``n_links`` links (``scenario.links.n``; None: the paper's four cords)."""
    names = [f for f in RegulationParams.__dataclass_fields__ if f not in ("dt", "n_links")]
    return RegulationParams(dt=dt, n_links=_links(n_links),
                            **{name: getattr(cfg, name) for name in names})


def _regulation(scenario: Scenario):
    from controllers.mpc import make_regulation

    return make_regulation(regulation_params(scenario.controller, n_links=scenario.links.n))


def _naive(scenario: Scenario):
    from controllers.naive import NaiveCoordinator

    return NaiveCoordinator(scenario.links.n)


def _horiuchi(scenario: Scenario):
    from controllers.horiuchi import HoriuchiCoordinator, HoriuchiParams

    c = scenario.controller
    return HoriuchiCoordinator(HoriuchiParams(n_links=scenario.links.n, order=c.horiuchi_order,
                                              sample_spacing=c.horiuchi_sample_spacing),
                               c.delay_steps)


def _model_based(scenario: Scenario):
    from controllers.model_based import ModelBasedCoordinator, ModelBasedParams

    c = scenario.controller
    return ModelBasedCoordinator(ModelBasedParams(n_links=scenario.links.n,
                                                  height=scenario.ns.height,
                                                  known_load=c.model_based_known_load),
                                 DT, c.delay_steps)


def _tracking_mpc(scenario: Scenario):
    from controllers.tracking_mpc import TrackingMPC, TrackingParams

    c = scenario.controller
    return TrackingMPC(TrackingParams(
        dt=DT, n_links=scenario.links.n, backend=c.backend, horizon=c.tracking_mpc_horizon,
        prediction_steps=c.prediction_steps, ts_model=c.ts_model, tau_model=c.tau_model,
        weight_increment=c.tracking_mpc_weight_increment,
        bound_displacement=c.bound_displacement, bound_rotation=c.bound_rotation,
        height=scenario.ns.height), c.delay_steps)
def adaptive_params(cfg: ControllerConfig, dt: float = DT, n_links: int | None = None):
    """The adaptive regulation coordinator's parameters from ``controller.*`` for a specimen of
    ``n_links`` links (``scenario.links.n``; None: the paper's four cords): the TS model
    from ``ts_model_file`` if given, else ``delay_steps`` and ``ts_lag``."""
    from controllers.regulation_adaptive import AdaptiveParams

    delay, lag = tuple(float(d) for d in cfg.delay_steps), tuple(cfg.ts_lag)
    if cfg.ts_model_file:
        from bench.ps.ts_model import load_ts_model

        model = load_ts_model(cfg.ts_model_file, key="controller.ts_model_file")
        delay, lag = model.delay_steps, model.lag
    elif min(delay) < 2:
        raise ConfigError("controller.delay_steps", "regulation_adaptive needs every delay "
                                                    ">= 2 control steps (the force of eq. (A1)"
                                                    " uses commands already sent)")
    return AdaptiveParams(dt=dt, n_links=_links(n_links), delay_steps=delay, lag=lag,
                          adapt=cfg.adapt,
                          adapt_start=cfg.adapt_start, memory=cfg.adapt_memory,
                          delay_range=cfg.adapt_delay_range, delay_rate=cfg.adapt_delay_rate,
                          stiffness_rate=cfg.adapt_stiffness_rate, gain_rate=cfg.adapt_gain_rate,
                          bound_displacement=cfg.bound_displacement,
                          bound_rotation=cfg.bound_rotation, bound_force=cfg.bound_force,
                          horizon=cfg.adaptive_horizon, backend=cfg.backend,
                          weight_state=cfg.weight_state, weight_force=cfg.weight_force,
                          weight_increment=cfg.weight_increment)


def _regulation_adaptive(scenario: Scenario):
    from controllers.regulation_adaptive import RegulationAdaptive

    return RegulationAdaptive(adaptive_params(scenario.controller, n_links=scenario.links.n))


#: Built-in kinds: name -> (one line for ``rtht list``, builder(scenario)). Keep in step with
#: config.COORDINATOR_KINDS (a test checks).
BUILDERS: dict[str, tuple[str, Callable[[Scenario], Any]]] = {
    "regulation": ("the paper's regulation MPC, eq. (27) (controller.backend = osqp, daqp) or "
                   "its closed form, eq. (46) (closed_form)", _regulation),
    "naive": ("no delay compensation: u_PS = q_NS, u_NS = -lam_PS (the lower bound)", _naive),
    "horiuchi": ("polynomial extrapolation of q_NS over controller.delay_steps (Horiuchi et "
                 "al. 1999, paper ref. [19])", _horiuchi),
    "model_based": ("the NS model predicts q_NS over controller.delay_steps, known load "
                    "included (Carrion and Spencer 2007, paper ref. [21])", _model_based),
    "tracking_mpc": ("trajectory-tracking MPC of the table towards the predicted NS pose "
                     "(Tsokanas et al., paper ref. [27])", _tracking_mpc),
    "regulation_adaptive": ("multi-rate regulation with a per-DOF delay + lag TS model and "
                            "online delay and stiffness estimates (controllers/"
                            "regulation_adaptive.py)", _regulation_adaptive),
}


def run_info(scenario: Scenario, clock: StepClock | None = None) -> RunInfo:
    """What a run tells its coordinator before it starts (:class:`controllers.base.RunInfo`):
    the load (steps + 1, 3) at C (F_x, F_y from the load case, F_z = 0) and the specimen's
    layout from ``scenario.links`` (names, pretensions, the predictive model's stiffness
    ``controller.stiffness_scale`` times each link's)."""
    from bench.ns.loads import external_load, load_vector

    steps = scenario.steps
    lp = load_vector(scenario)
    load = np.zeros((steps + 1, 3))
    for k in range(steps + 1):
        load[k, 0], load[k, 1] = external_load(lp, k * DT)
    load.flags.writeable = False
    links = scenario.links
    return RunInfo(dt=DT, steps=steps, delay_steps=tuple(scenario.controller.delay_steps),
                   load=load, mass=scenario.ns.mass, link_names=links.names,
                   pretension=links.pretension,
                   link_stiffness=scenario.controller.stiffness_scale * links.stiffness,
                   clock=StepClock() if clock is None else clock)


def _load_class(spec: str) -> type:
    """The class named by a plug-in ``spec``; ConfigError (controller.kind) if it cannot be."""
    target, _, name = spec.rpartition(":")
    key = "controller.kind"
    if target.endswith(".py") or "/" in target or "\\" in target:
        path = Path(target).expanduser()
        if not path.is_file():
            raise ConfigError(key, f"plug-in file {target!r} does not exist")
        module_name = f"rtht_plugin_{abs(hash(str(path.resolve())))}"
        module = sys.modules.get(module_name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(module_name, path)
            if loader_spec is None or loader_spec.loader is None:
                raise ConfigError(key, f"plug-in file {target!r} is not a Python module")
            module = importlib.util.module_from_spec(loader_spec)
            try:
                loader_spec.loader.exec_module(module)
            except Exception as exc:  # the user's code: report, never a traceback
                raise ConfigError(key, f"importing {target!r} raised {type(exc).__name__}: "
                                       f"{exc}") from exc
            sys.modules[module_name] = module
    else:
        try:
            module = importlib.import_module(target)
        except Exception as exc:
            raise ConfigError(key, f"cannot import plug-in module {target!r}: "
                                   f"{type(exc).__name__}: {exc}") from exc
    cls = getattr(module, name, None)
    if cls is None:
        raise ConfigError(key, f"{target!r} has no attribute {name!r}")
    if not inspect.isclass(cls):
        raise ConfigError(key, f"{spec!r} is not a class")
    for method in ("reset", "step"):
        if not callable(getattr(cls, method, None)):
            raise ConfigError(key, f"plug-in {name} has no {method}() method (the protocol: "
                                   "reset() and step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, "
                                   "ns_terms, G))")
    return cls


def make_coordinator(scenario: Scenario):
    """The coordinator named by ``controller.kind``, ready for :func:`as_coordinator`."""
    kind = scenario.controller.kind
    if kind in BUILDERS:
        return BUILDERS[kind][1](scenario)
    cls = _load_class(kind)
    try:
        return cls(scenario)
    except Exception as exc:
        raise ConfigError("controller.kind", f"{cls.__name__}(scenario) raised "
                                             f"{type(exc).__name__}: {exc}") from exc


def as_coordinator(obj: Any) -> CoordinatorBase:
    """``obj`` with the whole protocol: a built-in as it is, anything else wrapped."""
    if isinstance(obj, CoordinatorBase):
        return obj
    return PluginCoordinator(obj)


def _command(name: str, value: Any, size: int, who: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CoordinatorError(f"{who}.step returned {name} that is not numeric "
                               f"({type(value).__name__})") from exc
    if arr.shape != (size,):
        raise CoordinatorError(f"{who}.step returned {name} of shape {arr.shape}, "
                               f"expected ({size},)")
    return arr


class PluginCoordinator(CoordinatorBase):
    """A coordinator of one's own, with the protocol's defaults and its outputs checked.

    Each ``step`` hands the wrapped object fresh copies of the measurement, the NS state,
    the NS model and G (so it may keep them), and checks its return: ``(u_ps, u_ns)`` with 6
    and n_links numbers (arrays, lists or tuples). Anything else, or an exception, raises
    :class:`CoordinatorError`, which the loop turns into an abort with its results written.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = type(inner).__name__
        self.u_ps = np.zeros(6)
        self.u_ns = np.zeros(0)               # one per link, sized by bind (RunInfo.n_links)

    @property
    def solver_failures(self) -> int:
        value = getattr(self.inner, "solver_failures", 0)
        return value if isinstance(value, int) else 0

    @property
    def last_status(self) -> str:
        return str(getattr(self.inner, "last_status", "solved"))

    def bind(self, info: RunInfo) -> None:
        self.info = info
        self.u_ns = np.zeros(info.n_links)
        bind = getattr(self.inner, "bind", None)
        if callable(bind):
            self._call(bind, "bind", info)

    def reset(self) -> None:
        self._call(self.inner.reset, "reset")

    def diagnostics(self, steps: int) -> tuple[dict[str, np.ndarray], dict]:
        method = getattr(self.inner, "diagnostics", None)
        if not callable(method):
            return {}, {}
        try:
            series, summary = method(steps)
            return ({str(k): np.asarray(v) for k, v in dict(series).items()}, dict(summary))
        except Exception as exc:  # diagnostics never cost the run its results
            return {}, {"error": f"{self.name}.diagnostics raised {type(exc).__name__}: {exc}"}

    def _call(self, method, what: str, *args):
        try:
            return method(*args)
        except Exception as exc:  # the user's code: any exception aborts the run cleanly
            text = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
            raise CoordinatorError(f"{self.name}.{what} raised {text}") from exc

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        terms = NSTerms(*(np.array(a) for a in ns_terms))
        out = self._call(self.inner.step, "step", np.array(q_ps), np.array(qd_ps),
                         np.array(lam_ps), np.array(q_ns), np.array(qd_ns), np.array(lam_ns),
                         terms, np.array(G))
        if not isinstance(out, (tuple, list)) or len(out) != 2:
            raise CoordinatorError(f"{self.name}.step must return (u_ps, u_ns), got "
                                   f"{type(out).__name__}")
        self.u_ps[:] = _command("u_ps", out[0], 6, self.name)
        self.u_ns[:] = _command("u_ns", out[1], self.u_ns.shape[0], self.name)
        return self.u_ps, self.u_ns
