"""The coordinator registry (bench/coordinators.py): built-in kinds, plug-ins, bad plug-ins.

A plug-in is a class in a file outside the repository, named by ``controller.kind`` as
``path/to/file.py:Class``; it gets the same metrics.json keys as a built-in, and anything it
gets wrong ends in exit 2 (before the run) or exit 1 (aborted, results written), one line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bench import coordinators, scenarios
from bench.app import runner
from bench.config import COORDINATOR_KINDS
from bench.errors import ConfigError

#: A short ideal-plant run with the pulse inside it (0.3 s, pulse at 0.1 s).
SHORT = ["run.duration=0.3", "ns.pulse_center=0.1", "ns.pulse_width=0.03"]

PLUGIN = textwrap.dedent('''
    import numpy as np

    class Naive:
        """u_PS = q_NS, u_NS = -lam_PS: no delay compensation."""
        def __init__(self, scenario):
            self.duration = scenario.run.duration
        def reset(self):
            self.calls = 0
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            self.calls += 1
            return q_ns, -lam_ps

    class Lists(Naive):
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            return list(q_ns), list(-lam_ps)

    class Raises(Naive):
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            if self.calls > 100:
                raise RuntimeError("my bug")
            self.calls += 1
            return q_ns, -lam_ps

    class WrongShape(Naive):
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            return q_ns[:3], -lam_ps

    class Keeps(Naive):
        """Stores its inputs: they must not change under it."""
        def reset(self):
            self.kept = []
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            self.kept.append((q_ns, lam_ps, ns_terms.M))
            return q_ns, -lam_ps

    class NoStep:
        def __init__(self, scenario):
            pass
        def reset(self):
            pass

    class BadInit(Naive):
        def __init__(self, scenario):
            raise KeyError("no such field")
''')


@pytest.fixture
def plugin(tmp_path):
    path = tmp_path / "my_coordinators.py"
    path.write_text(PLUGIN)
    return path


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "bench", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_every_configured_kind_has_a_builder():
    assert set(COORDINATOR_KINDS) == set(coordinators.BUILDERS)


def test_a_plugin_from_the_cli_gets_the_metrics_of_a_builtin(plugin, tmp_path):
    sets = [a for s in SHORT for a in ("--set", s)]
    mine = _cli("run", "ideal", *sets, "--set", f"controller.kind={plugin}:Naive", "--quiet",
                "--out", str(tmp_path / "mine"), cwd=tmp_path)
    builtin = _cli("run", "ideal", *sets, "--quiet", "--out", str(tmp_path / "builtin"),
                   cwd=tmp_path)
    assert builtin.returncode == 0, builtin.stderr
    assert mine.returncode in (0, 1), mine.stderr          # naive may abort, never crash
    a = json.loads((tmp_path / "mine" / "metrics.json").read_text())
    b = json.loads((tmp_path / "builtin" / "metrics.json").read_text())
    assert set(a) == set(b)
    assert a["scenario"]["controller"]["kind"] == f"{plugin}:Naive"


def test_a_plugin_object_through_the_public_call_and_copies_of_its_inputs(plugin):
    spec = f"{plugin}:Keeps"
    scenario = scenarios.load("ideal", SHORT + [f"controller.kind={spec}"])
    coordinator = coordinators.make_coordinator(scenario)
    metrics = runner.execute(scenario, coordinator=coordinator)
    # measured: completed, one kept input per step (614 in 0.3 s)
    assert metrics["status"] == "completed", metrics["status"]
    kept = coordinator.kept
    assert len(kept) == scenario.steps
    q_first, q_later = kept[0][0], kept[-1][0]
    # Stored inputs are copies: the first one is still the NS pose at rest, later ones moved.
    assert np.all(q_first == 0.0) and np.any(q_later != 0.0)
    assert kept[0][2] is not kept[1][2]


def test_lists_are_accepted_as_commands(plugin):
    scenario = scenarios.load("ideal", SHORT + [f"controller.kind={plugin}:Lists"])
    naive = scenarios.load("ideal", SHORT + [f"controller.kind={plugin}:Naive"])
    a, b = runner.execute(scenario), runner.execute(naive)
    assert a["status"] == b["status"] and a["J2"] == b["J2"]


@pytest.mark.parametrize("cls, words", [
    ("Raises", "Raises.step raised RuntimeError: my bug"),
    ("WrongShape", "u_ps of shape (3,), expected (6,)"),
])
def test_a_plugin_that_fails_in_step_aborts_with_its_results(plugin, tmp_path, cls, words):
    out = tmp_path / "run"
    proc = _cli("run", "ideal", *[a for s in SHORT for a in ("--set", s)], "--set",
                f"controller.kind={plugin}:{cls}", "--quiet", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    status = json.loads((out / "metrics.json").read_text())["status"]
    assert status.startswith("aborted: divergence controller error") and words in status, status
    assert (out / "timeseries.npz").is_file()


@pytest.mark.parametrize("kind, words", [
    ("{dir}/missing.py:Naive", "does not exist"),
    ("{plugin}:Absent", "has no attribute 'Absent'"),
    ("{plugin}:NoStep", "has no step() method"),
    ("{plugin}:BadInit", "BadInit(scenario) raised KeyError"),
    ("no_such_package_xyz.mod:Naive", "cannot import plug-in module"),
    ("{plugin}:", "a plug-in is"),
    ("fancy", "must be one of regulation"),
])
def test_bad_plugins_exit_2_with_one_line(plugin, tmp_path, kind, words):
    kind = kind.format(dir=tmp_path, plugin=plugin)
    proc = _cli("run", "ideal", "--set", f"controller.kind={kind}", "--quiet", "--out",
                str(tmp_path / "run"), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "controller.kind" in lines[0] and words in lines[0], lines


def test_make_coordinator_names_the_key_for_a_missing_class(plugin):
    scenario = scenarios.load("ideal", [f"controller.kind={plugin}:Absent"])
    with pytest.raises(ConfigError, match="controller.kind"):
        coordinators.make_coordinator(scenario)


def test_run_info_carries_the_known_load_and_the_delays():
    scenario = scenarios.load("mujoco", ["run.duration=3"])
    info = coordinators.run_info(scenario)
    assert info.load.shape == (scenario.steps + 1, 3) and not info.load.flags.writeable
    peak = int(np.argmax(info.load[:, 0]))
    # Source: the pulse of eq. (5), f_x = 300 Gamma(t), centred at 2 s.
    # abs=0: the default absolute 1e-12 N dominated rel 1e-15 (3e-13 N)
    assert peak == round(2.0 / info.dt)
    assert info.load[peak, 0] == pytest.approx(300.0, rel=1e-15, abs=0)  # measured: 0
    assert info.delay_steps == (103, 97, 92, 84, 89, 90)     # paper Table 4
