"""Every coordinator for a specimen of n links: the protocol's sizes come from the inputs.

The oracles: for 3, 6 and 8 links, the closed form (eq. (46)) equals the DAQP and OSQP
solutions of the condensed QP (eq. (27)) when no bound is active, and the literal eqs
(42)-(46) of the generic condensing path; with bounds active DAQP equals quadprog on the same
QP. Every built-in coordinator, built from a scenario with a [specimen] of n links, steps a
synthetic rig for a few hundred steps. For the paper's four cords every coordinator gives,
bit for bit, the commands of the code before the change (tests/data/controller_golden.npz,
made by scripts/controller_golden.py --fresh-cache at 90c8dd5).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from bench import coordinators, scenarios
from bench.config import COORDINATOR_KINDS, DT
from controllers.base import NSTerms
from controllers.closed_form import ClosedFormCoordinator
from controllers.condensing import regulation_qp_reference, time_major_to_paper
from controllers.mpc import RegulationMPC
from controllers.params import RegulationParams
from controllers.qp import QPStatus, make_backend
from controllers.regulation import input_scale, model_views, parameter_fields

#: The link counts tested besides the paper's four.
LINKS = (3, 6, 8)
ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "controller_golden.npz"


def _golden_script():
    path = ROOT / "scripts" / "controller_golden.py"
    spec = importlib.util.spec_from_file_location("controller_golden", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SCRIPT = _golden_script()


def rig_inputs(n_links: int, seed: int, offset: float = 1e-3):
    """The eight step arguments at a state of the synthetic rig (G = k J exact): the NS
    displaced by its q0, the table ``offset`` (m, rad) away from it, the forces near the
    coupled ones (lam_NS = -lam_PS + a few N)."""
    rig = SCRIPT.SyntheticRig(n_links, DT, seed=seed)
    rng = np.random.default_rng(100 + seed)
    q_ns, qd_ns = rig.q0, rng.normal(size=6) * 1e-3
    q_ps = q_ns + rng.normal(size=6) * offset
    lam_ps = rig.t0 - rig.G @ q_ps
    lam_ns = -lam_ps + rng.normal(size=n_links) * 2.0
    terms = NSTerms(*rig.terms(q_ns, qd_ns))
    return (q_ps, np.zeros(6), lam_ps, q_ns, qd_ns, lam_ns), terms, rig.G


def params(n_links: int, horizon: int, **kw) -> RegulationParams:
    """The regulation MPC with the delay model of the rig's table (n = its delay)."""
    base = {"dt": DT, "n_links": n_links, "horizon": horizon,
            "prediction_steps": SCRIPT.RIG_DELAY}
    return RegulationParams(**{**base, **kw})


@pytest.mark.parametrize("n_links", LINKS)
@pytest.mark.parametrize("horizon", [1, 3])
def test_closed_form_equals_daqp_and_osqp_without_active_bounds(n_links, horizon):
    cfg = params(n_links, horizon, weight_increment=1e-3)
    states, terms, G = rig_inputs(n_links, seed=n_links)
    cf = ClosedFormCoordinator(cfg)
    u_ps, u_ns = cf.step(*states, terms, G)
    assert cf.last_status == "solved" and u_ps.shape == (6,) and u_ns.shape == (n_links,)
    v_cf = np.asarray(cf.solution).copy()
    assert np.max(np.abs(v_cf)) < 0.5            # premise: every bound (|v| = 1) inactive
    for backend, tol in (("daqp", 1e-12), ("osqp", 1e-7)):
        mpc = RegulationMPC(dataclasses.replace(cfg, backend=backend))
        w_ps, w_ns = mpc.step(*states, terms, G)
        assert mpc.last_status == "solved", mpc.last_status
        # scaled inputs (|v| <= 1 on the box). DAQP returns the same Cholesky solve of the
        # same H when the minimiser is inside the box (measured: 0); OSQP's iterate is
        # refined on its active set with numpy's Cholesky, cond(H) ~ 1e7 of the scaled QP
        # times eps ~ 2e-9 (measured: 5e-11)
        np.testing.assert_allclose(mpc.solution, v_cf, rtol=0, atol=tol, err_msg=backend)
        np.testing.assert_allclose(w_ps, u_ps, rtol=0, atol=tol * cfg.bound_displacement)
        np.testing.assert_allclose(w_ns, u_ns, rtol=0, atol=tol * cfg.bound_force)


