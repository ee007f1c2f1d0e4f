"""Hostile input and hostile events, through the real pipeline (no stubbed runner):

- inputs of every kind that once crashed, hung or exhausted memory exit 2 with one line
  naming the field or file, before any simulation and without creating the output folder;
- a failure after the loop (truth, scoring, plots) keeps the loop's results, records the
  failure in ``status`` / ``stages`` and exits 1;
- an output folder is locked while written and swapped in whole, so a second writer is
  refused and a failed rewrite leaves the old run intact;
- ``bench.analysis.results.load`` names what is wrong with a corrupt or mixed folder;
- SIGINT, SIGTERM and SIGHUP stop a run and its results are written (tests at the end).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from bench import limits, scenarios
from bench.analysis import results
from bench.app import outdir, runner, truth
from bench.app.cli import main
from bench.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
BIG = "1" + "0" * 400
SHORT = ["--set", "run.duration=0.05"]


def _refused(capsys, argv, key: str, out: Path | None = None) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("rtht: error: "), err
    assert key in lines[0], lines[0]
    if out is not None:
        assert not out.exists()
    return lines[0]


BAD_RUNS = [  # (argv after "run", the key or file named); each crashed or hung before
    (["--set", f"ns.mass={BIG}"], "ns.mass"),
    (["--set", f"controller.horizon={BIG}"], "controller.horizon"),
    (["--set", "run.seed=1" + "0" * 5000], "run.seed"),          # over Python's 4300 digits
    (["--set", f"interlocks.growth_windows={BIG}"], "interlocks.growth_windows"),
    (["--set", "transfer.delay_steps=[1, 2, 3, 4, 5, 1" + "0" * 30 + "]"], "transfer.delay_steps[5]"),
    (["--set", "sensors.filter_ripple=1e300"], "sensors.filter_ripple"),
    (["--set", "sensors.filter_attenuation=1e300"], "sensors.filter_attenuation"),
    (["--set", "sensors.filter_attenuation=149"], "sensors.filter_attenuation"),  # order > 16
    (["--set", "sensors.filter_ripple=5", "--set", "sensors.filter_attenuation=4"],
     "sensors.filter_attenuation"),                               # attenuation below ripple
    (["--set", "sensors.filter_pass=1e-300"], "sensors.filter_pass"),
    (["--set", "hexapod.timestep=1e-300"], "hexapod.timestep"),
    (["--set", "ns.pulse_center=1e200"], "ns.pulse_center"),
    (["--set", "ns.pulse_center=5000"], "ns.pulse_center"),
    (["--set", "ns.pulse_width=1e-300"], "ns.pulse_width"),
    (["ideal", "--set", "cords.stiffness=1e300"], "cords.stiffness"),
    (["ideal", "--set", "cords.stiffness=1e9"], "cords.stiffness"),   # omega DT = 1.3
    (["ideal", "--set", "controller.horizon=200", "--set", "run.duration=1"],
     "controller.horizon"),                                        # cost estimate
    (["--set", "run.duration=3600"], "run.duration"),             # log size estimate
    (["/dev/zero"], "/dev/zero"),
    (["--out", "/etc/passwd/x"], "--out"),
    (["--out", "/tmp/" + "a" * 300], "--out"),
]


@pytest.mark.parametrize("argv, key", BAD_RUNS)
def test_hostile_run_inputs_exit_2_in_one_line_before_anything_runs(capsys, tmp_path, argv, key):
    out = tmp_path / "out"
    extra = [] if "--out" in argv else ["--out", str(out)]
    line = _refused(capsys, ["run", *SHORT, *argv, *extra], key, out)
    assert len(line) < 400
    assert [p for p in tmp_path.iterdir()] == []  # nothing staged, locked or created


def test_special_files_and_deep_chains_are_refused(capsys, tmp_path):
    out = tmp_path / "out"
    (tmp_path / "urandom.toml").write_text('base = "/dev/urandom"\n')
    _refused(capsys, ["run", str(tmp_path / "urandom.toml"), "--out", str(out)], "/dev/urandom")
    os.mkfifo(tmp_path / "fifo.toml")
    _refused(capsys, ["run", str(tmp_path / "fifo.toml"), "--out", str(out)], "fifo.toml")
    (tmp_path / "big.toml").write_text("#" * (limits.MAX_FILE_BYTES + 1))
    _refused(capsys, ["run", str(tmp_path / "big.toml"), "--out", str(out)], "big.toml")
    (tmp_path / "c0.toml").write_text('base = "reference"\n')
    for i in range(1, 200):
        (tmp_path / f"c{i}.toml").write_text(f'base = "c{i - 1}.toml"\n')
    _refused(capsys, ["run", str(tmp_path / "c199.toml"), "--out", str(out)], "base")
    # A chain at the stated depth resolves.
    assert scenarios.load(str(tmp_path / f"c{limits.MAX_BASE_DEPTH - 1}.toml")).run.plant == \
        "reference"


def test_hostile_sweeps_are_refused_before_any_case(capsys, tmp_path, monkeypatch):
    out = tmp_path / "out"
    path = tmp_path / "s.toml"
    path.write_text('[sweep]\nbase = "ideal"\nkind = "monte_carlo"\nsamples = 2\n'
                    '[sweep.uniform]\n"ns.mass" = [-1.7e308, 1.7e308]\n')
    _refused(capsys, ["sweep", str(path), "--out", str(out)], "ns.mass")
    grid = ", ".join(str(v) for v in range(1000))
    path.write_text('[sweep]\nbase = "ideal"\n[sweep.grid]\n'
                    f'"run.seed" = [{grid}]\n"ns.mass" = [{grid}]\n"cords.stiffness" = [{grid}]\n')
    from bench.app import sweeps

    def never(*args):
        raise AssertionError("the grid was enumerated")

    monkeypatch.setattr(sweeps.spec.itertools, "product", never)   # refused from the list lengths
    line = _refused(capsys, ["sweep", str(path), "--out", str(out)], "sweep.grid")
    assert "1e+09 cases" in line
    monkeypatch.undo()
    _refused(capsys, ["sweep", "paper-table3", "--scheduler", "not a url", "--out", str(out)],
             "--scheduler")
    path.write_text(f'[sweep]\nbase = "ideal"\nkind = "monte_carlo"\nsamples = {BIG}\n'
                    '[sweep.uniform]\n"ns.mass" = [500.0, 600.0]\n')
    _refused(capsys, ["sweep", str(path), "--out", str(out)], "sweep.samples")


def test_cost_limits_state_their_estimate_and_yield_to_allow_large():
    long = scenarios.load("mujoco", ["run.duration=3600"])
    with pytest.raises(ConfigError, match="4500 MiB"):
        limits.check_cost(long)
    limits.check_cost(long, allow_large=True)
    # The estimate: 80 float64 columns per step (bench/limits.py), 3600 s x 2048 steps/s.
    assert limits.log_bytes(long.steps) == 3600 * 2048 * 80 * 8
    assert limits.step_cost_s(5) < 1e-4 < limits.MAX_STEP_COST_S < limits.step_cost_s(200)
    limits.check_cost(scenarios.load("ideal"))  # the defaults pass


def test_chebyshev_order_matches_scipy():
    """The closed-form order used to refuse a filter agrees with scipy.signal.cheb2ord."""
    from scipy import signal as sp

    for spec in ((20, 30, 1, 40), (20, 30, 1, 120), (5, 40, 0.5, 60), (100, 110, 3, 80)):
        order, _ = sp.cheb2ord(spec[0], spec[1], spec[2], spec[3], fs=2048)
        assert int(np.ceil(limits.chebyshev_order(*spec, 2048) - 1e-9)) == order


def test_the_file_size_limit_is_checked_before_the_run(tmp_path):
    out = tmp_path / "out"
    code = subprocess.run(
        ["bash", "-c", f"ulimit -f 500; exec {sys.executable} -m bench run --out {out}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert code.returncode == 2, code.stderr
    assert "ulimit -f" in code.stderr and len(code.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_full_filesystem_is_found_up_front(tmp_path, monkeypatch):
    class Full:
        f_bavail, f_frsize = 10, 4096

    monkeypatch.setattr(limits.os, "statvfs", lambda path: Full())
    with pytest.raises(ConfigError, match="MiB free"):
        outdir.OutputFolder(tmp_path / "out", need=1 << 20)
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(
        outdir.LOCK_PREFIX)) == []


def test_an_unwritable_parent_is_refused_up_front(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(outdir.tempfile, "mkdtemp", refuse)
    with pytest.raises(ConfigError, match="Permission denied"):
        outdir.OutputFolder(tmp_path / "out")


# -- failures after the loop ----------------------------------------------------------------

IDEAL = ["ideal", "--set", "run.duration=0.1", "--quiet"]


def test_a_failing_truth_keeps_the_loop_results_and_exits_1(tmp_path, monkeypatch, capsys):
    def boom(scenario, steps=None):
        raise OverflowError("math range error")

    monkeypatch.setattr(truth, "truth_of", boom)  # what runner.cached_truth calls
    out = tmp_path / "out"
    assert main(["run", *IDEAL, "--out", str(out)]) == 1
    run = results.load(out)
    assert run.status == "failed after the loop: truth simulation OverflowError: math range error"
    assert run.metrics["stages"]["truth"].startswith("failed: OverflowError")
    assert run.metrics["stages"]["scoring"] == "completed"
    assert run["q_ns"].shape == (205, 6) and "q_ref" not in run.arrays
    assert run.metrics["reference_error"]["overall"] is None
    assert run.metrics["J2"]["overall"] is not None
    assert "failed after the loop" in capsys.readouterr().out


def test_failing_scoring_and_plots_keep_the_loop_results(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise ValueError("bad scores")

    monkeypatch.setattr(runner, "score", boom)
    out = tmp_path / "a"
    assert main(["run", *IDEAL, "--out", str(out)]) == 1
    run = results.load(out)
    assert run.status.startswith("failed after the loop: scoring ValueError")
    assert run["q_ns"].shape == (205, 6)
    monkeypatch.undo()
    from bench.app import plots

    monkeypatch.setattr(plots, "plot_figure", boom)   # every figure, in either process
    out = tmp_path / "b"
    assert main(["run", *IDEAL, "--out", str(out)]) == 1
    run = results.load(out)
    first = plots.RUN_FIGURES[0]
    assert run.status == f"failed after the loop: plots failed: {first}.png: ValueError: bad scores"
    assert run.metrics["J2"]["overall"] is not None


# -- locking and atomic rewrites --------------------------------------------------------------

def test_a_second_writer_is_refused_naming_the_holder(tmp_path, capsys):
    out = tmp_path / "out"
    with outdir.OutputFolder(out):
        line = _refused(capsys, ["run", *IDEAL, "--out", str(out), "--force"], "--out")
        assert f"pid {os.getpid()}" in line
        _refused(capsys, ["sweep", "paper-table3", "--out", str(out), "--force"], "--out")
    # Released: the folder can be written again.
    assert main(["run", *IDEAL, "--out", str(out)]) == 0


def test_a_failed_rewrite_leaves_the_old_run_whole(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    assert main(["run", *IDEAL, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = runner.execute

    def half(scenario, out_dir=None, **kwargs):
        Path(out_dir, "timeseries.npz").write_bytes(b"partial")
        raise OSError(27, "File too large")

    monkeypatch.setattr(runner, "execute", half)
    assert main(["run", *IDEAL, "--set", "run.seed=7", "--out", str(out), "--force"]) == 1
    assert capsys.readouterr().err.strip() == "rtht: error: output: File too large"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert results.load(out).scenario["run"]["seed"] == 0
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".rtht-stage")] == []
    monkeypatch.setattr(runner, "execute", real)
    assert main(["run", *IDEAL, "--set", "run.seed=7", "--out", str(out), "--force"]) == 0
    assert results.load(out).scenario["run"]["seed"] == 7
    assert not (out / "stale.txt").exists()


def test_a_rewrite_replaces_the_whole_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "stale.txt").write_text("from an older run")
    with outdir.OutputFolder(out, force=True) as folder:
        (folder.stage / "new.txt").write_text("new")
        assert (out / "stale.txt").exists()  # untouched until the commit
        folder.commit()
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]


# -- load() of corrupt and mixed folders -------------------------------------------------------

def _run_dir(path: Path, seed: int) -> Path:
    t = np.arange(4) / 2048
    results.write_run(path, {"status": "completed", "scenario": {"run": {"seed": seed}}},
                      {"t": t, "q_ns": np.full((4, 6), seed, float)})
    return path


@pytest.mark.parametrize("damage, words", [
    (lambda d: (d / "metrics.json").write_text("{not json"), "not a readable JSON"),
    (lambda d: (d / "metrics.json").write_text("[1, 2]"), "no status"),
    (lambda d: (d / "metrics.json").write_bytes(b"\xff\xfe"), "not a readable JSON"),
    (lambda d: (d / "timeseries.npz").write_bytes((d / "timeseries.npz").read_bytes()[:100]),
     "is not the one"),
    (lambda d: (d / "timeseries.npz").unlink(), "missing"),
])
def test_load_names_what_is_wrong_in_one_line(tmp_path, damage, words):
    path = _run_dir(tmp_path / "run", 0)
    damage(path)
    with pytest.raises(results.ResultsCorrupt) as info:
        results.load(path)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_load_never_returns_parts_of_two_runs(tmp_path):
    a, b = _run_dir(tmp_path / "a", 1), _run_dir(tmp_path / "b", 2)
    shutil.copy(b / "timeseries.npz", a / "timeseries.npz")
    with pytest.raises(results.ResultsCorrupt, match="mixed"):
        results.load(a)
    # A legacy folder (no file digests) with an unreadable series is named too.
    metrics = json.loads((b / "metrics.json").read_text())
    metrics.pop("files")
    (b / "metrics.json").write_text(json.dumps(metrics))
    (b / "timeseries.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(results.ResultsCorrupt, match="not a readable series file"):
        results.load(b)


# -- signals ------------------------------------------------------------------------------------

def _start(argv: list[str], out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # A session of its own: a signal to its process group (a Ctrl-C) does not reach pytest.
    return subprocess.Popen([sys.executable, "-m", "bench", *argv, "--out", str(out)],
                            cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)


def _wait_for_loop(proc: subprocess.Popen) -> None:
    """Block until the run printed its first progress line (the loop is running)."""
    for line in proc.stderr:
        if "real time" in line:
            return
    raise AssertionError(f"the run ended before its loop: {proc.wait()}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_each_signal_stops_a_run_and_its_results_are_written(tmp_path, sig):
    out = tmp_path / "out"
    proc = _start(["run", "ideal", "--set", "run.duration=60"], out)
    _wait_for_loop(proc)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    run = results.load(out)
    assert run.status.startswith("aborted: interrupted by the user at t = ")
    assert run.metrics["stages"]["truth"] == "skipped (interrupted)"
    assert 2000 <= len(run["t"]) < 60 * 2048  # stopped within the first seconds
    assert "Traceback" not in stderr


def test_a_burst_of_signals_while_writing_does_not_lose_the_results(tmp_path):
    out = tmp_path / "out"
    proc = _start(["run", "ideal", "--set", "run.duration=60"], out)
    _wait_for_loop(proc)
    proc.send_signal(signal.SIGINT)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP) * 3:
        time.sleep(0.05)
        if proc.poll() is None:
            proc.send_signal(sig)
    proc.communicate(timeout=120)
    assert proc.returncode == 1
    run = results.load(out)  # whole and consistent (digest checked)
    assert run.status.startswith("aborted: interrupted")
    assert len(run["t"]) == len(run["q_ns"]) > 0
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".rtht-stage")] == []


# -- sweeps: signals and orphans ------------------------------------------------------------------

def _children(pid: int) -> list[int]:
    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in found.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _long_sweep(tmp_path: Path) -> subprocess.Popen:
    path = tmp_path / "long.toml"
    path.write_text('[sweep]\nbase = "ideal"\n[sweep.set]\n"run.duration" = 60.0\n'
                    '[sweep.grid]\n"run.seed" = [1, 2, 3, 4, 5]\n')
    proc = _start(["sweep", str(path), "--workers", "2"], tmp_path / "out")
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:  # both workers have started a case
        cases = list(tmp_path.glob(".rtht-stage-*/cases/*"))
        if len(cases) >= 2:
            break
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    time.sleep(3.0)  # into the loops (a case stopped before its loop is recorded as such)
    return proc


@pytest.mark.slow
@pytest.mark.parametrize("sig, group", [(signal.SIGTERM, False), (signal.SIGINT, True)],
                         ids=["SIGTERM to the parent", "Ctrl-C to the process group"])
def test_a_signal_stops_a_sweep_and_records_each_case_as_it_ended(tmp_path, sig, group):
    proc = _long_sweep(tmp_path)
    workers = [p for p in _children(proc.pid)]
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    import csv

    with open(tmp_path / "out" / "summary.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["id"] for row in rows] == ["000", "001", "002", "003", "004"]
    ended = [row for row in rows if row["status"].startswith("aborted: interrupted")]
    assert len(ended) >= 2, rows  # the two running when the signal came
    for row in rows:  # each case as it truly ended
        folder = tmp_path / "out" / "cases" / row["id"]
        if (folder / "metrics.json").exists():
            assert results.load(folder).status == row["status"]
            assert row["status"].startswith("aborted: interrupted")
        else:
            assert row["status"] in ("failed: not run (the sweep was interrupted)",
                                     "aborted: interrupted, its worker was stopped"), row
    time.sleep(1.0)
    assert [p for p in workers if _alive(p)] == []


def test_no_worker_survives_a_sigkilled_sweep(tmp_path):
    proc = _long_sweep(tmp_path)
    children = _children(proc.pid)
    assert len(children) >= 2  # two workers (and the resource tracker)
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(p) for p in children):
        time.sleep(0.2)
    assert [p for p in children if _alive(p)] == []
    proc.stdout.close()
    proc.stderr.close()


def test_only_one_signal_of_a_burst_raises():
    """The first signal outside a deferred span raises KeyboardInterrupt; every later one, and
    one inside a span, is only counted (a burst cannot cut the clean-up after the first)."""
    from bench.app.signals import Interrupts

    raised = 0
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    with Interrupts() as interrupts:
        for deferred, sig in ((True, signal.SIGTERM), (False, signal.SIGINT),
                              (False, signal.SIGINT), (False, signal.SIGTERM),
                              (False, signal.SIGHUP)):
            try:
                if deferred:
                    with interrupts.deferred():
                        os.kill(os.getpid(), sig)
                        time.sleep(0.01)          # delivered here, inside the span
                else:
                    os.kill(os.getpid(), sig)
                    time.sleep(0.01)
            except KeyboardInterrupt:
                raised += 1
    for sig, handler in before.items():   # the handler leaves them ignored after an interrupt
        signal.signal(sig, handler)
    assert raised == 1
    assert interrupts.names == ["SIGTERM", "SIGINT", "SIGINT", "SIGTERM", "SIGHUP"]


# -- issue 26: hostile load files ---------------------------------------------------------------

def _npy_header(shape: tuple, descr: str = "<f8") -> bytes:
    """A version 1.0 .npy header for ``shape`` (numpy's format, without the data)."""
    text = "{'descr': '%s', 'fortran_order': False, 'shape': %r, }" % (descr, shape)
    text += " " * (118 - len(text)) + "\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text.encode()


def _zip_bomb(path: Path) -> None:
    """An npz whose arrays claim their true shapes but inflate past MAX_LOAD_BYTES (about
    100 kB on disk, 80 MiB inflated)."""
    import zipfile

    rows = (80 << 20) // 16
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key, shape in (("t", (rows,)), ("force", (rows, 2))):
            with archive.open(f"{key}.npy", "w", force_zip64=True) as member:
                member.write(_npy_header(shape))
                zeros = bytes(1 << 20)
                for _ in range(int(np.prod(shape)) * 8 >> 20):
                    member.write(zeros)


def _hostile_load_files(folder: Path) -> list[tuple[Path, str]]:
    import zipfile

    np.save(folder / "array.npy", np.zeros((3, 2)))
    (folder / "array.npy").rename(folder / "npy.npz")              # a .npy named .npz
    (folder / "empty.npz").write_bytes(b"")
    (folder / "text.npz").write_text("t, fx, fy\n")
    claims = folder / "claims.npz"                                   # 1e12 elements claimed
    with zipfile.ZipFile(claims, "w") as archive:
        archive.writestr("t.npy", _npy_header((10 ** 12,)) + bytes(64))
        archive.writestr("force.npy", _npy_header((10 ** 12, 2)) + bytes(64))
    objects = folder / "objects.npz"                                 # an object array
    with zipfile.ZipFile(objects, "w") as archive:
        archive.writestr("t.npy", _npy_header((2,), "|O") + bytes(16))
        archive.writestr("force.npy", _npy_header((2, 2)) + bytes(32))
    _zip_bomb(folder / "bomb.npz")
    big = folder / "big.csv"
    with open(big, "wb") as handle:                                  # over the CSV size limit
        handle.truncate(limits.MAX_LOAD_BYTES + 1)
    return [(folder / "npy.npz", "is a single .npy array, not an npz archive"),
            (folder / "empty.npz", "is empty"),
            (folder / "text.npz", "is not an npz archive"),
            (claims, "claims shape (1000000000000,) but holds at most"),
            (objects, "holds object, not numbers"),
            (folder / "bomb.npz", f"array 'force' inflates to "
                                  f"{(80 << 20) + len(_npy_header(((80 << 20) // 16, 2)))} bytes; "
                                  f"at most {limits.MAX_LOAD_BYTES} are read"),
            (big, f"is {limits.MAX_LOAD_BYTES + 1} bytes")]


def test_hostile_load_files_exit_2_naming_ns_load_file(tmp_path, capsys):
    """Each gave a traceback before (TypeError, EOFError, _ArrayMemoryError); sizes come from
    the zip and .npy headers, so nothing is allocated for the bomb or the 1e12 claim."""
    import tracemalloc

    files = tmp_path / "files"
    files.mkdir()
    cases = _hostile_load_files(files)
    tracemalloc.start()  # numpy reports its array allocations to tracemalloc
    try:
        for path, words in cases:
            out = tmp_path / "out"
            line = _refused(capsys, ["run", "ideal", *SHORT, "--set", "ns.load_kind=file",
                                     "--set", f"ns.load_file={path}", "--out", str(out)],
                            "ns.load_file", out)
            assert line.startswith("rtht: error: ns.load_file: ") and words in line, line
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # Neither the bomb's 40 MiB t nor its 80 MiB force was allocated (16 MiB: a margin for
    # the command's own parsing).
    assert peak < 16 << 20, f"{peak / 2**20:.1f} MiB allocated"


def test_a_valid_npz_load_file_still_runs(tmp_path, capsys):
    t = np.linspace(0.0, 0.05, 50)
    np.savez(tmp_path / "load.npz", t=t, force=np.column_stack([100 * t, 0 * t]))
    out = tmp_path / "out"
    assert main(["run", "ideal", *SHORT, "--quiet", "--set", "ns.load_kind=file", "--set",
                 f"ns.load_file={tmp_path / 'load.npz'}", "--out", str(out)]) == 0
    assert results.load(out).status == "completed"


# -- issue 26: output folders --------------------------------------------------------------------

def test_a_sweep_name_cannot_escape_runs_and_force_removes_nothing_outside(tmp_path, capsys,
                                                                          monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    victim = tmp_path / "escaped_sweep"
    victim.mkdir()
    (victim / "user.txt").write_text("a user's file")
    path = tmp_path / "s.toml"
    path.write_text('[sweep]\nname = "x/../../../escaped_sweep"\nbase = "reference"\n'
                    '[sweep.set]\n"run.duration" = 0.05\n[sweep.grid]\n"run.seed" = [1]\n')
    monkeypatch.chdir(work)
    for force in ([], ["--force"]):
        _refused(capsys, ["sweep", str(path), "--quiet", *force], "sweep.name")
    assert sorted(p.name for p in victim.iterdir()) == ["user.txt"]
    assert not (work / "runs").exists()
    # A scenario file named so that its stem is "." cannot make runs/ itself the folder.
    dot = tmp_path / "..toml"
    dot.write_text('base = "reference"\n[run]\nduration = 0.05\n')
    (work / "runs").mkdir()
    (work / "runs" / "keep.txt").write_text("an earlier run")
    _refused(capsys, ["run", str(dot), "--quiet", "--force"], "name")
    assert (work / "runs" / "keep.txt").read_text() == "an earlier run"


def test_a_planted_lock_symlink_is_refused_and_its_target_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    victim = tmp_path / "victim.txt"
    victim.write_text("someone's file")
    lock = outdir._lock_path(out)
    lock.symlink_to(victim)
    line = _refused(capsys, ["run", "reference", *SHORT, "--out", str(out)], "--out", out)
    assert "is a symbolic link" in line and str(lock) in line
    assert victim.read_text() == "someone's file"
    lock.unlink()
    os.link(victim, lock)                                  # a hard link to it: refused too
    line = _refused(capsys, ["run", "reference", *SHORT, "--out", str(out)], "--out", out)
    assert "hard link" in line
    assert victim.read_text() == "someone's file"


def test_out_a_symlink_with_force_writes_where_it_points_and_keeps_the_link(tmp_path, capsys):
    real, link = tmp_path / "real", tmp_path / "link"
    assert main(["run", "reference", *SHORT, "--quiet", "--out", str(real)]) == 0
    link.symlink_to(real)
    assert main(["run", "reference", "--set", "run.duration=0.07", "--quiet", "--out", str(link),
                 "--force"]) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert results.load(link).scenario["run"]["duration"] == 0.07
    assert results.load(real).scenario["run"]["duration"] == 0.07
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    _refused(capsys, ["run", "reference", *SHORT, "--out", str(tmp_path / "dangling")], "--out")


def test_the_working_directory_as_out_is_refused_up_front(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("keep")
    for out in (".", str(tmp_path), ".."):
        line = _refused(capsys, ["run", "reference", *SHORT, "--out", out, "--force"], "--out")
        assert "working directory" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


@pytest.fixture
def mounts(tmp_path):
    """Mount a tmpfs (and a read-only one) under tmp_path; skipped without the privilege."""
    made = []

    def mount(name: str, read_only: bool = False) -> Path:
        point = tmp_path / name
        point.mkdir()
        options = "ro,size=1m" if read_only else "size=16m"
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
        made.append(point)
        return point

    yield mount
    for point in made:
        subprocess.run(["umount", str(point)], capture_output=True)


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_mount_point_or_a_read_only_folder_as_out_exits_2(tmp_path, capsys, mounts, command):
    """Before: exit 1 "Device or resource busy" after the whole run."""
    argv = (["run", "reference", *SHORT] if command == "run" else
            ["sweep", "paper-table3", "--duration", "0.05"])
    volume = mounts("volume")
    for force in ([], ["--force"]):
        line = _refused(capsys, [*argv, "--out", str(volume), *force], "--out")
        assert "is a mount point" in line and str(volume / "run") in line
    assert list(volume.iterdir()) == []
    read_only = mounts("read_only", read_only=True)
    for out in (read_only, read_only / "sub"):
        line = _refused(capsys, [*argv, "--out", str(out)], "--out")
        assert "read-only" in line or "Read-only" in line, line
    if command == "run":  # a folder inside the volume is written as usual
        assert main([*argv, "--quiet", "--out", str(volume / "run")]) == 0
        assert results.load(volume / "run").status == "completed"


# -- issue 26: results ------------------------------------------------------------------------

@pytest.mark.parametrize("text, words", [
    ('{"status": "completed", "J2": {"overall": NaN}}', "NaN is not strict JSON"),
    ('{"status": "completed", "wall_s": Infinity}', "Infinity is not strict JSON"),
    ("[" * 200_000 + "]" * 200_000, "nested too deep"),
    ('{"a": ' * 200_000 + "1" + "}" * 200_000, "nested too deep"),
])
def test_load_refuses_non_strict_or_abysmal_metrics_in_one_line(tmp_path, text, words):
    path = _run_dir(tmp_path / "run", 0)
    (path / "metrics.json").write_text(text)
    with pytest.raises(results.ResultsCorrupt) as info:
        results.load(path)
    message = str(info.value)
    assert words in message and str(path / "metrics.json") in message and "\n" not in message


# -- issue 26: values that pass validation but broke the run ---------------------------------------

def test_a_huge_pulse_train_costs_only_the_pulses_that_reach_the_run(tmp_path, capsys):
    """load_count = 1e6 or 999999999999999 allocated 1.6 GiB to 7 PiB up front before."""
    import tracemalloc

    from bench.ns import loads

    train = ["ns.load_kind=pulse_train", "ns.pulse_center=0.05", "ns.pulse_width=0.01",
             "ns.load_period=0.02", "run.duration=0.1"]
    few = scenarios.load("ideal", [*train, "ns.load_count=10"])
    many = scenarios.load("ideal", [*train, f"ns.load_count={limits.MAX_INT}"])
    t = loads.table_times(few.steps)
    tracemalloc.start()
    try:
        shape_many = loads.shape(many, t)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20, f"{peak / 2**20:.1f} MiB"
    # 10 pulses at 0.05 + 0.02 i cover every pulse that reaches the 0.1 s table: the same
    # load, bit for bit (the others are exactly 0.0 there).
    np.testing.assert_array_equal(shape_many, loads.shape(few, t))
    out = tmp_path / "out"
    assert main(["run", "ideal", "--quiet", *[a for s in train for a in ("--set", s)], "--set",
                 f"ns.load_count={limits.MAX_INT}", "--out", str(out)]) == 0
    assert results.load(out).status == "completed"
    # Many pulses inside the run are refused up front with the estimate.
    line = _refused(capsys, ["run", "ideal", "--set", "run.duration=1", "--set",
                             "ns.load_kind=pulse_train", "--set", "ns.load_period=1e-9", "--set",
                             "ns.load_count=1000000000", "--out", str(tmp_path / "x")],
                    "ns.load_count", tmp_path / "x")
    assert "evaluations of the load table" in line


@pytest.mark.parametrize("sets, key", [
    (["cords.pretension=100"], "interlocks.min_tension"),
    # no weight to carry: the solved pretension is 0, a tension-only cord would hang slack
    (["ns.gravity=0"], "specimen.links[0].pretension"),
    (["ns.mass=1e15"], "interlocks.min_tension"),
])
def test_an_at_rest_trip_is_refused_before_the_truth_child_forks(tmp_path, sets, key):
    """Before: the refusal came after the truth's child was forked: a traceback from the
    child every time, and now and then a deadlock (parent in join(), child on the pipe)."""
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "mujoco", "--set",
                           "run.duration=0.1", *[a for s in sets for a in ("--set", s)],
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)   # a guard against the deadlock
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"rtht: error: {key}: "), lines
    assert not out.exists()


@pytest.mark.parametrize("plant, sets, words", [
    ("reference", ["ns.load_x=1e15", "ns.pulse_center=0.1", "ns.pulse_width=0.05",
                   "run.duration=0.5"], "NS mass matrix is not positive definite"),
    ("twin", ["ns.mass=1e15", "run.duration=2"], "MuJoCo: Nan, Inf or huge value in ctrl"),
])
def test_a_monolithic_simulation_that_fails_writes_its_metrics(tmp_path, capsys, monkeypatch,
                                                               plant, sets, words):
    """Before: exit 1 with no metrics.json (reference), exit 0 "completed" after MuJoCo's
    unstable-simulation warning (twin)."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT here
    out = tmp_path / "out"
    code = main(["run", plant, "--quiet", *[a for s in sets for a in ("--set", s)], "--out",
                 str(out)])
    assert code == 1, capsys.readouterr().err
    run = results.load(out)
    assert run.status.startswith(f"aborted: the {plant} simulation failed: ") and words in \
        run.status, run.status
    assert run.metrics["stages"]["simulation"].startswith("failed: ")


@pytest.mark.parametrize("divisor", [3, 16, 64])
def test_a_timestep_dividing_dt_runs(tmp_path, capsys, divisor):
    """DT/3, DT/16, DT/64 are rounded in the MJCF text: a traceback before."""
    from bench.config import DT

    out = tmp_path / "out"
    code = main(["run", "mujoco", "--quiet", "--set", "run.duration=0.05", "--set",
                 f"hexapod.timestep={DT / divisor!r}", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    run = results.load(out)
    assert run.status == "completed" and len(run["t"]) == 102
    assert run.scenario["hexapod"]["timestep"] == DT / divisor


def test_the_cost_refusal_reads_the_adaptive_horizon(capsys, tmp_path):
    """regulation_adaptive solves controller.adaptive_horizon, not controller.horizon (50 on
    OSQP ran at 122 ms a step before)."""
    line = _refused(capsys, ["run", "mujoco-adaptive", "--set", "controller.adaptive_horizon=50",
                             "--set", "controller.backend=osqp", "--out", str(tmp_path / "o")],
                    "controller.adaptive_horizon", tmp_path / "o")
    assert "ms per control step" in line


# -- issue 26: signals outside rtht run ---------------------------------------------------------

@pytest.mark.parametrize("argv, cue", [
    (["identify", "mujoco"], None),
    (["render", "ideal", "--duration", "1", "--width", "160", "--height", "120"],
     "rendering and encoding"),
], ids=["identify", "render while encoding"])
def test_a_signal_during_identify_or_render_says_nothing_was_written(tmp_path, argv, cue):
    """Before: exit 1 with nothing written, where exit 1 promises results written."""
    out = tmp_path / "out"
    proc = _start(argv, out)
    deadline = time.monotonic() + 240
    if cue is None:  # identify prints nothing before it ends: wait for its staging folder
        while time.monotonic() < deadline and not list(tmp_path.glob(".rtht-stage-*")):
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        time.sleep(1.0)
    else:
        for line in proc.stderr:
            if cue in line:
                break
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == ("rtht: interrupted; nothing was written (an "
                                               "earlier --out folder is unchanged)")
    assert not out.exists()


def test_ctrl_c_during_the_imports_of_python_m_bench_is_one_line(tmp_path):
    """A KeyboardInterrupt while ``python -m bench`` imports the CLI (before its handler is
    installed) ends in one line and exit 1, not a traceback. The interrupt is raised by an
    import hook, at the moment a real Ctrl-C would land."""
    hook = tmp_path / "sitecustomize.py"
    hook.write_text(textwrap.dedent('''
        import sys

        class Interrupt:
            def find_spec(self, name, path=None, target=None):
                if name == "bench.app.cli":
                    raise KeyboardInterrupt
                return None

        sys.meta_path.insert(0, Interrupt())
    '''))
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT}")
    proc = subprocess.run([sys.executable, "-m", "bench", "list"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip() == "rtht: interrupted; nothing was written"


@pytest.mark.parametrize("server", ["mute", "none"])
def test_a_dask_scheduler_that_does_not_answer_exits_2_with_the_timeout(tmp_path, server):
    """Before: a server that accepts and never speaks hung the sweep (killed after 300 s);
    nothing listening took 33 s to exit 2."""
    pytest.importorskip("distributed")
    import socket
    import threading

    from bench.app.sweeps import execute

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    accepted = []
    if server == "mute":
        listener.listen(8)

        def accept() -> None:
            while True:
                try:
                    accepted.append(listener.accept()[0])   # and never a word
                except OSError:
                    return

        threading.Thread(target=accept, daemon=True).start()
    else:
        listener.close()  # the port is free: nothing listens
    out = tmp_path / "out"
    try:
        proc = subprocess.run([sys.executable, "-m", "bench", "sweep", "paper-table3",
                               "--duration", "0.05", "--quiet", "--scheduler",
                               f"tcp://127.0.0.1:{port}", "--out", str(out)], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)  # a hang guard
    finally:
        listener.close()
        for conn in accepted:
            conn.close()
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rtht: error: --scheduler: "), lines
    assert f"{execute.SCHEDULER_TIMEOUT:g} s" in lines[0]
    assert ("did not answer" if server == "mute" else "Connection refused") in lines[0]
    assert not out.exists()


def test_ctrl_c_while_the_plots_are_drawn_is_an_aborted_run(tmp_path, monkeypatch, capsys):
    """Before: exit 0 "completed" with the figures missing. The interrupt is raised where
    the figures are drawn, as a Ctrl-C there would be."""
    from bench.app import plots

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "plot_figure", interrupted)
    out = tmp_path / "out"
    assert main(["run", *IDEAL, "--out", str(out)]) == 1
    run = results.load(out)
    assert run.status == "aborted: interrupted by the user while drawing the plots"
    assert run.metrics["stages"]["plots"] == "skipped (interrupted)"
    assert run.metrics["J2"]["overall"] is not None and len(run["t"]) == 205
