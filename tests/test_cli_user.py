"""``rtht`` as a user meets it: Ctrl-C mid-run, re-running into a used directory, the viewer
without a display, the list of scenarios and sweeps. Through the CLI in subprocesses."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bench.analysis import results
from bench.config import CONTROL_RATE_HZ

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
#: Simulated seconds of the run that is interrupted; far longer than the test waits.
LONG_RUN = 60


def rtht(*args: str, cwd: Path, env: dict | None = None,
         timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench", *args], cwd=cwd, env=env or ENV,
                          capture_output=True, text=True, timeout=timeout)


def wait_for_progress(proc: subprocess.Popen, timeout: float = 600.0) -> str:
    """Read the run's stderr until its first progress line (the loop is running); a cold
    numba cache compiles first, 1-2 minutes on a loaded 2-core machine."""
    seen = ""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 0.5)
        if ready:
            line = proc.stderr.readline()
            if not line:
                break
            seen += line
            if "real time" in line:
                return seen
    raise AssertionError(f"no progress line from the run; stderr so far:\n{seen}")


def test_interrupted_run_leaves_partial_results_and_rerun_refuses(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "bench", "run", "ideal", "--set",
                             f"run.duration={LONG_RUN}", "--out", str(out)], cwd=tmp_path,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_progress(proc)
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)  # what Ctrl-C sends
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr
    assert "aborted: interrupted" in stdout

    run = results.load(out)
    assert run.status.startswith("aborted: interrupted by the user at t = ")
    steps = run["t"].shape[0]
    assert 0 < steps < LONG_RUN * CONTROL_RATE_HZ
    for key in ("q_ns", "q_ps", "u_ps", "lam_ns", "lam_ps", "u_ns"):
        assert run[key].shape[0] == steps
        assert np.all(np.isfinite(run[key])), key
    assert run.metrics["J2"]["overall"] is not None

    # Same directory again, without --force: one clear line, exit 2, nothing touched.
    before = (out / results.METRICS_FILE).read_bytes()
    again = rtht("run", "ideal", "--set", "run.duration=0.5", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 2
    lines = again.stderr.strip().splitlines()
    assert len(lines) == 1, again.stderr
    assert "exists and is not empty" in lines[0] and "--force" in lines[0]
    assert (out / results.METRICS_FILE).read_bytes() == before


def test_force_overwrites_the_run_directory(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("x")
    proc = rtht("run", "reference", "--set", "run.duration=0.5", "--out", str(out), "--force",
                "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert results.load(out).status == "completed"


def test_view_without_a_display_says_so(tmp_path):
    env = {k: v for k, v in ENV.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = rtht("view", "mujoco", cwd=tmp_path, env=env)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_list_names_scenarios_and_sweeps(tmp_path):
    proc = rtht("list", cwd=tmp_path)
    assert proc.returncode == 0
    for name in ("mujoco", "ideal", "paper-table3", "robustness", "regulation_adaptive"):
        assert f"  {name} " in proc.stdout
    # One column for every description, the longest name included.
    entries = [line for line in proc.stdout.splitlines() if line.startswith("  ")]
    columns = {re.match(r"  \S+\s+", line).end() for line in entries}
    assert len(entries) > 10 and len(columns) == 1, columns


def test_list_into_a_closed_pipe_says_nothing(tmp_path):
    """``rtht list | head -2``: the reader leaves before the command writes; no error line,
    no traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "bench", "list"], cwd=tmp_path, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()                    # before the interpreter has even started
    stderr = proc.stderr.read()
    proc.wait(timeout=120)
    assert stderr == "", stderr


class FakeViewer:
    """The parts of mujoco.viewer's passive handle the viewer hook uses."""

    def __init__(self, model, close_after: int) -> None:
        import mujoco

        self.user_scn = mujoco.MjvScene(model, maxgeom=16)
        self.syncs = 0
        self.close_after = close_after

    def is_running(self) -> bool:
        return self.syncs < self.close_after

    def lock(self):
        import contextlib

        return contextlib.nullcontext()

    def sync(self) -> None:
        self.syncs += 1


