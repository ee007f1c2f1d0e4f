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
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.config import COORDINATOR_KINDS, DT, ControllerConfig, Scenario
from bench.errors import ConfigError
from bench.rig import PAPER_LINK_NAMES
from controllers.base import CoordinatorBase, NSTerms, RunInfo, StepClock
from controllers.params import RegulationParams

__all__ = ["BUILDERS", "USER_ERRORS", "CoordinatorError", "PluginCoordinator", "adaptive_params",
           "as_coordinator", "ats_params", "describe", "is_builtin", "make_coordinator",
           "regulation_params", "rls_fir_params", "run_info"]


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
            except USER_ERRORS as exc:  # the user's code: report, never a traceback
                raise ConfigError(key, f"importing {target!r} raised {describe(exc)}") from None
            sys.modules[module_name] = module
    else:
        try:
            module = importlib.import_module(target)
        except USER_ERRORS as exc:
            raise ConfigError(key, f"cannot import plug-in module {target!r}: "
                                   f"{describe(exc)}") from None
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
    pid = os.getpid()
    try:
        made = cls(scenario)
    except USER_ERRORS as exc:
        _leave_a_forked_child(pid)
        raise ConfigError("controller.kind", f"{cls.__name__}(scenario) raised "
                                             f"{describe(exc)}") from None
    _leave_a_forked_child(pid)
    return made


def is_builtin(obj: Any) -> bool:
    """Whether ``obj`` is one of the bench's own coordinators (a
    :class:`controllers.base.CoordinatorBase` defined in the ``controllers`` package), which
    the loop runs as it is; a subclass of one's own is a plug-in like any other."""
    module = getattr(type(obj), "__module__", "") or ""
    return isinstance(obj, CoordinatorBase) and (module == "controllers"
                                                 or module.startswith("controllers."))


def as_coordinator(obj: Any, step_budget: float | None = None) -> CoordinatorBase:
    """``obj`` with the whole protocol: a built-in as it is, anything else wrapped in a
    :class:`PluginCoordinator` (``step_budget``: its wall-clock seconds per ``step``, None
    for no budget)."""
    if is_builtin(obj) or isinstance(obj, PluginCoordinator):
        return obj
    return PluginCoordinator(obj, step_budget)


#: What a call into a plug-in may raise that ends the run as the plug-in's error (exit 1, or 2
#: at load time): any exception, ``sys.exit()`` included (a plug-in never ends the bench).
#: KeyboardInterrupt is a signal to the bench (bench/app/signals.py) and passes through.
USER_ERRORS = (Exception, SystemExit)


def describe(exc: BaseException) -> str:
    """``"Type: first line of the message"`` of an exception raised by user code, whatever
    its ``__str__`` does (raise, return a non-string, run to megabytes)."""
    try:
        name = type(exc).__name__
    except Exception:  # noqa: BLE001 - a hostile metaclass
        name = "an exception"
    try:
        text = str(exc)
    except Exception:  # noqa: BLE001 - its __str__ raised
        text = "(its message could not be read)"
    if not isinstance(text, str):
        text = ""
    if isinstance(exc, SystemExit):
        return f"SystemExit({text})" if text else "SystemExit"
    line = text.splitlines()[0] if text.strip() else ""
    return f"{name}: {line}"[:300] if line else name


def _leave_a_forked_child(pid: int) -> None:
    """End this process at once if it is a child the plug-in forked (``os.fork()`` in user
    code returns twice): the bench runs once, in the process that started it; the copy in
    the child must not go on running the loop, the truth or the writes."""
    if os.getpid() != pid:
        os._exit(0)


class StepOverBudget(BaseException):
    """Raised inside a plug-in's ``step`` when it exceeds its wall-clock budget (a
    BaseException, so that a plug-in's ``except Exception`` does not swallow it)."""


def _command(name: str, value: Any, size: int, who: str) -> np.ndarray:
    try:
        arr = np.array(value)
        if arr.dtype.kind not in "biuf":  # complex, strings, objects (None, dicts) are refused
            raise TypeError(f"dtype {arr.dtype}")
        arr = arr.astype(float)
    except Exception as exc:  # noqa: BLE001 - a hostile __array__, __len__, __float__
        raise CoordinatorError(f"{who}.step returned {name} that is not numeric "
                               f"({_type_name(value)}: {describe(exc)})") from None
    if arr.shape != (size,):
        raise CoordinatorError(f"{who}.step returned {name} of shape {arr.shape}, "
                               f"expected ({size},)")
    return arr


def _type_name(value: Any) -> str:
    try:
        return type(value).__name__
    except Exception:  # noqa: BLE001
        return "an object"