@pytest.mark.parametrize("n_links", LINKS)
@pytest.mark.parametrize("horizon,model,w", [(1, "delay", 0.0), (4, "lag", 1.0)])
def test_closed_form_equals_the_generic_condensing_path(n_links, horizon, model, w):
    """The compiled kernel (structured O(N^2) Hessian, sizes from the Q tuple) against the
    literal eqs (42)-(46) built by condensing (eq. (41)) and dense products."""
    cfg = params(n_links, horizon, ts_model=model, weight_increment=w,
                 prediction_steps=8 if model == "lag" else SCRIPT.RIG_DELAY)
    states, terms, G = rig_inputs(n_links, seed=10 + n_links)
    cf = ClosedFormCoordinator(cfg)
    u_ps, u_ns = cf.step(*states, terms, G)
    v = model_views(cf._ws)
    h, g = regulation_qp_reference(v["a_ps"], v["b_ps"], v["c_ps"], v["z_ps"], v["a_ns"],
                                   v["b_ns"], v["c_ns"], v["z_ns"],
                                   np.diag(parameter_fields(cfg)["state_weight"]), w, horizon)
    assert h.shape == ((6 + n_links) * horizon,) * 2
    u = -np.linalg.solve(h, g)                     # eq. (46) literally, paper order
    # as tests/test_closed_form.py: the literal H has condition ~1e13 in unscaled units
    np.testing.assert_allclose(u_ps, u[:6], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(u_ns, u[6 * horizon:6 * horizon + n_links], rtol=1e-6, atol=1e-6)
    # the time-major to paper-order map has one entry per input of every step
    p = time_major_to_paper(horizon, n_links)
    assert sorted(p) == list(range((6 + n_links) * horizon))


@pytest.mark.parametrize("n_links", LINKS)
def test_daqp_equals_quadprog_with_bounds_active(n_links):
    cfg = params(n_links, 3, backend="daqp", weight_increment=1e-3, bound_force=1700.0,
                 bound_displacement=0.002)
    states, terms, G = rig_inputs(n_links, seed=20 + n_links, offset=5e-3)
    mpc = RegulationMPC(cfg)
    mpc.step(*states, terms, G)
    assert mpc.last_status == "solved"
    v = mpc.solution.copy()
    active = np.abs(np.abs(v) - 1.0) < 1e-9
    assert active.sum() >= 2                        # premise: the bounds shape the solution
    x, status = make_backend("quadprog").solve(mpc.H, mpc.g, mpc.lb, mpc.ub)
    assert status == QPStatus.SOLVED
    # two exact active-set methods on the same scaled QP; DAQP's primal_tol is 1e-8 and
    # cond(H) ~ 1e7 scales rounding to ~1e-9 (measured: 7e-10)
    np.testing.assert_allclose(v, x, rtol=0, atol=1e-7)
    assert np.all(np.abs(v) <= 1.0 + 1e-8)


@pytest.mark.parametrize("n_links", LINKS)
def test_a_mis_sized_input_is_refused_not_read_out_of_bounds(n_links):
    states, terms, G = rig_inputs(n_links, seed=1)
    cf = ClosedFormCoordinator(params(n_links + 1, 1))
    with pytest.raises(ValueError, match=f"built for {n_links + 1} links"):
        cf.step(*states, terms, G)
    mpc = RegulationMPC(params(n_links + 1, 2, backend="daqp"))
    with pytest.raises(ValueError, match=f"built for {n_links + 1} links"):
        mpc.step(*states, terms, G)


# -- every built-in, from a scenario with n links --------------------------------------------
def ring_scenario(tmp_path: Path, n_links: int, overrides: list[str]):
    """A scenario whose specimen is ``n_links`` equal cords from a ring of load cells (radius
    0.45 m on the table) up to the support point O."""
    lines = ['base = "ideal"']
    for i in range(n_links):
        a = 2.0 * math.pi * i / n_links
        lines += ["[[specimen.links]]", f'name = "c{i + 1}"',
                  f"anchor = [{0.45 * math.cos(a):.6f}, {0.45 * math.sin(a):.6f}, 0.0]"]
    path = tmp_path / f"ring{n_links}.toml"
    path.write_text("\n".join(lines) + "\n")
    return scenarios.load(str(path), overrides + SCRIPT.RIG_MODEL)


KIND_OVERRIDES = {
    "regulation": [["controller.backend=closed_form"], ["controller.backend=daqp"],
                   ["controller.backend=osqp", "controller.horizon=2"]],
    "regulation_adaptive": [[], ["controller.adaptive_horizon=3", "controller.backend=daqp",
                                 "controller.weight_increment=1e-3"]],
    "naive": [[]], "horiuchi": [[]], "model_based": [[]], "ats": [[]], "rls_fir": [[]],
    "tracking_mpc": [["controller.backend=closed_form"], ["controller.backend=daqp"]],
}


def test_every_built_in_kind_is_covered():
    assert set(KIND_OVERRIDES) == set(COORDINATOR_KINDS)


@pytest.mark.parametrize("n_links", LINKS)
@pytest.mark.parametrize("kind,extra", [(k, e) for k, es in KIND_OVERRIDES.items() for e in es],
                         ids=lambda x: x if isinstance(x, str) else "-".join(x) or "default")
def test_each_coordinator_steps_a_rig_of_n_links(tmp_path, n_links, kind, extra):
    scenario = ring_scenario(tmp_path, n_links, [f"controller.kind={kind}"] + extra)
    assert scenario.links.n == n_links
    coordinator = coordinators.as_coordinator(coordinators.make_coordinator(scenario))
    info = coordinators.run_info(scenario)
    coordinator.bind(info)
    rig = SCRIPT.SyntheticRig(n_links, DT, seed=n_links)
    u_ps, u_ns = rig.run(coordinator, 300, info.clock)
    assert u_ps.shape == (300, 6) and u_ns.shape == (300, n_links)
    assert np.all(np.isfinite(u_ps)) and np.all(np.isfinite(u_ns))
    assert coordinator.solver_failures == 0, coordinator.last_status
    if kind == "rls_fir":
        # Its FIR is calibrated offline on a pure delay (coefficients of order 1e4,
        # controllers/rls_fir.py) and amplifies the synthetic rig's 1 cm start offset
        # (measured: peak |u_PS| 18 m over 300 steps); its runs on the plants start at rest and
        # complete (README "Built-in coordinators"): here only shapes and finiteness hold.
        return
    # the rig is stable under every coordinator: the commands stay near its rest (the NS
    # starts about 1 cm away, the tensions near 1742 N)
    assert np.max(np.abs(u_ps)) < 0.1 and np.max(np.abs(u_ns + rig.t0)) < 500.0


@pytest.mark.parametrize("n_links", LINKS)
def test_run_info_carries_the_layout(tmp_path, n_links):
    scenario = ring_scenario(tmp_path, n_links, ["controller.stiffness_scale=0.5"])
    info = coordinators.run_info(scenario)
    assert info.n_links == n_links and info.link_names == tuple(f"c{i + 1}" for i in range(n_links))
    np.testing.assert_array_equal(info.pretension, scenario.links.pretension)
    np.testing.assert_array_equal(info.link_stiffness, 0.5 * scenario.links.stiffness)
    assert not info.pretension.flags.writeable and not info.link_stiffness.flags.writeable
    assert info.cord_stiffness == 0.5 * scenario.cords.stiffness   # equal links: one value
    assert info.load.shape == (scenario.steps + 1, 3)


def test_run_info_of_the_paper_layout_is_todays():
    scenario = scenarios.load("mujoco")
    info = coordinators.run_info(scenario)
    assert info.link_names == ("1", "2", "3", "4")
    np.testing.assert_array_equal(info.pretension, np.full(4, scenario.pretension))
    assert info.cord_stiffness == scenario.controller.stiffness_scale * scenario.cords.stiffness


def test_a_plug_in_gets_and_must_return_n_link_arrays(tmp_path):
    class Naive:
        def reset(self):
            pass

        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            return q_ns, -lam_ps

    class FourAlways(Naive):
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            return q_ns, -lam_ps[:4]

    scenario = ring_scenario(tmp_path, 6, [])
    info = coordinators.run_info(scenario)
    states, terms, G = rig_inputs(6, seed=3)
    wrapped = coordinators.as_coordinator(Naive())
    wrapped.bind(info)
    wrapped.reset()
    u_ps, u_ns = wrapped.step(*states, terms, G)
    np.testing.assert_array_equal(u_ps, states[3])
    np.testing.assert_array_equal(u_ns, -states[2])
    bad = coordinators.as_coordinator(FourAlways())
    bad.bind(info)
    with pytest.raises(coordinators.CoordinatorError, match=r"expected \(6,\)"):
        bad.step(*states, terms, G)


# -- the paper's four cords: bit for bit as before ---------------------------------------------
def _same_versions(golden) -> bool:
    return (str(golden["numpy_version"]) == np.__version__
            and str(golden["numba_version"]) == numba.__version__)


def test_four_links_give_the_bits_of_the_code_before_the_change(tmp_path):
    """Every case of scripts/controller_golden.py, recorded by this code in a child with an
    empty numba cache, bit for bit against tests/data/controller_golden.npz, recorded the same
    way (``--fresh-cache``) by the code of commit 90c8dd5, written for four cords. (The bits
    of a fast-math kernel depend on the compile history of the process that compiled it, see
    the script; the fresh cache makes it the script's own, the same on both sides.)"""
    golden = np.load(GOLDEN)
    if not _same_versions(golden):
        pytest.skip("numpy or numba differ from the golden run's: "
                    "test_four_links_match_the_golden_rows compares within a tolerance")
    out = tmp_path / "golden.npz"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "controller_golden.py"),
                           "--fresh-cache", "--steps", str(int(golden["steps"])), "--out",
                           str(out)], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=1200, check=False)
    assert proc.returncode == 0, proc.stderr
    mine = np.load(out)
    differ = [key for key in golden.files if key.endswith("/sha256")
              and str(mine[key]) != str(golden[key])]
    assert not differ, f"not bit-identical to 90c8dd5: {differ}"