def test_viewer_hook_draws_the_ghost_and_closing_the_window_stops_the_run():
    from bench import scenarios
    from bench.app import viewer
    from bench.loop.hybrid import make_plant, run_hybrid

    scenario = scenarios.load("mujoco", ["run.duration=0.5"])
    plant = make_plant(scenario)
    handle = FakeViewer(plant.model, close_after=5)
    lines = []
    hook = viewer._ViewerHook(handle, scenario, speed=50.0, printer=lines.append)
    hook.status_every = 50                       # a status line every 50 steps
    result = run_hybrid(scenario, plant=plant, on_step=hook)
    assert handle.syncs == 5
    assert result.status.startswith("aborted: interrupted")
    assert handle.user_scn.ngeom == 5  # the ghost box and its four cords
    # After the 5th redraw the window reads closed; the 6th redraw (step 6 * every) notices
    # and stops the run: one line per 50 steps before it.
    assert len(lines) == 6 * hook.every // 50
    assert all("x real time" in line and "mm" in line for line in lines)


def test_viewer_opens_on_the_whole_rig():
    import mujoco

    from bench.app import viewer
    from bench.app.render import FREE_CAMERAS

    cam = mujoco.MjvCamera()
    viewer.overview_camera(cam)
    assert cam.type == mujoco.mjtCamera.mjCAMERA_FREE
    assert cam.distance == FREE_CAMERAS["close"][1] and "close the window" in viewer.CONTROLS


def test_a_rerun_without_out_writes_the_next_numbered_folder(tmp_path):
    """Re-running a README command never stops on a taken default folder: runs/NAME, then
    runs/NAME-2, each a whole run; an explicit --out still needs --force."""
    args = ("run", "reference", "--set", "run.duration=0.2", "--quiet")
    first, second = rtht(*args, cwd=tmp_path), rtht(*args, cwd=tmp_path)
    assert first.returncode == 0 and second.returncode == 0, second.stderr
    assert (tmp_path / "runs" / "reference" / "metrics.json").is_file()
    assert (tmp_path / "runs" / "reference-2" / "metrics.json").is_file()
    assert "runs/reference-2" in second.stdout
    again = rtht(*args, "--out", "runs/reference", cwd=tmp_path)
    assert again.returncode == 2 and "--force" in again.stderr


def test_a_dask_sweep_without_dask_exits_2_before_writing(tmp_path):
    """Without the dask extra, --scheduler names the extra to install; nothing is written.
    The package is hidden as a missing install hides it: a ``distributed`` first on the path
    that cannot be imported (a check that only looks for the name would let it through, and
    the sweep would end in a traceback)."""
    stub = tmp_path / "site" / "distributed"
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'distributed'\", name='distributed')\n")
    env = {**ENV, "PYTHONPATH": f"{stub.parent}{os.pathsep}{ROOT}"}
    out = tmp_path / "sweep"
    proc = rtht("sweep", "paper-table3", "--scheduler", "local", "--out", str(out),
                "--duration", "0.1", cwd=tmp_path, env=env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0] and "[dask]" in lines[0], lines
    assert not out.exists()