#: Depth of nesting, and number of entries, of a plug-in's diagnostics summary that is kept
#: (assumed: plenty for estimates and counters; a summary is read by people).
SUMMARY_MAX_DEPTH = 16
SUMMARY_MAX_ITEMS = 10_000
#: Integers of a summary are kept up to 64 bits (JSON readers take them as int64 or float).
SUMMARY_MAX_INT_BITS = 64


def _plain(value: Any, depth: int = 0, budget: list | None = None) -> Any:
    """``value`` as plain JSON data (None, bool, int, float, str, lists, string-keyed dicts;
    numpy scalars and arrays unwrapped, tuples as lists); TypeError saying what is not."""
    budget = [SUMMARY_MAX_ITEMS] if budget is None else budget
    budget[0] -= 1
    if budget[0] < 0:
        raise TypeError(f"more than {SUMMARY_MAX_ITEMS} entries")
    if depth > SUMMARY_MAX_DEPTH:
        raise TypeError(f"nested more than {SUMMARY_MAX_DEPTH} deep")
    if value is None or type(value) in (bool, str):
        return value
    if type(value) is int or isinstance(value, np.integer):
        number = int(value)
        if number.bit_length() > SUMMARY_MAX_INT_BITS - 1:
            raise TypeError(f"an integer of {number.bit_length()} bits (at most "
                            f"{SUMMARY_MAX_INT_BITS})")
        return number
    if type(value) is float or isinstance(value, np.floating):
        number = float(value)
        return number if np.isfinite(number) else None
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"an array of dtype {value.dtype}")
        return _plain(value.tolist(), depth, budget)
    if type(value) in (list, tuple):
        return [_plain(v, depth + 1, budget) for v in value]
    if type(value) is dict:
        out = {}
        for k, v in value.items():
            if type(k) is not str:
                raise TypeError(f"a key of type {_type_name(k)}")
            out[k] = _plain(v, depth + 1, budget)
        return out
    raise TypeError(f"a value of type {_type_name(value)}")


