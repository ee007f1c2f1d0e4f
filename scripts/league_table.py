"""The league table of coordinators: run the built-in ``coordinators`` sweep (or read a
finished sweep folder) and print its Markdown table, ranked by the reference error.

    python scripts/league_table.py --out runs/league --workers 2      # 10 s per case
    python scripts/league_table.py --from runs/league                 # a finished sweep
    python scripts/league_table.py --smoke --out /tmp/league          # 2 short cases

The coordinators are read from the registry (bench.coordinators.BUILDERS) when the script
runs, so every built-in kind joins the table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.app import sweeps
from bench.errors import ConfigError

#: --smoke: two plant variants, the closed form only, 0.6 s with the pulse moved to 0.3 s
#: (so that the reference error is defined).
SMOKE_VARIANTS = ("default", "noise_off")
SMOKE_KINDS = ("regulation",)
SMOKE_DURATION = 0.6
SMOKE_FIXED = {"ns.pulse_center": 0.3, "ns.pulse_width": 0.05}


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs") / "sweep-coordinators",
                        help="sweep folder to write (default: runs/sweep-coordinators)")
    parser.add_argument("--from", dest="source", type=Path, default=None,
                        help="read this finished sweep folder instead of running one")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--duration", type=float, default=None,
                        help="override run.duration of every case, s")
    parser.add_argument("--smoke", action="store_true",
                        help="2 cases of 0.6 s (the CI mode)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    try:
        if args.source is not None:
            sweep, rows = sweeps.read_sweep(args.source)
        else:
            if args.smoke:
                sweep = sweeps.coordinators_sweep(SMOKE_DURATION, variants=SMOKE_VARIANTS,
                                                  kinds=SMOKE_KINDS, fixed=SMOKE_FIXED)
            else:
                sweep = sweeps.load("coordinators", duration=args.duration)
            rows = sweeps.run_sweep(sweep, args.out, workers=args.workers)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(sweeps.format_markdown(sweep, rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