def test_no_phase_of_a_run_is_silent(tmp_path):
    """Every phase after the loop says what it is doing; the last line gives the whole
    command's wall time beside the loop's, each labelled."""
    proc = rtht("run", "ideal", "--set", "run.duration=0.3", "--set", "ns.pulse_center=0.1",
                "--set", "ns.pulse_width=0.03", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for phase in ("building the plant and the coordinator",
                  "simulating the monolithic truth (reference)",
                  "scoring", "writing metrics.json", "drawing the plots"):
        assert phase in proc.stderr, phase
    last = proc.stdout.strip().splitlines()[-1]
    assert re.search(r"\(whole command \d+\.\d s; loop \d+\.\d\d s, \d+\.\dx real time\)$",
                     last), last


def test_a_silent_phase_gets_a_line_naming_it():
    """bench/app/heartbeat.py: nothing printed for a period gives a line naming the phase."""
    from bench.app.heartbeat import Heartbeat

    lines: list[str] = []
    with Heartbeat(lines.append, period=0.2) as say:
        say("simulating the monolithic truth (reference) beside the loop")
        deadline = time.monotonic() + 60
        while len(lines) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
    assert lines[1] == "... still simulating the monolithic truth", lines
    count = len(lines)
    time.sleep(0.5)
    assert len(lines) == count                              # stopped with the block


def test_a_heartbeat_names_the_kernel_numba_compiles():
    """While numba compiles a kernel (its numba:compile event), the heartbeat line names it;
    a real compilation of a new kernel is counted."""
    import numba
    from numba.core import event

    from bench.app.heartbeat import Heartbeat

    @numba.njit
    def a_new_kernel(x):
        return x + 1.0

    with Heartbeat(lambda line: None) as say:
        with event.trigger_event("numba:compile", data={"dispatcher": a_new_kernel}):
            status = say.status()
        assert a_new_kernel(1.0) == 2.0
        assert say.compiled >= 2 and say.status().startswith("... still")
    assert status.startswith("... compiling ") and "a_new_kernel (0 s; 0 kernels" in status


def test_the_first_run_is_said_to_compile_only_into_an_empty_cache(tmp_path, monkeypatch):
    import numba

    from bench.app import runner

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    assert "compiling the numba kernels into an empty cache" in runner._building_line()
    (tmp_path / "bench" / "loop").mkdir(parents=True)
    (tmp_path / "bench" / "loop" / "kernels.run_steps-10.py311.nbi").write_bytes(b"")
    assert runner._building_line().endswith("loading the compiled kernels")


def test_a_hydraulic_run_says_which_actuator(tmp_path):
    """The first line of ``rtht run mujoco-hydraulic`` names the legs (the run is stopped
    there: the line comes before anything is built)."""
    proc = subprocess.Popen([sys.executable, "-m", "bench", "run", "mujoco-hydraulic",
                             "--out", str(tmp_path / "run")], cwd=tmp_path, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()
    finally:
        proc.kill()
        proc.communicate(timeout=120)
    assert "plant mujoco (hydraulic legs)" in first, first


def test_a_sweep_prints_short_lines_that_name_the_swept_values(tmp_path):
    """Progress lines name each case's swept values; the terminal table is short (the
    Markdown rows are in summary.md); the last line counts what completed."""
    proc = rtht("sweep", "paper-table3", "--duration", "0.2", "--workers", "1", "--out",
                str(tmp_path / "sweep"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"\[\d/5\] k_half \(k_model = k / 2\): ", proc.stderr), proc.stderr
    table = proc.stdout.strip().splitlines()[:-1]
    assert len(table) == 6 and max(len(line) for line in table) <= 100, proc.stdout
    assert proc.stdout.strip().splitlines()[-1].startswith("sweep done: 5 cases, 5 completed, "
                                                           "0 aborted or failed; results in")
    assert (tmp_path / "sweep" / "summary.md").is_file()


def test_a_run_exports_its_time_series_as_csv_and_mat(tmp_path):
    """``rtht run --export csv,mat``: the same series as timeseries.npz, a CSV with a named
    column per component and a .mat that scipy (as MATLAB) loads; an unknown format exits 2
    before anything runs."""
    from scipy.io import loadmat

    out = tmp_path / "run"
    proc = rtht("run", "ideal", "--set", "run.duration=0.2", "--export", "csv,mat", "--out",
                str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with np.load(out / "timeseries.npz") as data:
        series = {k: data[k] for k in data.files}
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    table = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert header[:3] == ["t", "q_ns_x", "q_ns_y"] and "lam_ps_4" in header
    assert table.shape == (series["t"].size, len(header))
    np.testing.assert_array_equal(table[:, header.index("q_ns_yaw")], series["q_ns"][:, 5])
    np.testing.assert_array_equal(table[:, header.index("lam_ps_2")], series["lam_ps"][:, 1])
    mat = loadmat(out / "timeseries.mat")
    np.testing.assert_array_equal(mat["q_ns"], series["q_ns"])
    np.testing.assert_array_equal(mat["t"].ravel(), series["t"])
    assert results.load(out).status == "completed"          # the run folder is still whole
    bad = rtht("run", "ideal", "--export", "xls", "--out", str(tmp_path / "bad"), cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--export" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_execute_takes_a_scenario_name_and_refuses_a_used_folder(tmp_path):
    """``runner.execute("ideal")`` as ``rtht run ideal``; a second run into the same out_dir
    is refused, as the CLI refuses it, unless force=True."""
    from bench.app import runner
    from bench.errors import ConfigError

    scenario = tmp_path / "short.toml"
    scenario.write_text('base = "ideal"\n[run]\nduration = 0.1\n')
    out = tmp_path / "run"
    lines: list[str] = []
    first = runner.execute(str(scenario), out, plots=False, log=lines.append)
    assert first["status"] == "completed" and first["scenario"]["run"]["duration"] == 0.1
    assert any("writing metrics.json" in line for line in lines)
    before = (out / "metrics.json").read_bytes()
    with pytest.raises(ConfigError, match="out_dir.*force=True"):
        runner.execute(str(scenario), out, plots=False)
    assert (out / "metrics.json").read_bytes() == before
    again = runner.execute(str(scenario), out, plots=False, force=True)
    assert again["status"] == "completed"


def test_bench_rows_of_whole_commands_are_in_seconds_and_misses_are_flagged():
    """``rtht bench``'s table: a whole command's rows in s, a row over its budget marked."""
    from bench.app import benchmarks

    rows = [{"name": "startup.cold", "median_us": 54.56e6, "p99_us": 54.56e6,
             "max_us": 54.56e6, "wall_s": 54.56},
            {"name": "controller.closed_form", "median_us": 6.48, "p99_us": 14.8, "max_us": 40.0}]
    table = benchmarks.format_table(rows).splitlines()
    cold = next(line for line in table if line.startswith("startup.cold"))
    closed = next(line for line in table if line.startswith("controller.closed_form"))
    assert "54.56 s" in cold and "OVER budget (<= 20 s)" in cold and "54560000" not in cold
    assert "6.48 us" in closed and "OVER" not in closed
    assert table[-1] == "over a budget (docs/design.md §5): startup.cold"


def test_a_run_with_a_video_names_it_in_the_run_folder_on_one_clock(tmp_path):
    """``rtht run --video``: the video line names DIR/video.mp4 (not the staging folder it was
    written in), and the render phase's lines go on with the command's clock."""
    out = tmp_path / "run"
    proc = rtht("run", "ideal", "--set", "run.duration=0.2", "--video", "--out", str(out),
                cwd=tmp_path, env={**ENV, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr
    assert f"video: {out / 'video.mp4'} (" in proc.stdout and (out / "video.mp4").is_file()
    assert ".rtht-stage" not in proc.stdout + proc.stderr
    stamps = [float(s) for s in re.findall(r"^\s*\[\s*([\d.]+) s\]", proc.stderr, re.M)]
    assert any("rendering and encoding" in line for line in proc.stderr.splitlines())
    assert len(stamps) >= 5 and stamps == sorted(stamps), proc.stderr


@pytest.mark.slow  # compiles every kernel of a run from nothing: 30-90 s on 2 cores
def test_a_cold_first_run_speaks_while_it_compiles_and_a_warm_one_does_not_say_so(tmp_path):
    """In an empty numba cache the first run says it compiles and prints heartbeat lines
    naming kernels (at least one: the compilation takes far longer than a period); the
    second run, in the same cache, says it loads them and compiles nothing."""
    env = {**ENV, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    args = ("run", "ideal", "--set", "run.duration=0.2")
    cold = rtht(*args, "--out", str(tmp_path / "cold"), cwd=tmp_path, env=env, timeout=900)
    warm = rtht(*args, "--out", str(tmp_path / "warm"), cwd=tmp_path, env=env, timeout=900)
    assert cold.returncode == 0 and warm.returncode == 0, cold.stderr + warm.stderr
    assert "compiling the numba kernels into an empty cache" in cold.stderr
    assert re.search(r"\] \.\.\. compiling [\w.]+ \(\d+ s; \d+ kernels compiled so far\)",
                     cold.stderr), cold.stderr
    assert "empty cache" not in warm.stderr and "... compiling" not in warm.stderr
    assert "loading the compiled kernels" in warm.stderr


def test_a_progress_line_is_not_taken_for_the_phase():
    from bench.app.heartbeat import Heartbeat

    lines: list[str] = []
    say = Heartbeat(lines.append)
    say("loading the cases' kernels (on a first run: compiling them)")
    assert say.status() == "... still loading the cases' kernels"
    say.note("running the cases (1 of 5 done)")            # the caller printed a line
    assert say.status() == "... still running the cases (1 of 5 done)"
    assert lines == ["loading the cases' kernels (on a first run: compiling them)"]


def test_a_dask_sweep_keeps_dask_to_its_errors(monkeypatch):
    """--scheduler: Dask's own log lines (distributed.nanny warnings) are errors only, in
    this process and the workers it starts, unless the user set DASK_LOGGING__DISTRIBUTED."""
    import os

    from bench.app import cli

    monkeypatch.delenv("DASK_LOGGING__DISTRIBUTED", raising=False)
    assert cli.main(["sweep", "no-such-sweep", "--scheduler", "local"]) == 2
    assert os.environ["DASK_LOGGING__DISTRIBUTED"] == "error"
    monkeypatch.setenv("DASK_LOGGING__DISTRIBUTED", "info")
    assert cli.main(["sweep", "no-such-sweep", "--scheduler", "local"]) == 2
    assert os.environ["DASK_LOGGING__DISTRIBUTED"] == "info"


def test_a_heartbeat_line_is_printed_under_the_lock_a_fork_takes():
    """bench/app/heartbeat.py: the thread prints holding ``_PRINTING``, which ``os.fork``
    takes first (``os.register_at_fork``), so a child is never forked in the middle of a
    heartbeat line; a fork while the heartbeat runs gives a child that can print and exit."""
    import threading

    from bench.app import heartbeat

    inside = threading.Event()
    release = threading.Event()
    held: list[bool] = []

    def slow_print(line: str) -> None:
        held.append(heartbeat._PRINTING.locked())
        inside.set()
        release.wait(60)

    with heartbeat.Heartbeat(slow_print, period=0.05) as say:
        say.phase = "waiting"
        assert inside.wait(60)
        assert held == [True]
        release.set()
        pid = os.fork()
        if pid == 0:                                    # the child: print, and leave at once
            try:
                print("child", file=sys.stderr, flush=True)
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


def test_the_whole_command_time_counts_from_the_process_start():
    """Issue 25 item 3: the printed whole-command time includes the interpreter's start-up and
    the imports. Oracle: a process that sleeps 1 s before asking is at least that old (less one
    clock tick of /proc, 10 ms) and no older than its parent saw it run."""
    code = ("import time; time.sleep(1.0); from bench.app.cli import process_age; "
            "print(process_age())")
    start = time.monotonic()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT, check=True)
    wall = time.monotonic() - start
    age = float(out.stdout.strip())
    assert 1.0 - 0.011 <= age <= wall + 0.011, (age, wall)
