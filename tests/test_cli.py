"""End-to-end tests of the rtht CLI contract (docs/design.md §3): exit codes, messages, outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from bench.analysis import results
from bench.app.cli import main


def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """Run ``python -m bench`` in a subprocess (a real exit status and real stderr)."""
    return subprocess.run([sys.executable, "-m", "bench", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_list_names_every_builtin_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("mujoco", "ideal", "twin", "reference", "reference-linear"):
        assert f"  {name} " in out


@pytest.mark.parametrize("override, key", [
    ("ns.mass=-1", "ns.mass"),            # out of range
    ("ns.mass=heavy", "ns.mass"),         # not a number
    ("ns.colour=1", "ns.colour"),         # unknown field
    ("nosuch.field=1", "nosuch"),         # unknown section
    ("controller.backend=gurobi", "controller.backend"),  # not a choice
    ("run.seed=1.5", "run.seed"),         # not an integer
    ("controller.horizon", "controller.horizon"),  # no value
])
def test_bad_input_exits_2_with_one_line_naming_the_key(override, key, tmp_path):
    proc = run_cli("run", "reference", "--set", override, "--out", str(tmp_path / "out"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert key in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()  # nothing was run or written


def test_unknown_scenario_exits_2(capsys):
    assert main(["run", "no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert "no-such-scenario" in err and "mujoco" in err


def test_bad_toml_file_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('base = "ideal"\n[cords]\nstiffnes = 5000.0\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "cords.stiffnes" in capsys.readouterr().err


def test_toml_scenario_inherits_from_builtin(tmp_path):
    from bench import scenarios

    path = tmp_path / "soft.toml"
    path.write_text('base = "ideal"\ndescription = "softer cords"\n[cords]\nstiffness = 8000.0\n')
    s = scenarios.load(str(path), ["controller.horizon=3"])
    assert s.name == "soft" and s.cords.stiffness == 8000.0 and s.controller.horizon == 3
    assert s.run.plant == "ideal"  # from the base


def test_design_contract_keys_exist():
    """docs/design.md §3 names these --set keys; scripts outside the code rely on them."""
    from bench import scenarios

    s = scenarios.load("mujoco", [
        "ns.mass=500", "cords.stiffness=9000", "transfer.tau=0.05", "controller.horizon=2",
        "controller.prediction_steps=50", "controller.tau_model=0.04",
        "controller.stiffness_scale=0.5", "controller.backend=osqp", "run.duration=2",
        "run.seed=3", "interlocks.max_displacement=0.1"])
    assert (s.ns.mass, s.cords.stiffness, s.transfer.tau, s.controller.horizon) == (500, 9000, 0.05, 2)
    assert s.controller.backend == "osqp" and s.interlocks.max_displacement == 0.1


def test_reference_run_writes_contract_outputs(tmp_path):
    out = tmp_path / "ref"
    proc = run_cli("run", "reference", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    run = results.load(out)
    assert run.metrics["status"] == "completed"
    assert run.metrics["scenario"]["run"]["plant"] == "reference"
    t, q = run.arrays["t"], run.arrays["q_ns"]
    assert t.shape == (20480,) and q.shape == (20480, 6)
    assert np.array_equal(t, np.arange(20480) / 2048)  # t = k dt, integer steps
    # The pulse of eq. (5) (300 N in x) moves the box by centimetres, not metres: measured
    # peak 0.05945 m; the linearized reference (reference.simulate(linear=True), a second
    # model) peaks at 0.05956 m.
    assert 0.04 < np.abs(q[:, 0]).max() < 0.09
    # A drawn figure, not an empty file (measured: 137,838 bytes; depends on the renderer).
    assert (out / "coordinates.png").stat().st_size > 10_000
    json.loads((out / "metrics.json").read_text())  # strict JSON


def test_ideal_run_end_to_end(tmp_path):
    """The paper's vRTHT (Sec. 4): Tables 1-2 report J1 = 0, J2 0.017 %, J3 0.011 %."""
    out = tmp_path / "ideal"
    assert main(["run", "ideal", "--out", str(out), "--quiet"]) == 0
    m = results.load(out).metrics
    assert all(m["J1"][dof] == 0 for dof in ("x", "y", "z", "roll", "pitch", "yaw"))
    # About 2x the measured values; issue 4's acceptance bound (0.05 %) and the paper's
    # Tables 1-2 (J2 0.017 %, J3 0.011 %) are ceilings far above them.
    assert m["J2"]["overall"] <= 3.5e-4  # measured: 1.63e-4 %
    assert m["J3"]["overall"] <= 8e-7  # measured: 3.87e-7 %
    # Oracle: the monolithic reference (bench/ns/reference.py) of the same scenario.
    assert m["reference_error"]["overall"] <= 4e-4  # measured: 2.05e-4 %
    # Timing depends on the machine: only that it was measured for every step.
    assert 0 <= m["deadline_misses"] <= 20480 and m["controller_time_us"]["median"] > 0
    # Fig. 7c, 7f: in z and yaw (no load there, pure coupling) the NS follows the nonlinear
    # reference, not the linearized one, which stays at zero in those DOFs.
    from bench import scenarios
    from bench.analysis import metrics
    from bench.ns import reference

    q_ns = results.load(out).arrays["q_ns"]
    linear = reference.simulate(scenarios.load("ideal"), linear=True)["q"]
    to_linear = metrics.nrms_percent(q_ns - linear, q_ns, ("x", "y", "z", "roll", "pitch", "yaw"))
    # measured reference_error: z 1.39e-3 %, yaw 3.26e-4 %; the linearized reference is
    # zero in z and yaw (|q_z| <= 1.8e-18 m), so the NS is 100 % of its motion away from it.
    for dof, bound in (("z", 3e-3), ("yaw", 7e-4)):
        assert m["reference_error"][dof] < bound
        assert abs(to_linear[dof] - 100.0) < 1e-6


def test_existing_output_is_not_overwritten_without_force(tmp_path, capsys):
    out = tmp_path / "ref"
    out.mkdir()
    (out / "keep.txt").write_text("lab notes")
    assert main(["run", "reference", "--out", str(out), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "lab notes"


def test_readme_scenario_and_sweep_examples_are_valid(tmp_path, monkeypatch):
    """The TOML examples of the README load (scenario) and expand (sweep) as written (its
    plug-in example given a my_file.py with the class Mine)."""
    import re
    from pathlib import Path

    from bench import scenarios
    from bench.app import sweeps

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", readme, re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_file.py").write_text(
        "class Mine:\n    def __init__(self, scenario): pass\n    def reset(self): pass\n"
        "    def step(self, *args): return None\n")
    for i, block in enumerate(blocks):
        path = tmp_path / f"example{i}.toml"
        path.write_text(block)
        name = block.splitlines()[0].lstrip("# ").strip()
        if "\n[sweep]" in f"\n{block}":
            assert len(sweeps.load_file(path).cases) >= 2, name
            continue
        scenario = scenarios.load(str(path))
        if name == "soft.toml":
            assert scenario.cords.stiffness == 8000.0
        elif name.startswith("three-links"):
            assert scenario.links.names == ("front", "left", "right")
            assert scenario.links.stiffness.tolist() == [10000.0, 12000.0, 10000.0]
        else:  # every other example at least loads as a valid scenario
            assert scenario.links.n >= 1, name
