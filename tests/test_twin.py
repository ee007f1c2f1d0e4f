"""The twin (models/twin.py, bench/plants/twin.py): rest, time base, independent oracle."""

from __future__ import annotations

import numpy as np

from bench.config import DT
from bench.ns import reference
from bench.plants.twin import simulate_twin
from bench.scenarios import load


def test_at_rest_it_stays_put():
    # f0 = m g l0 / (4 l) (paper eq. (8), Scenario.pretension) balances gravity at q = 0.
    sc = load("twin", ["cords.law=linear", "ns.load_x=0", "ns.load_y=0", "run.duration=1.0"])
    out = simulate_twin(sc)
    assert np.abs(out["q"]).max() < 1e-6
    np.testing.assert_allclose(out["lam"], sc.pretension, atol=1e-3)
    assert int(out["warnings"]) == 0


def test_time_base_and_shapes():
    sc = load("twin", ["run.duration=0.25"])
    out = simulate_twin(sc)
    steps = sc.steps
    assert out["t"].shape == (steps,) and out["q"].shape == (steps, 6)
    assert out["qd"].shape == (steps, 6) and out["lam"].shape == (steps, 4)
    np.testing.assert_array_equal(out["t"], np.arange(steps) * DT)


def test_linear_twin_matches_kane_reference():
    # Independent oracle: MuJoCo's rigid body on tendons vs the Kane model of bench/ns/reference.py,
    # both with linear-elastic cords, through the load pulse (peak near t = 2.5 s).
    sc = load("twin", ["cords.law=linear", "run.duration=4.0"])
    twin = simulate_twin(sc)
    ref = reference.simulate(sc)
    amp = np.abs(ref["q"]).max(axis=0)
    err = np.abs(twin["q"] - ref["q"]).max(axis=0)
    print("twin vs Kane reference, max |dq| / max |q|:", np.round(err / amp, 5))
    assert np.all(err <= 2e-3 * amp + 1e-6)
    # Reference lam has the paper's NS sign (-tension); the twin reports the tension.
    assert np.abs(twin["lam"] + ref["lam"]).max() < 0.5
    qd_err = np.abs(twin["qd"] - ref["qd"]).max(axis=0)
    assert np.all(qd_err <= 2e-3 * np.abs(ref["qd"]).max(axis=0) + 1e-6)


def test_hysteretic_twin_dissipates_more():
    base = ["run.duration=6.0"]
    lin = simulate_twin(load("twin", base + ["cords.law=linear"]))
    hys = simulate_twin(load("twin", base))
    late = lin["t"] > 4.0
    assert np.std(hys["q"][late, 0]) < np.std(lin["q"][late, 0])
