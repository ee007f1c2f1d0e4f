"""Plug-in coordinators that misbehave, through the real command line (issue 26).

A plug-in is the user's own code, loaded from a file; whatever it does, the bench ends and
keeps what was measured: exit 1 with metrics.json and timeseries.npz written and loadable
(an error while running), exit 2 in one line naming ``controller.kind`` (an error while
loading), never a traceback, never a run that "completes" because the plug-in called
``sys.exit``. Cases that need a process of their own (``sys.exit``, ``os.fork``, threads
left running, a sweep whose cases crash) run the CLI in a subprocess; the others call
``bench.app.cli.main`` in this process, as the property tests do.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bench.analysis import results
from bench.app.cli import main

ROOT = Path(__file__).resolve().parents[1]
#: A short ideal-plant run (205 control steps) with the pulse inside it.
RUN = ["run", "ideal", "--quiet", "--set", "run.duration=0.1", "--set", "ns.pulse_center=0.05",
       "--set", "ns.pulse_width=0.02"]

PLUGINS = textwrap.dedent('''
    import os, sys, threading, time
    import numpy as np
    from controllers.base import CoordinatorBase

    class Naive:
        def __init__(self, scenario):
            pass
        def reset(self):
            self.k = 0
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            self.k += 1
            return q_ns.copy(), -lam_ps

    class NaiveBase(CoordinatorBase):
        """The same coordinator, derived from the bench's own base class."""
        def __init__(self, scenario):
            self.k = 0
        def reset(self):
            self.k = 0
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            self.k += 1
            return q_ns.copy(), -lam_ps

    class BaseRaises(NaiveBase):
        def step(self, *a):
            if self.k > 20:
                raise RuntimeError("my bug")
            return super().step(*a)

    class BaseLists(NaiveBase):
        def step(self, *a):
            u_ps, u_ns = super().step(*a)
            return list(u_ps), list(u_ns)

    class BadArray:
        def __array__(self, *a, **k):
            raise RuntimeError("no array")

    class ArrayRaises(Naive):
        def step(self, *a):
            return BadArray(), -a[2]

    class BadList(list):
        def __getitem__(self, i):
            raise RuntimeError("no item")

    class ListRaises(Naive):
        def step(self, *a):
            return BadList([a[3], -a[2]])

    class BadStr(Exception):
        def __str__(self):
            raise RuntimeError("no str")

    class StrRaises(Naive):
        def step(self, *a):
            raise BadStr()

    class StatusRaises(Naive):
        @property
        def last_status(self):
            raise RuntimeError("no status")

    class FailuresRaises(Naive):
        @property
        def solver_failures(self):
            raise RuntimeError("no count")

    class ExitStep(Naive):
        def step(self, *a):
            if self.k > 20:
                sys.exit(0)
            return super().step(*a)

    class ExitInit(Naive):
        def __init__(self, scenario):
            sys.exit(0)

    class Sleeps(Naive):
        def step(self, *a):
            if self.k > 20:
                time.sleep(3600)
            return super().step(*a)

    class Spins(Naive):
        """Hangs in Python and swallows every Exception."""
        def step(self, *a):
            if self.k > 20:
                while True:
                    try:
                        time.sleep(0.01)
                    except Exception:
                        pass
            return super().step(*a)

    class Writes(NaiveBase):
        """Writes into the arrays it is handed: the run must not notice."""
        def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
            out = super().step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G)
            for a in (q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, G, *ns_terms):
                a[...] = 1e3
            return out

    class Forks(Naive):
        def step(self, *a):
            if self.k == 5:
                os.fork()   # the child returns into the bench
            return super().step(*a)

    class Thread(Naive):
        """Leaves a non-daemon thread that never ends."""
        def __init__(self, scenario):
            threading.Thread(target=time.sleep, args=(3600,), name="forever").start()

    class ThreadRaises(Naive):
        def __init__(self, scenario):
            def boom():
                raise ValueError("thread bug")
            threading.Thread(target=boom, name="boom").start()

    class DiagObjects(Naive):
        def diagnostics(self, steps):
            return ({"none": [None] * steps, "dicts": [{"a": 1}] * steps,
                     "good": np.arange(steps, dtype=float), "short": np.zeros(3)},
                    {"set": {1, 2}, "object": object(), "huge": 10 ** 5000, "fine": [1, 2.5]})

    class DiagRaises(Naive):
        def diagnostics(self, steps):
            raise SystemExit(3)

    class OsExit(Naive):
        def step(self, *a):
            os._exit(3)

    class Segfault(Naive):
        def step(self, *a):
            import ctypes
            ctypes.string_at(0)