@pytest.mark.parametrize("case", list(SCRIPT.CASES))
def test_four_links_match_the_golden_rows(case):
    """Each case in this process (whatever it compiled before) against the golden rows, to
    1e-12 of each array's largest magnitude (measured: 4e-17 between two compile histories of
    this code, 9e-7 for the condensed QP with runtime loop bounds, a change of its rounding
    only); with other numpy or numba versions than
    the golden run's, to 1e-9 (assumed: last-bit differences of another build, grown over 400
    steps of a stable loop, stay far below it)."""
    golden = np.load(GOLDEN)
    out = SCRIPT.record(case, int(golden["steps"]))
    tol = 1e-12 if _same_versions(golden) else 1e-9
    for name, a in out.items():
        rows = golden[f"{case}/{name}/rows"]
        np.testing.assert_allclose(a[::SCRIPT.DECIMATE], rows, rtol=0,
                                   atol=tol * float(np.max(np.abs(rows))), err_msg=name)


def test_input_scale_has_one_force_bound_per_link():
    cfg = params(7, 1, bound_force=123.0)
    scale = input_scale(cfg)
    assert scale.shape == (13,) and np.all(scale[6:] == 123.0)
    assert len(parameter_fields(cfg)["state_weight"]) == 19


def _direct_coordinators(n_links: int):
    """Every built-in constructed directly for ``n_links`` links (no scenario: one link cannot
    hold the box, sixteen is the specimen's limit, bench/rig.py MAX_LINKS)."""
    from controllers.horiuchi import HoriuchiCoordinator, HoriuchiParams
    from controllers.model_based import ModelBasedCoordinator, ModelBasedParams
    from controllers.naive import NaiveCoordinator
    from controllers.regulation_adaptive import AdaptiveParams, RegulationAdaptive
    from controllers.tracking_mpc import TrackingMPC, TrackingParams

    delays = (SCRIPT.RIG_DELAY,) * 6
    yield ClosedFormCoordinator(params(n_links, 1))
    yield RegulationMPC(params(n_links, 3, backend="daqp", weight_increment=1e-3))
    yield RegulationAdaptive(AdaptiveParams(dt=DT, n_links=n_links, delay_steps=delays))
    yield NaiveCoordinator(n_links)
    yield HoriuchiCoordinator(HoriuchiParams(n_links=n_links), delays)
    yield ModelBasedCoordinator(ModelBasedParams(n_links=n_links), DT, delays)
    yield TrackingMPC(TrackingParams(dt=DT, n_links=n_links, horizon=3, ts_model="delay",
                                     prediction_steps=SCRIPT.RIG_DELAY), delays)


@pytest.mark.parametrize("n_links", [1, 16])
def test_the_extreme_link_counts_step_every_coordinator(n_links):
    rig = SCRIPT.SyntheticRig(n_links, DT, seed=7)
    for coordinator in _direct_coordinators(n_links):
        u_ps, u_ns = rig.run(coordinator, 100)
        name = type(coordinator).__name__
        assert u_ns.shape == (100, n_links), name
        assert np.all(np.isfinite(u_ps)) and np.all(np.isfinite(u_ns)), name
        assert coordinator.solver_failures == 0, (name, coordinator.last_status)


def test_a_link_count_below_one_is_refused():
    with pytest.raises(ValueError, match="n_links"):
        params(0, 1)
    with pytest.raises(ValueError, match="n_links"):
        RegulationParams(dt=DT, n_links=2.5)
