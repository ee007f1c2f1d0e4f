"""Shared fixtures of the test suite: sample NS models and coordinator inputs.

Each fixture returns a factory taking a seed, so a test draws as many samples as it needs:
``ns_sample(seed)`` -> (M, f, J, K, C, q, qd), a physically sensible NS model near the
550 kg box; ``coordinator_inputs(seed)`` -> (states, NSTerms, G), the eight arguments of a
coordinator step; ``assembled_qp(params, seed)`` -> (par, ws, H, g), the regulation QP of
eq. (42) assembled at those inputs. Each takes the number of links ``n_links`` (the paper's
four cords unless given; ``assembled_qp`` takes ``params.n_links``).

Hypothesis profiles of the property tests (tests/test_properties.py):

``HYPOTHESIS_PROFILE`` picks one; the default is "ci". Every profile draws new examples on
each run (``derandomize=False``, where Hypothesis would otherwise replay the same
derandomized examples on a CI machine), so successive CI runs cover different inputs; a
failure prints the seed (``--hypothesis-seed``) to replay it.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from bench.rig import PAPER_LINK_NAMES
from controllers.base import NSTerms
from controllers.condensing import input_size
from controllers.regulation import assemble, parameters, workspace

#: The paper's specimen: four cords.
PAPER_LINKS = len(PAPER_LINK_NAMES)

_COMMON = dict(deadline=None, derandomize=False, print_blob=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
#: Examples of the cheap parse-and-validate properties per run: at least 1000 in CI.
settings.register_profile("ci", max_examples=1000, **_COMMON)
settings.register_profile("thorough", max_examples=10000, **_COMMON)
settings.register_profile("quick", max_examples=100, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def random_ns(seed: int, n_links: int = PAPER_LINKS):
    """Physically sensible NS terms: SPD M around the 550 kg box, damping, stiffness, J
    (n_links, 6)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    m = np.diag([550.0, 550.0, 550.0, 90.0, 80.0, 100.0]) + 5.0 * (a @ a.T)
    j = rng.normal(size=(n_links, 6)) * 0.5
    k = np.diag([3e3, 3e3, 1e2, 3e2, 3e2, 8e2]) + rng.normal(size=(6, 6)) * 50.0
    c = np.diag([300.0, 300.0, 300.0, 30.0, 30.0, 30.0]) + rng.normal(size=(6, 6))
    f = rng.normal(size=6) * 200.0
    q = rng.normal(size=6) * 0.01
    qd = rng.normal(size=6) * 0.05
    return m, f, j, k, c, q, qd


def random_inputs(seed: int, n_links: int = PAPER_LINKS):
    """(states, NSTerms, G): measurement, NS state and models of one coordinator step."""
    rng = np.random.default_rng(seed)
    m, f, j, k, c, q_ns, qd_ns = random_ns(seed, n_links)
    g_ps = rng.normal(size=(n_links, 6)) * 5e3
    states = (rng.normal(size=6) * 0.01, rng.normal(size=6) * 0.02,
              1742 + rng.normal(size=n_links) * 20, q_ns, qd_ns,
              -1742 + rng.normal(size=n_links) * 20)
    return states, NSTerms(m, f, j, k, c), g_ps


def assemble_qp(params, seed: int):
    """(par, ws, H, g) of the regulation QP assembled at :func:`random_inputs` (seed) for
    ``params.n_links`` links."""
    states, terms, g_ps = random_inputs(seed, params.n_links)
    par = parameters(params)
    ws = workspace(params.horizon, params.n_links)
    nv = input_size(params.n_links) * params.horizon
    h = np.zeros((nv, nv))
    g = np.zeros(nv)
    assert assemble(*states, *terms, g_ps, par, ws, h, g) == 0
    return par, ws, h, g


@pytest.fixture
def ns_sample():
    return random_ns


@pytest.fixture
def coordinator_inputs():
    return random_inputs


@pytest.fixture
def assembled_qp():
    return assemble_qp