''')


@pytest.fixture
def plugin(tmp_path) -> str:
    path = tmp_path / "hostile.py"
    path.write_text(PLUGINS)
    return str(path)


def _cli(argv: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """The CLI in a process of its own; ``timeout`` only guards against a hang."""
    return subprocess.run([sys.executable, "-m", "bench", *argv], capture_output=True,
                          text=True, cwd=ROOT, timeout=timeout,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))


def _aborted_with_results(out: Path, words: str) -> results.RunResult:
    run = results.load(out)  # whole and loadable (digests checked)
    assert run.status.startswith("aborted: divergence controller error"), run.status
    assert words in run.status, run.status
    assert len(run["t"]) == len(run["q_ns"])
    return run


HOSTILE_STEPS = [  # (class, what the status must say); each gave a traceback before
    ("BaseRaises", "BaseRaises.step raised RuntimeError: my bug"),
    ("ArrayRaises", "u_ps that is not numeric (BadArray: RuntimeError: no array)"),
    ("ListRaises", "ListRaises.step returned a BadList that cannot be read: RuntimeError: no item"),
    ("StrRaises", "StrRaises.step raised BadStr"),
    ("StatusRaises", "StatusRaises.last_status raised RuntimeError: no status"),
    ("FailuresRaises", "FailuresRaises.solver_failures raised RuntimeError: no count"),
]


@pytest.mark.parametrize("cls, words", HOSTILE_STEPS, ids=[c for c, _ in HOSTILE_STEPS])
def test_a_hostile_step_aborts_with_its_results_written(plugin, tmp_path, capsys, cls, words):
    out = tmp_path / "out"
    code = main([*RUN, "--set", f"controller.kind={plugin}:{cls}", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "Traceback" not in err
    _aborted_with_results(out, words)


def test_a_coordinator_base_subclass_is_wrapped_like_any_plugin(plugin, tmp_path, capsys):
    """Lists as commands work, and inputs are copies: a subclass of CoordinatorBase that
    writes into everything it is handed gives the run of one that does not, bit for bit."""
    runs = {}
    for cls in ("NaiveBase", "BaseLists", "Writes"):
        out = tmp_path / cls
        code = main([*RUN, "--set", f"controller.kind={plugin}:{cls}", "--out", str(out)])
        assert code in (0, 1), capsys.readouterr().err   # naive may trip, never crash
        runs[cls] = results.load(out)
    base = runs["NaiveBase"]
    assert len(base["t"]) > 100
    for cls in ("BaseLists", "Writes"):
        assert runs[cls].status == base.status
        for key in ("q_ns", "q_ps", "u_ps", "u_ns", "lam_ps"):
            np.testing.assert_array_equal(runs[cls][key], base[key], err_msg=f"{cls} {key}")


@pytest.mark.parametrize("cls", ["Sleeps", "Spins"])
def test_a_step_over_its_budget_aborts_with_its_results(plugin, tmp_path, capsys, cls):
    out = tmp_path / "out"
    code = main([*RUN, "--set", f"controller.kind={plugin}:{cls}", "--set",
                 "controller.plugin_step_budget=0.2", "--out", str(out)])
    assert code == 1, capsys.readouterr().err
    run = _aborted_with_results(out, f"{cls}.step took longer than its budget of 0.2 s "
                                     "(controller.plugin_step_budget)")
    assert len(run["t"]) == 21  # the 21 steps before the hang (rows 0..20)


def test_diagnostics_keep_what_can_be_saved_and_name_what_was_dropped(plugin, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*RUN, "--set", f"controller.kind={plugin}:DiagObjects", "--out",
                 str(out)]) in (0, 1), capsys.readouterr().err
    run = results.load(out)
    assert sorted(k for k in run.arrays if k.startswith("coordinator_")) == ["coordinator_good"]
    np.testing.assert_array_equal(run["coordinator_good"], np.arange(len(run["t"])))
    summary = run.metrics["coordinator"]
    assert summary["fine"] == [1, 2.5]
    assert set(summary["dropped"]["series"]) == {"none", "dicts", "short"}
    assert set(summary["dropped"]["summary"]) == {"set", "object", "huge"}
    assert "dtype object" in summary["dropped"]["series"]["none"]
    out = tmp_path / "raises"
    assert main([*RUN, "--set", f"controller.kind={plugin}:DiagRaises", "--out",
                 str(out)]) in (0, 1)
    assert "DiagRaises.diagnostics raised SystemExit(3)" in results.load(out).metrics[
        "coordinator"]["error"]


def test_sys_exit_in_step_is_an_error_not_a_completed_run(plugin, tmp_path):
    out = tmp_path / "out"
    proc = _cli([*RUN, "--set", f"controller.kind={plugin}:ExitStep", "--out", str(out)], tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    run = _aborted_with_results(out, "ExitStep.step raised SystemExit(0)")
    assert len(run["t"]) == 21


@pytest.mark.parametrize("where", ["import", "init"])
def test_sys_exit_while_loading_exits_2_naming_controller_kind(plugin, tmp_path, where):
    if where == "import":
        path = tmp_path / "exits.py"
        path.write_text("import sys\nsys.exit(0)\nclass X:\n    pass\n")
        kind, words = f"{path}:X", "raised SystemExit(0)"
    else:
        kind, words = f"{plugin}:ExitInit", "ExitInit(scenario) raised SystemExit(0)"
    out = tmp_path / "out"
    proc = _cli([*RUN, "--set", f"controller.kind={kind}", "--out", str(out)], tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rtht: error: controller.kind: "), lines
    assert words in lines[0]
    assert not out.exists()


def test_a_fork_in_step_does_not_run_the_bench_twice(plugin, tmp_path):
    out = tmp_path / "out"
    proc = _cli([*RUN, "--set", f"controller.kind={plugin}:Forks", "--out", str(out)], tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr
    run = results.load(out)
    assert run.metrics["stages"]["truth"] == "completed", run.metrics["stages"]
    assert proc.stdout.count("results in") == 1   # one process reported, not two


def test_a_thread_left_running_does_not_keep_the_process_alive(plugin, tmp_path):
    out = tmp_path / "out"
    proc = _cli([*RUN, "--set", f"controller.kind={plugin}:Thread", "--out", str(out)], tmp_path,
                timeout=300)  # a guard: the thread sleeps for an hour
    assert proc.returncode in (0, 1), proc.stderr
    assert "thread(s) left running by user code (forever)" in proc.stderr
    assert len(results.load(out)["t"]) == 205


def test_a_thread_that_raises_is_one_line_not_a_traceback(plugin, tmp_path):
    out = tmp_path / "out"
    proc = _cli([*RUN, "--set", f"controller.kind={plugin}:ThreadRaises", "--out", str(out)],
                tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr
    assert "rtht: warning: thread 'boom' raised ValueError: thread bug" in proc.stderr
    results.load(out)


def test_a_sweep_records_each_misbehaving_case_and_finishes_the_others(plugin, tmp_path):
    """sys.exit, os._exit, a segfault and a hang in one case each: those cases are recorded
    failed or aborted with the reason, the good case completes, the summary is written."""
    kinds = ["naive", *(f"{plugin}:{c}" for c in ("ExitStep", "OsExit", "Segfault", "Sleeps"))]
    path = tmp_path / "bad.toml"
    path.write_text('[sweep]\nname = "bad"\nbase = "ideal"\n[sweep.set]\n"run.duration" = 0.1\n'
                    '"controller.plugin_step_budget" = 0.5\n[sweep.grid]\n'
                    f'"controller.kind" = {json.dumps(kinds)}\n')
    out = tmp_path / "out"
    proc = _cli(["sweep", str(path), "--quiet", "--out", str(out)], tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    import csv

    with open(out / "summary.csv") as handle:
        rows = {row["controller.kind"].rpartition(":")[2]: row["status"]
                for row in csv.DictReader(handle)}
    assert rows["naive"] == "completed", rows
    assert "ExitStep.step raised SystemExit(0)" in rows["ExitStep"]
    assert rows["OsExit"] == rows["Segfault"] == "failed: the worker process died"
    assert "Sleeps.step took longer than its budget of 0.5 s" in rows["Sleeps"]