class PluginCoordinator(CoordinatorBase):
    """A coordinator of one's own, with the protocol's defaults and its outputs checked.

    Each ``step`` hands the wrapped object fresh copies of the measurement, the NS state,
    the NS model and G (so it may keep or write them), and checks its return: ``(u_ps,
    u_ns)`` with 6 and n_links numbers (arrays, lists or tuples; the sizes are those of the
    buffers the loop hands it). Anything else, an exception (``sys.exit()`` included), a
    ``solver_failures`` or ``last_status`` that cannot be read, or a step longer than
    ``step_budget`` seconds of wall clock raises :class:`CoordinatorError`, which the loop
    turns into an abort with its results written. ``diagnostics`` keeps only numeric series
    of one row per step and plain-data summaries; what it drops is named with the reason
    under the summary's ``"dropped"``.

    The budget is enforced with ``SIGALRM`` where the loop runs in the main thread (a step
    that hangs, in Python or in a sleep, is interrupted), and by the step's measured wall
    time elsewhere (a Dask worker's thread), where a step that never returns cannot be cut.
    """

    def __init__(self, inner: Any, step_budget: float | None = None) -> None:
        self.inner = inner
        self.name = _type_name(inner)
        self.step_budget = step_budget
        self._pid = os.getpid()
        self._failures = 0
        self._status = "solved"
        self.u_ps = np.zeros(6)
        self.u_ns = np.zeros(0)               # one per link, sized by bind (RunInfo.n_links)

    @property
    def solver_failures(self) -> int:
        return self._failures

    @property
    def last_status(self) -> str:
        return self._status

    def _read_solver_state(self) -> None:
        """The plug-in's ``solver_failures`` and ``last_status`` (defaults 0 and "solved"),
        read once per step; CoordinatorError if reading them raises."""
        for attr in ("solver_failures", "last_status"):
            try:
                value = getattr(self.inner, attr, None)
                if attr == "solver_failures":
                    self._failures = value if type(value) is int else 0
                else:
                    self._status = "solved" if value is None else str(value)[:300]
            except USER_ERRORS as exc:
                raise CoordinatorError(f"{self.name}.{attr} raised {describe(exc)}") from None

    def bind(self, info: RunInfo) -> None:
        self.info = info
        self.u_ns = np.zeros(info.n_links)
        bind = getattr(self.inner, "bind", None)
        if callable(bind):
            self._call(bind, "bind", info)

    def reset(self) -> None:
        self._call(self.inner.reset, "reset")
        self._failures, self._status = 0, "solved"

    def diagnostics(self, steps: int) -> tuple[dict[str, np.ndarray], dict]:
        method = getattr(self.inner, "diagnostics", None)
        if not callable(method):
            return {}, {}
        try:
            found = self._call(method, "diagnostics", steps)
            series, summary = found
            series, summary = dict(series), dict(summary)
        except (CoordinatorError, *USER_ERRORS) as exc:  # never costs the run its results
            text = str(exc) if isinstance(exc, CoordinatorError) else (
                f"{self.name}.diagnostics returned no (series, summary) pair: {describe(exc)}")
            return {}, {"error": text}
        dropped: dict[str, dict[str, str]] = {}
        kept_series = {}
        for key, value in series.items():
            name = key if type(key) is str else _type_name(key)
            try:
                array = np.array(value)
                if array.dtype.kind not in "biuf":
                    raise TypeError(f"dtype {array.dtype} is not numeric")
                if array.ndim == 0 or len(array) != steps:
                    raise TypeError(f"shape {array.shape}, expected {steps} rows (one per step)")
                if type(key) is not str or not key.isidentifier():
                    raise TypeError("its name is not an identifier")
            except Exception as exc:  # noqa: BLE001 - a hostile value
                dropped.setdefault("series", {})[name[:100]] = describe(exc)
                continue
            kept_series[key] = array
        kept_summary = {}
        for key, value in summary.items():
            name = key if type(key) is str else _type_name(key)
            try:
                if type(key) is not str:
                    raise TypeError(f"a key of type {_type_name(key)}")
                kept_summary[key] = _plain(value)
            except Exception as exc:  # noqa: BLE001
                dropped.setdefault("summary", {})[name[:100]] = describe(exc)
        if dropped:
            kept_summary["dropped"] = dropped
        return kept_series, kept_summary

    def _call(self, method, what: str, *args):
        try:
            return method(*args)
        except StepOverBudget:
            raise CoordinatorError(f"{self.name}.{what} took longer than its budget of "
                                   f"{self.step_budget:g} s (controller.plugin_step_budget)"
                                   ) from None
        except USER_ERRORS as exc:  # the user's code: any exception aborts the run cleanly
            raise CoordinatorError(f"{self.name}.{what} raised {describe(exc)}") from None
        finally:
            _leave_a_forked_child(self._pid)

    def _timed_step(self, *args):
        budget = self.step_budget
        if budget is None:
            return self._call(self.inner.step, "step", *args)
        over = CoordinatorError(f"{self.name}.step took longer than its budget of {budget:g} s "
                                "(controller.plugin_step_budget)")
        alarm = threading.current_thread() is threading.main_thread()
        start = time.perf_counter()
        try:
            if alarm:
                previous = signal.signal(signal.SIGALRM, _over_budget)
                # the first alarm at the budget, then every tenth of it: a plug-in that
                # catches one StepOverBudget is interrupted again
                timer = signal.setitimer(signal.ITIMER_REAL, budget, budget / 10)
            try:
                out = self._call(self.inner.step, "step", *args)
            finally:
                if alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                    signal.signal(signal.SIGALRM, previous)
                    if timer[0] > 0:  # a timer of the user's own, re-armed for what was left
                        left = max(timer[0] - (time.perf_counter() - start), 1e-6)
                        signal.setitimer(signal.ITIMER_REAL, left, timer[1])
        except StepOverBudget:  # an alarm that landed in the bench's own lines of this call
            raise over from None
        if time.perf_counter() - start > budget:
            raise over
        return out

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        if self.u_ps.shape != np.shape(q_ns):
            self.u_ps = np.zeros(np.shape(q_ns))
        if self.u_ns.shape != np.shape(lam_ns):
            self.u_ns = np.zeros(np.shape(lam_ns))
        terms = NSTerms(*(np.array(a) for a in ns_terms))
        out = self._timed_step(np.array(q_ps), np.array(qd_ps), np.array(lam_ps),
                               np.array(q_ns), np.array(qd_ns), np.array(lam_ns), terms,
                               np.array(G))
        try:
            pair = isinstance(out, (tuple, list)) and len(out) == 2
            first, second = (out[0], out[1]) if pair else (None, None)
        except Exception as exc:  # noqa: BLE001 - a sequence whose len or items raise
            raise CoordinatorError(f"{self.name}.step returned a {_type_name(out)} that cannot "
                                   f"be read: {describe(exc)}") from None
        if not pair:
            raise CoordinatorError(f"{self.name}.step must return (u_ps, u_ns), got "
                                   f"{_type_name(out)}")
        u_ps = _command("u_ps", first, len(self.u_ps), self.name)
        u_ns = _command("u_ns", second, len(self.u_ns), self.name)
        self._read_solver_state()
        self.u_ps[:] = u_ps
        self.u_ns[:] = u_ns
        return self.u_ps, self.u_ns


def _over_budget(signum, frame) -> None:
    raise StepOverBudget
