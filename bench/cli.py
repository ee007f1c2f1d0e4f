"""The ``rtht`` command line (DESIGN.md §3).

Exit status: 0 a run that completed; 1 a run that was aborted (its results are still
written); 2 bad input, with a one-line message naming the key and no traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from bench.errors import BenchError, ConfigError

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
                            help="output directory (default: runs/<scenario>)")
        parser.add_argument("--force", action="store_true",
                            help="write into an existing, non-empty output directory")
    parser.add_argument("--quiet", action="store_true", help="print only the final line")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rtht", description="Virtual real-time hybrid testing bench.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="built-in scenarios and sweeps, one line each")
    run = sub.add_parser("run", help="run a scenario and write its results")
    _scenario_args(run)
    run.add_argument("--video", action="store_true", help="also render DIR/video.mp4")
    identify = sub.add_parser("identify", help="open-loop delay identification (paper Sec. 5.1)")
    _scenario_args(identify)
    return parser


def _load(args) -> "Scenario":  # noqa: F821
    from bench import scenarios

    return scenarios.load(args.scenario, args.overrides)


def _out_dir(args, scenario, suffix: str = "") -> Path:
    from bench import results

    out = args.out if args.out is not None else Path("runs") / f"{scenario.name}{suffix}"
    return results.prepare_out_dir(out, force=args.force)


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
    from bench import scenarios

    print("scenarios:")
    for name, (description, _) in scenarios.BUILTIN.items():
        print(f"  {name:<18} {description}")
    return EXIT_OK


def cmd_run(args) -> int:
    from bench import results, runner

    scenario = _load(args)
    out = _out_dir(args, scenario)
    if not args.quiet:
        print(f"rtht run {scenario.name}: plant {scenario.run.plant}, {scenario.run.duration:g} s, "
              f"controller {scenario.controller.backend} -> {out}", file=sys.stderr)
    metrics = runner.execute(scenario, out, progress=_progress_printer(args.quiet))
    if args.video:
        from bench import render

        render.render_run(scenario, out)
    if not args.quiet:
        print(results.format_metrics_table(metrics))
    print(f"{metrics['status']}: results in {out}")
    return EXIT_OK if metrics["status"] == "completed" else EXIT_ABORTED


def cmd_identify(args) -> int:
    from bench import identify

    scenario = _load(args)
    out = _out_dir(args, scenario, "-identify")
    found = identify.run_identification(scenario, out)
    if not args.quiet:
        lags = found["lag_steps"]
        print("lag [steps]: " + ", ".join(f"{k} {v}" for k, v in lags.items()))
    print(f"completed: results in {out}")
    return EXIT_OK


COMMANDS = {"list": cmd_list, "run": cmd_run, "identify": cmd_identify}


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"rtht: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BenchError as exc:
        print(f"rtht: error: {exc}", file=sys.stderr)
        return EXIT_ABORTED


if __name__ == "__main__":
    raise SystemExit(main())
