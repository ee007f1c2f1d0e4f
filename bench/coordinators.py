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
of its inputs (safe to store), and checks what it returns (two arrays of 6 and 4 numbers); a
plug-in that raises or returns anything else ends the run with a clear "aborted: divergence
controller error ..." status, its results written. A non-finite command is caught by the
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

from bench.config import COORDINATOR_KINDS, DT, ControllerConfig, Scenario
from bench.errors import ConfigError
from controllers.base import CoordinatorBase, NSTerms, RunInfo, StepClock
from controllers.params import RegulationParams

__all__ = ["BUILDERS", "CoordinatorError", "PluginCoordinator", "adaptive_params",
           "as_coordinator", "ats_params", "make_coordinator", "regulation_params",
           "rls_fir_params", "run_info"]


class CoordinatorError(ValueError):
    """A coordinator raised, or returned something that is not a command; the run aborts."""


def regulation_params(cfg: ControllerConfig, dt: float = DT) -> RegulationParams:
    """The regulation coordinator's parameters from ``controller.*``."""
    names = [f for f in RegulationParams.__dataclass_fields__ if f != "dt"]
    return RegulationParams(dt=dt, **{name: getattr(cfg, name) for name in names})


def _regulation(scenario: Scenario):
    from controllers.mpc import make_regulation

    return make_regulation(regulation_params(scenario.controller))


def _naive(scenario: Scenario):
    from controllers.naive import NaiveCoordinator

    return NaiveCoordinator()


def _horiuchi(scenario: Scenario):
    from controllers.horiuchi import HoriuchiCoordinator, HoriuchiParams

    c = scenario.controller
    return HoriuchiCoordinator(HoriuchiParams(order=c.horiuchi_order,
                                              sample_spacing=c.horiuchi_sample_spacing),
                               c.delay_steps)


def _model_based(scenario: Scenario):
    from controllers.model_based import ModelBasedCoordinator, ModelBasedParams

    c = scenario.controller
    return ModelBasedCoordinator(ModelBasedParams(height=scenario.ns.height,
                                                  known_load=c.model_based_known_load),
                                 DT, c.delay_steps)


def _tracking_mpc(scenario: Scenario):
    from controllers.tracking_mpc import TrackingMPC, TrackingParams

    c = scenario.controller
    return TrackingMPC(TrackingParams(
        dt=DT, backend=c.backend, horizon=c.tracking_mpc_horizon,
        prediction_steps=c.prediction_steps, ts_model=c.ts_model, tau_model=c.tau_model,
        weight_increment=c.tracking_mpc_weight_increment,
        bound_displacement=c.bound_displacement, bound_rotation=c.bound_rotation,
        height=scenario.ns.height), c.delay_steps)
def ats_params(cfg: ControllerConfig, dt: float = DT):
    """The ATS coordinator's parameters from ``controller.ats_*`` (controllers/ats.py)."""
    import math

    from controllers.ats import ATSParams

    a1 = ((0.0,) * 6 if cfg.ats_initial_a1 is None else (cfg.ats_initial_a1,) * 6)
    return ATSParams(dt=dt, window=math.floor(cfg.ats_window / dt), skip=cfg.ats_skip,
                     a_range=(tuple(cfg.ats_a0_range), tuple(cfg.ats_a1_range),
                              tuple(cfg.ats_a2_range)),
                     rate_limit=tuple(cfg.ats_rate_limit),
                     threshold=(cfg.ats_threshold_displacement,) * 3
                     + (cfg.ats_threshold_rotation,) * 3,
                     initial_a1=a1, filter_order=cfg.ats_filter_order,
                     filter_cutoff=cfg.ats_filter_cutoff,
                     target_derivatives=cfg.ats_target_derivatives)


def _ats(scenario: Scenario):
    from controllers.ats import ATSCoordinator

    c = scenario.controller
    # empty ats_initial_a1: a1 = the configured delay of each DOF (ATS_setup.m's rule)
    return ATSCoordinator(ats_params(c), c.delay_steps if c.ats_initial_a1 is None else None)


def rls_fir_params(cfg: ControllerConfig, dt: float = DT):
    """The RLS-FIR coordinator's parameters from ``controller.rls_*`` (controllers/rls_fir.py)."""
    from controllers.rls_fir import RLSFIRParams

    return RLSFIRParams(dt=dt, taps=cfg.rls_taps, tap_spacing=cfg.rls_tap_spacing,
                        forgetting=cfg.rls_forgetting, filter_order=cfg.rls_filter_order,
                        filter_cutoff=cfg.rls_filter_cutoff, initial=cfg.rls_initial,
                        initial_covariance=cfg.rls_initial_covariance)


def _rls_fir(scenario: Scenario):
    from controllers.rls_fir import RLSFIRCoordinator

    return RLSFIRCoordinator(rls_fir_params(scenario.controller), scenario.controller.delay_steps)


def adaptive_params(cfg: ControllerConfig, dt: float = DT):
    """The adaptive regulation coordinator's parameters from ``controller.*``: the TS model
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
    return AdaptiveParams(dt=dt, delay_steps=delay, lag=lag, adapt=cfg.adapt,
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

    return RegulationAdaptive(adaptive_params(scenario.controller))


#: The builder of each built-in kind (config.COORDINATOR_KINDS names them, once).
_BUILD: dict[str, Callable[[Scenario], Any]] = {
    "regulation": _regulation,
    "naive": _naive,
    "horiuchi": _horiuchi,
    "model_based": _model_based,
    "tracking_mpc": _tracking_mpc,
    "regulation_adaptive": _regulation_adaptive,
    "ats": _ats,
    "rls_fir": _rls_fir,
}
_missing = set(COORDINATOR_KINDS) ^ set(_BUILD)
if _missing:
    raise ImportError(f"coordinator kinds without a builder, or builders of no kind: "
                      f"{sorted(_missing)}")
#: Built-in kinds: name -> (one line for ``rtht list``, builder(scenario)), in the order of
#: config.COORDINATOR_KINDS.
BUILDERS: dict[str, tuple[str, Callable[[Scenario], Any]]] = {
    name: (description, _BUILD[name]) for name, description in COORDINATOR_KINDS.items()}


def run_info(scenario: Scenario, clock: StepClock | None = None) -> RunInfo:
    """What a run tells its coordinator before it starts (:class:`controllers.base.RunInfo`)."""
    from bench.ns.loads import external_load, load_vector

    steps = scenario.steps
    lp = load_vector(scenario)
    load = np.zeros((steps + 1, 3))
    for k in range(steps + 1):
        load[k, 0], load[k, 1] = external_load(lp, k * DT)
    load.flags.writeable = False
    return RunInfo(dt=DT, steps=steps, delay_steps=tuple(scenario.controller.delay_steps),
                   load=load, mass=scenario.ns.mass, pretension=scenario.pretension,
                   cord_stiffness=scenario.controller.stiffness_scale * scenario.cords.stiffness,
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
    and 4 numbers (arrays, lists or tuples). Anything else, or an exception, raises
    :class:`CoordinatorError`, which the loop turns into an abort with its results written.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = type(inner).__name__
        self.u_ps = np.zeros(6)
        self.u_ns = np.zeros(4)

    @property
    def solver_failures(self) -> int:
        value = getattr(self.inner, "solver_failures", 0)
        return value if isinstance(value, int) else 0

    @property
    def last_status(self) -> str:
        return str(getattr(self.inner, "last_status", "solved"))

    def bind(self, info: RunInfo) -> None:
        self.info = info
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
        self.u_ns[:] = _command("u_ns", out[1], 4, self.name)
        return self.u_ps, self.u_ns
