"""The ``rtht`` command line (docs/design.md §3).

Exit status: 0 a run that completed; 1 a run that was aborted (its results are still
written); 2 bad input, with a one-line message naming the key and no traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from bench.errors import BenchError, ConfigError
from bench.rig import PLANTS

EXIT_OK, EXIT_ABORTED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        raise ConfigError("usage", message)


def _scenario_args(parser: argparse.ArgumentParser, out: bool = True) -> None:
    parser.add_argument("scenario", nargs="?", default=None,
                        help="built-in scenario name or a .toml file (default: mujoco)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override one field, e.g. controller.horizon=5")
    if out:
        parser.add_argument("--out", type=Path, default=None,
                            help="output directory (default: runs/<scenario> for run, "
                                 "runs/<scenario>-identify and runs/<scenario>-render for "
                                 "identify and render; a taken default gets the next free "
                                 "-2, -3, ... suffix)")
        parser.add_argument("--force", action="store_true",
                            help="replace an existing, non-empty output directory (swapped in "
                                 "whole when the run ends)")
    parser.add_argument("--allow-large", action="store_true",
                        help="run even when the estimated logs or controller cost exceed the "
                             "limits of bench/limits.py")
    parser.add_argument("--quiet", action="store_true", help="print only the final line")


def _video_args(parser: argparse.ArgumentParser) -> None:
    # Defaults are filled in from bench.app.render when a video is made (it imports MuJoCo).
    parser.add_argument("--camera", default=None,
                        help="camera: close, front, top (free views) or a model camera such as "
                             "overview, side (default: close)")
    parser.add_argument("--width", type=int, default=None,
                        help="video width in pixels, even (default: 640)")
    parser.add_argument("--height", type=int, default=None,
                        help="video height in pixels, even (default: 480)")
    parser.add_argument("--fps", type=float, default=None,
                        help="frames per second of simulated time (default: 30)")
    parser.add_argument("--no-panel", dest="panel", action="store_false",
                        help="leave out the eps_q strip at the bottom of the video")
    parser.add_argument("--exaggerate", type=float, default=1.0, metavar="K",
                        help="draw the NS ghost K times as far from the rig as it is, so that "
                             "mm-scale residuals show (default: 1, the true picture)")


def _plot_format_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plot-format", choices=("png", "svg", "pdf"), default="png",
                        help="file format of the figures (default: png)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rtht", description="Virtual real-time hybrid testing bench.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="built-in scenarios and sweeps, one line each")
    run = sub.add_parser("run", help="run a scenario and write its results")
    _scenario_args(run)
    run.add_argument("--video", action="store_true", help="also render DIR/video.mp4")
    run.add_argument("--export", default=None, metavar="csv,mat",
                     help="also write the time series as timeseries.csv and/or timeseries.mat "
                          "(MATLAB, scipy.io.savemat) beside timeseries.npz")
    run.add_argument("--realtime", action="store_true",
                     help="pace the loop to the wall clock (soft real time); jitter and missed "
                          "deadlines go to metrics.json 'realtime'")
    _video_args(run)
    _plot_format_arg(run)
    identify = sub.add_parser("identify", help="open-loop delay identification (paper Sec. 5.1) "
                              "and the measured frequency response")
    _scenario_args(identify)
    render = sub.add_parser("render", help="offscreen mp4 of a run: the plant and a ghost of the NS")
    _scenario_args(render)
    _video_args(render)
    render.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds to run and film (default: run.duration)")
    sweep = sub.add_parser("sweep", help="robustness sweeps: a built-in name or a sweep TOML file")
    sweep.add_argument("sweep", help="built-in sweep (see rtht list) or a .toml file")
    sweep.add_argument("--out", type=Path, default=None,
                       help="output directory (default: runs/sweep-<name>, or the next free "
                            "-2, -3, ... when taken)")
    sweep.add_argument("--force", action="store_true",
                       help="replace an existing, non-empty output directory (swapped in "
                            "whole when the sweep ends)")
    sweep.add_argument("--allow-large", action="store_true",
                       help="run even a sweep of more cases, or cases with larger logs or "
                            "controller costs, than the limits of bench/limits.py")
    sweep.add_argument("--workers", type=int, default=2,
                       help="parallel runs (processes, or Dask workers of a local cluster)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                       help="run the cases on Dask: a scheduler address (tcp://host:8786) or "
                            "'local' for a LocalCluster on 127.0.0.1 (needs the dask extra)")
    sweep.add_argument("--duration", type=float, default=None, metavar="S",
                       help="override run.duration of every case")
    sweep.add_argument("--quiet", action="store_true", help="print only the final line")
    sweep.add_argument("--plots", action="store_true",
                       help="also draw every case's figures (off by default; summary.png is "
                            "always drawn)")
    _plot_format_arg(sweep)
    view = sub.add_parser("view", help="MuJoCo's interactive viewer on a running test")
    _scenario_args(view, out=False)
    view.add_argument("--speed", type=float, default=1.0,
                      help="simulated seconds per wall-clock second (default: 1, real time)")
    bench = sub.add_parser("bench", help="timing benchmarks of the hot paths (docs/design.md §5)")
    bench.add_argument("--json", type=Path, default=None, metavar="FILE",
                       help="also write the rows as a JSON list to FILE")
    bench.add_argument("--smoke", action="store_true",
                       help="few repetitions and short loops (CI: checks that it runs)")
    bench.add_argument("--repeat", type=int, default=1, metavar="N",
                       help="repeat the whole set N times; each row keeps its lowest median")
    bench.add_argument("--scaling", action="store_true",
                       help="instead: cost against the horizon N and the number of cords")
    bench.add_argument("--sweep", action="store_true",
                       help="instead: cases per minute of a small sweep on 1 and 2 worker "
                            "processes, and the overhead of a local Dask cluster")
    bench.add_argument("--quiet", action="store_true", help="print only the table")
    return parser


def _load(args) -> "Scenario":  # noqa: F821
    from bench import scenarios

    return scenarios.load(args.scenario, args.overrides)


def _controller_name(scenario) -> str:
    """``kind`` and, for the regulation MPC, its backend (e.g. ``regulation/closed_form``)."""
    c = scenario.controller
    return f"{c.kind}/{c.backend}" if c.kind == "regulation" else c.kind


#: Most numbered default folders tried (runs/NAME-2 ... runs/NAME-N) before giving up.
MAX_NUMBERED_RUNS = 9999


def default_out_dir(name: str) -> Path:
    """``runs/NAME``, or the first free ``runs/NAME-2``, ``runs/NAME-3``, ... when it is taken.

    A command without ``--out`` never refuses and never overwrites: re-running the quickstart
    writes a new numbered folder (printed on the first line). ``--out DIR`` names the folder
    exactly, and an existing non-empty DIR then needs ``--force``.
    """
    base = Path("runs") / name
    for n in range(1, MAX_NUMBERED_RUNS + 1):
        candidate = base if n == 1 else base.with_name(f"{base.name}-{n}")
        if not candidate.exists() or (candidate.is_dir() and not any(candidate.iterdir())):
            return candidate
    raise ConfigError("--out", f"{MAX_NUMBERED_RUNS} folders {base}-N are taken; name one "
                               "with --out")


def _target(args, name: str, key: str = "name") -> Path:
    """``--out``, or without it the first free default folder runs/NAME[-N]. NAME must be
    one folder inside runs/ (``key`` names the field it came from, exit 2 otherwise): a
    default folder, ``--force`` included, never reaches outside runs/."""
    if args.out is not None:
        return args.out
    runs = Path("runs")
    if name in ("", ".", "..") or "/" in name or "\\" in name or "\0" in name:
        raise ConfigError(key, f"{name!r:.120} cannot name a folder inside runs/; rename it or "
                               "give --out")
    return runs / name if args.force else default_out_dir(name)


def _out_folder(args, scenario, suffix: str = ""):
    """The locked, checked output folder of a command (bench/app/outdir.py); it writes into
    ``folder.stage`` and swaps it in with ``folder.commit()``."""
    from bench import limits
    from bench.app import outdir

    out = _target(args, f"{scenario.name}{suffix}")
    return outdir.OutputFolder(out, force=args.force, need=limits.output_bytes(scenario))


def _phase_printer(quiet: bool, start: float | None = None):
    """Phase lines (``runner.execute``'s ``log``) on stderr, with the command's elapsed time
    (since ``start``, a ``time.perf_counter()``; default: now)."""
    if quiet:
        return None
    import time

    start = time.perf_counter() if start is None else start

    def phase(line: str) -> None:
        print(f"  [{time.perf_counter() - start:5.1f} s] {line}", file=sys.stderr, flush=True)

    return phase


def _heartbeat(quiet: bool, start: float | None = None):
    """The command's phase printer, with a line at least every 10 s of silence
    (bench/app/heartbeat.py); enter it around the command's work."""
    from bench.app.heartbeat import Heartbeat

    return Heartbeat(_phase_printer(quiet, start))


def process_age() -> float | None:
    """Seconds since this process started (the interpreter's start-up and the imports
    included), from Linux's /proc (None elsewhere, or if /proc cannot be read)."""
    try:
        fields = Path("/proc/self/stat").read_text().rpartition(")")[2].split()
        started_ticks = int(fields[19])  # field 22 of stat(5): starttime, after pid and comm
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        import os

        return max(0.0, uptime - started_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return None


def _timing_line(metrics: dict, started: float) -> str:
    """The whole command's wall time (from the process's start where the system says when:
    the interpreter's start-up and imports included) and the loop's real-time factor."""
    import time

    whole = time.perf_counter() - started
    age = process_age()
    if age is not None and age >= whole:
        whole = age
    factor = metrics.get("realtime_factor")
    loop = (f"; loop {metrics['wall_s']:.2f} s, {factor:.1f}x real time"
            if factor and metrics.get("wall_s") else "")
    return f"whole command {whole:.1f} s{loop}"


def _progress_printer(quiet: bool):
    if quiet:
        return None
    from bench.config import DT

    def progress(k: int, steps: int, wall: float) -> None:
        simulated = k * DT
        rate = simulated / wall if wall > 0 else float("inf")
        print(f"  t = {simulated:6.2f} / {steps * DT:.2f} s   {rate:6.1f}x real time",
              file=sys.stderr, flush=True)

    return progress


def cmd_list(args) -> int:
    from bench import coordinators, scenarios
    from bench.app import sweeps

    groups = [("scenarios:", {n: d for n, (d, _) in scenarios.BUILTIN.items()}),
              ("sweeps:", sweeps.builtin_descriptions()),
              ("coordinators (controller.kind; or a plug-in 'package.module:Class', "
               "'file.py:Class'):", {n: d for n, (d, _) in coordinators.BUILDERS.items()})]
    width = max(len(name) for _, names in groups for name in names)  # one column for all
    for title, names in groups:
        print(title)
        for name, description in names.items():
            print(f"  {name:<{width}}  {description}")
    return EXIT_OK


def _check_video(args, scenario) -> None:
    """Fill in the video defaults and check the options before anything runs (exit 2)."""
    from bench.app import render

    for key, default in (("camera", render.DEFAULT_CAMERA), ("width", render.DEFAULT_WIDTH),
                         ("height", render.DEFAULT_HEIGHT), ("fps", render.DEFAULT_FPS)):
        if getattr(args, key) is None:
            setattr(args, key, default)
    render.check_plant(scenario)
    render.check_size(args.width, args.height)
    render.check_fps(args.fps)
    render.check_exaggerate(args.exaggerate)


def _video_line(info: dict, folder: Path) -> str:
    """The video's line, naming it in the run's folder (not the staging folder it was
    written in, which is swapped in whole at the end)."""
    return (f"video: {folder / Path(info['path']).name} ({info['frames']} frames, rendered at "
            f"{info['frames_per_s']:.1f} frames/s)")


def _plant_name(scenario) -> str:
    """``mujoco (servo legs)``, ``mujoco (hydraulic legs)``, or the plant."""
    plant = scenario.run.plant
    return f"{plant} ({scenario.hexapod.actuator} legs)" if plant == "mujoco" else plant


def _realtime_line(rt: dict) -> str:
    late = rt["lateness_us"]
    if late["median"] is None:
        return "real time: no paced steps"
    return (f"real time: start lateness median {late['median']:.1f} us, p99 {late['p99']:.1f} us, "
            f"max {late['max']:.1f} us; {rt['late_starts']} late starts (> "
            f"{rt['tolerance_us']:.0f} us), {rt['overruns']} overruns, "
            f"{rt['controller_deadline_misses']} controller deadline misses")


def cmd_run(args) -> int:
    import time

    from bench import limits
    from bench.analysis import results
    from bench.app import runner, workers
    from bench.loop import realtime

    started = time.perf_counter()
    exports = ()
    if args.export is not None:
        from bench.analysis import export

        exports = export.parse_formats(args.export)
    scenario = _load(args)
    limits.check_cost(scenario, args.allow_large)
    if scenario.run.plant not in runner.MONOLITHIC:
        from bench.loop.interlocks import check_scenario

        check_scenario(scenario)  # a limit the run would trip at rest: exit 2 before anything
    realtime.limit_blas_threads(1)  # the loop's matrices are tiny: a BLAS pool only adds latency
    pacer = None
    if args.realtime:
        if not PLANTS[scenario.run.plant].hybrid:
            raise ConfigError("--realtime", f"plant {scenario.run.plant} is a monolithic "
                                            "simulation with no loop to pace")
        pacer = realtime.Pacer(scenario.steps)
    recorder = None
    if args.video:
        from bench.app import render

        _check_video(args, scenario)
        render.check_camera(scenario, args.camera)
        recorder = render.FrameRecorder(scenario, args.fps)
    interrupts = args.interrupts
    info = None
    with _out_folder(args, scenario) as folder, _heartbeat(args.quiet, started) as say:
        out = folder.target
        if not args.quiet:
            print(f"rtht run {scenario.name}: plant {_plant_name(scenario)}, "
                  f"{scenario.run.duration:g} s, controller {_controller_name(scenario)} -> {out}",
                  file=sys.stderr)
        # A cold cache: two cores compile (the truth beside the loop compiles its own).
        beside = workers.fork_helps(None, args.realtime)
        ahead = workers.compile_ahead(scenario, truth=not beside)
        if ahead is not None:
            say("compiling the coordinator's kernels in a second process")
        try:
            metrics = runner.execute(scenario, folder.stage,
                                     progress=say.progress(_progress_printer(args.quiet)),
                                     on_step=recorder, pacer=pacer, interrupts=interrupts,
                                     log=say if not args.quiet else None,
                                     plot_format=args.plot_format, force=True)  # the stage
        finally:
            if ahead is not None:
                with interrupts.deferred():
                    ahead.stop()
        if recorder is not None and not interrupts.interrupted:
            try:
                info = render.render_recording(scenario, recorder, folder.stage, args.camera,
                                               args.width, args.height, args.panel,
                                               args.exaggerate, say if not args.quiet else None)
            except (Exception, KeyboardInterrupt) as exc:
                print(f"rtht: video not written: {type(exc).__name__}: {exc}".splitlines()[0],
                      file=sys.stderr)
                metrics["status"] = "failed after the loop: video"
                results.write_metrics(folder.stage, metrics)
        if exports:
            say(f"writing the time series as {', '.join(export.FORMATS[f] for f in exports)}")
            try:
                export.export_series(folder.stage, exports)
            except (Exception, KeyboardInterrupt) as exc:  # the run's own files are kept
                print(f"rtht: export not written: {type(exc).__name__}: {exc}".splitlines()[0],
                      file=sys.stderr)
        with interrupts.deferred():
            folder.commit()
    if not args.quiet:
        if info is not None:
            print(_video_line(info, out))
        print(results.format_metrics_table(metrics))
        if pacer is not None and "realtime" in metrics:
            print(_realtime_line(metrics["realtime"]))
    print(f"{metrics['status']}: results in {out} ({_timing_line(metrics, started)})")
    return EXIT_OK if metrics["status"] == "completed" else EXIT_ABORTED


def cmd_render(args) -> int:
    from bench.app import render

    scenario = _load(args)
    if args.duration is not None:
        from bench import scenarios

        scenario = scenarios.replace(scenario, {"run": {"duration": args.duration}})
    _check_video(args, scenario)
    render.check_camera(scenario, args.camera)
    with _out_folder(args, scenario, "-render") as folder, _heartbeat(args.quiet) as say:
        out = folder.target
        if not args.quiet:
            print(f"rtht render {scenario.name}: plant {_plant_name(scenario)}, "
                  f"{scenario.run.duration:g} s at {args.fps:g} fps, camera {args.camera}, "
                  f"{args.width}x{args.height} -> {out}", file=sys.stderr)
        info = render.render_run(scenario, folder.stage, args.camera, args.width, args.height,
                                 args.fps, args.panel,
                                 progress=say.progress(_progress_printer(args.quiet)),
                                 exaggerate=args.exaggerate, log=say if not args.quiet else None)
        with args.interrupts.deferred():
            folder.commit()
        info["path"] = out / Path(info["path"]).name
    if not args.quiet:
        print(_video_line(info, out))
    print(f"{info['status']}: video in {info['path']}")
    return EXIT_OK if info["status"] == "completed" else EXIT_ABORTED


def cmd_sweep(args) -> int:
    from bench import limits
    from bench.app import outdir, sweeps

    limits.check_scheduler(args.scheduler)
    if args.scheduler is not None:
        import os

        # Dask's own log lines (distributed.nanny, distributed.worker warnings as a local
        # cluster starts and stops) are not the sweep's: errors only, in this process and
        # in the workers it starts (read when distributed is imported; a user's value wins).
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")
        try:  # what bench/app/sweeps/execute.py imports, tried before anything runs
            from distributed import Client, LocalCluster, as_completed  # noqa: F401
            found = True
        except ImportError:
            found = False
        if not found:
            raise ConfigError("--scheduler", "needs Dask, which is not installed: "
                                             "pip install \"rtht-bench[dask]\" (or \".[dask]\" "
                                             "in a checkout)")
    if args.workers < 1:
        raise ConfigError("--workers", f"must be at least 1, got {args.workers}")
    sweep = sweeps.load(args.sweep, duration=args.duration, allow_large=args.allow_large)
    for case, scenario in zip(sweep.cases, sweep.scenarios):
        try:
            limits.check_cost(scenario, args.allow_large)
        except ConfigError as exc:
            raise ConfigError(f"case {case.id}", str(exc)) from None
    out = _target(args, f"sweep-{sweep.name}", "sweep.name")
    need = sum(limits.output_bytes(s) for s in sweep.scenarios)
    from bench.app.heartbeat import Heartbeat

    with outdir.OutputFolder(out, force=args.force, need=need) as folder, \
            Heartbeat(_phase_printer(args.quiet)) as beat:
        log = None if args.quiet else _sweep_log(sweep, beat)
        if log is not None:
            where = (f"Dask scheduler {args.scheduler}" if args.scheduler
                     else f"{args.workers} worker processes")
            print(f"rtht sweep {sweep.name}: {len(sweep.cases)} cases on {where} -> {out}",
                  file=sys.stderr, flush=True)
            log("loading the cases' kernels and simulating their shared monolithic truths "
                "before the first case (on a first run: compiling the kernels)")
        try:
            rows = sweeps.run_sweep(sweep, folder.stage, workers=args.workers,
                                    scheduler=args.scheduler, log=log,
                                    interrupts=args.interrupts, plots=args.plots,
                                    plot_format=args.plot_format)
        except KeyboardInterrupt:
            with args.interrupts.deferred():  # the summary of what finished is written
                folder.commit()
                args.written = out
            raise
        with args.interrupts.deferred():
            folder.commit()
    if not args.quiet:
        print(_sweep_table(sweep, rows))
    failed = sum(1 for row in rows if row["status"] != "completed")
    done = len(rows) - failed
    print(f"sweep done: {len(rows)} cases, {done} completed, {failed} aborted or failed; "
          f"results in {out} (summary.md, summary.csv, summary.png)")
    return EXIT_OK


#: The widest case label the terminal summary of a sweep prints (the rest is in summary.md).
LABEL_WIDTH = 44


def _sweep_log(sweep, beat):
    """The sweep's log (bench/app/sweeps/execute.py) through the heartbeat ``beat``: a case's
    progress line (``[7/12] 006: ...``) is printed as it is, naming the case's swept values
    (its label), and makes the heartbeat's phase "running the cases"; any other line is a
    phase (printed with the command's elapsed time)."""
    import re

    labels = {case.id: case.label for case in sweep.cases}
    pattern = re.compile(r"^(\s*\[(\d+)/(\d+)\] )(\S+)(: .*)$")

    def log(line: str) -> None:
        match = pattern.match(line)
        if match is None:
            beat(line)
            return
        head, done, total, case, tail = match.groups()
        if case in labels:
            line = f"{head}{case} ({labels[case]}){tail}"
        print(line, file=sys.stderr, flush=True)
        beat.note(f"running the cases ({done} of {total} done)")

    return log


def _sweep_table(sweep, rows) -> str:
    """A short table of the cases for the terminal (summary.md has every column)."""
    from bench.app.sweeps.summary import format_cell

    def short(text: str, width: int) -> str:
        return text if len(text) <= width else text[:width - 3] + "..."

    width = min(LABEL_WIDTH, max([len(str(r.get("label", ""))) for r in rows] + [4]))
    idw = max([len(str(r["id"])) for r in rows] + [4])
    lines = [f"{'case':<{idw}}  {'swept values':<{width}}  {'J2 %':>9}  {'ref. err. %':>11}  "
             "status"]
    for row in rows:
        lines.append(f"{row['id']:<{idw}}  {short(str(row.get('label', '')), width):<{width}}  "
                     f"{format_cell(row.get('J2')):>9}  "
                     f"{format_cell(row.get('reference_error')):>11}  "
                     f"{short(str(row['status']), 60)}")
    return "\n".join(lines)


def cmd_view(args) -> int:
    from bench.app import viewer

    viewer.require_display()
    scenario = _load(args)
    status = viewer.view(scenario, speed=args.speed,
                         printer=None if args.quiet else lambda line: print(line, flush=True))
    print(status)
    return EXIT_OK if status == "completed" else EXIT_ABORTED


def cmd_identify(args) -> int:
    from bench.analysis import identify

    scenario = _load(args)
    with _out_folder(args, scenario, "-identify") as folder, _heartbeat(args.quiet) as say:
        out = folder.target
        if not args.quiet:
            print(f"rtht identify {scenario.name}: plant {_plant_name(scenario)} -> {out}",
                  file=sys.stderr)
        found = identify.run_identification(scenario, folder.stage,
                                            log=say if not args.quiet else None)
        with args.interrupts.deferred():
            folder.commit()
    if not args.quiet:
        lags = found["lag_steps"]
        print("lag [steps]: " + ", ".join(f"{k} {v}" for k, v in lags.items()))
        print("frequency response (command -> pose from the legs): frequency_response.csv, "
              "amplitude_lag.csv, bode.png")
    print(f"completed: results in {out} (the adaptive coordinator reads "
          f"--set controller.ts_model_file={out / 'ts_model.json'})")
    return EXIT_OK


def cmd_bench(args) -> int:
    import dataclasses
    import json

    from bench.app import benchmarks

    if args.repeat < 1:
        raise ConfigError("--repeat", f"must be at least 1, got {args.repeat}")
    settings = dataclasses.replace(benchmarks.SMOKE if args.smoke else benchmarks.FULL,
                                   repeat=args.repeat)
    from bench.app.heartbeat import Heartbeat

    with Heartbeat(_phase_printer(args.quiet)) as beat:
        log = None if args.quiet else beat
        if args.scaling:
            if log is not None:
                log("cost against the horizon N and the number of cords")
            rows = benchmarks.scaling_rows(settings)
        elif args.sweep:
            rows = benchmarks.sweep_rows(settings, log=log)
        else:
            rows = benchmarks.run(settings, log=log)
    print(benchmarks.format_table(rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
        if not args.quiet:
            print(f"rows in {args.json}", file=sys.stderr)
    return EXIT_OK


COMMANDS = {"list": cmd_list, "run": cmd_run, "identify": cmd_identify, "render": cmd_render,
            "sweep": cmd_sweep, "view": cmd_view, "bench": cmd_bench}


def _thread_raised(args) -> None:
    """``threading.excepthook`` during a command: a thread (a plug-in's own) that raises is
    named in one line on stderr, with no traceback; the command's outcome is its own."""
    if args.exc_type is SystemExit:
        return
    try:
        text = str(args.exc_value).splitlines()[0][:200]
    except Exception:  # noqa: BLE001 - a hostile __str__
        text = ""
    name = getattr(args.thread, "name", "?")
    print(f"rtht: warning: thread {name!r} raised {args.exc_type.__name__}"
          + (f": {text}" if text else ""), file=sys.stderr, flush=True)


def _threads_left() -> list[str]:
    """Names of the non-daemon threads still running besides this one (a plug-in's)."""
    import threading

    return [t.name for t in threading.enumerate()
            if t is not threading.current_thread() and not t.daemon and t.is_alive()]


def _interrupted_line(args) -> str:
    written = getattr(args, "written", None) if args is not None else None
    if written:
        return f"rtht: interrupted; what had finished is written in {written}"
    return "rtht: interrupted; nothing was written (an earlier --out folder is unchanged)"


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``rtht`` command; its exit status (0, 1, 2; the module docstring).

    Called without ``argv`` it is the program (the ``rtht`` script, ``python -m bench``): once
    the command has ended and its output is flushed, a non-daemon thread left running (a
    plug-in's) does not keep the process alive: it ends with the command's status.
    """
    import threading

    hook = threading.excepthook
    threading.excepthook = _thread_raised
    try:
        code = _main(argv)
    finally:
        threading.excepthook = hook
    if argv is None:
        left = _threads_left()
        if left:
            print(f"rtht: note: {len(left)} thread(s) left running by user code "
                  f"({', '.join(left)[:200]}) end with the process", file=sys.stderr)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    return code


def _main(argv: Sequence[str] | None) -> int:
    args = None
    try:
        from bench.app.signals import Interrupts

        interrupts = Interrupts()
        with interrupts:  # SIGINT, SIGTERM and SIGHUP alike (bench/app/signals.py)
            args = build_parser().parse_args(argv)
            args.interrupts = interrupts
            args.written = None
            return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"rtht: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BenchError as exc:
        print(f"rtht: error: {exc}", file=sys.stderr)
        return EXIT_ABORTED
    except KeyboardInterrupt:
        print(_interrupted_line(args), file=sys.stderr)
        return EXIT_ABORTED
    except BrokenPipeError:  # the reader left (rtht list | head -2): nothing more to say
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush goes nowhere
        return EXIT_ABORTED
    except OSError as exc:  # e.g. the disk filled up while writing (the old results are kept)
        print(f"rtht: error: {exc.filename or 'output'}: {exc.strerror or exc}".splitlines()[0],
              file=sys.stderr)
        return EXIT_ABORTED


if __name__ == "__main__":
    raise SystemExit(main())
