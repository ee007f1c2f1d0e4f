"""The adaptive regulation coordinator's online estimates converging: adaptation.png.

Runs the ``mujoco-adaptive`` scenario (started from the configured pure-delay model, paper
Table 4) and draws its delay, transfer-system gain and cord-stiffness estimates over the
run, with the delay + lag model that ``rtht identify`` fits to the same plant (dashed: its
delay plus lag, the pure delay equivalent at low frequency)::

    python scripts/adaptation_plot.py                     # 10 s run, writes runs/adaptation.png
    python scripts/adaptation_plot.py --out docs          # maintainers: the README's figure
    python scripts/adaptation_plot.py --smoke --out /tmp/a.png   # 1 s run: checks the pipeline

``--out`` is a PNG file or a folder (then ``FOLDER/adaptation.png``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

#: Where the figure goes without ``--out``: the run folder, never the tracked docs/.
DEFAULT_OUT = Path("runs") / "adaptation.png"
FILE = "adaptation.png"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"the PNG to write, or a folder for {FILE} (default: "
                             f"{DEFAULT_OUT}; 'docs' rewrites the README's figure)")
    parser.add_argument("--smoke", action="store_true", help="1 s run: checks the pipeline only")
    args = parser.parse_args(argv)
    if args.out.is_dir() or not args.out.suffix:
        args.out = args.out / FILE

    from bench import scenarios
    from bench.analysis.identify import identify
    from bench.analysis.results import load
    from bench.app import plots, runner
    from bench.config import DT
    from bench.ps.ts_model import fit_ts_model

    overrides = ["run.duration=1.0"] if args.smoke else []
    scenario = scenarios.load("mujoco-adaptive", overrides)
    with tempfile.TemporaryDirectory() as tmp:
        metrics = runner.execute(scenario, out_dir=tmp, plots=False)
        series = dict(load(tmp).arrays)
    reference = None
    if not args.smoke:
        model = fit_ts_model(identify(scenarios.load("mujoco"), 0)["signals"])
        reference = {"delay_steps": [d + tau / DT for d, tau in zip(model.delay_steps,
                                                                    model.lag)]}
    fig = plots._figure(9, 7)
    def pct(value) -> str:   # None: not defined for this run (e.g. it ended before the load)
        return "-" if value is None else f"{value:.3g} %"

    j2 = metrics["J2"]["overall"]
    ref = metrics["reference_error"]["overall"]
    plots.draw_adaptation(fig, series, reference,
                          title=f"mujoco-adaptive: J2 {pct(j2)}, reference error {pct(ref)} "
                                "(dashed: open-loop identification, delay + lag)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=plots.DPI)
    print(f"wrote {args.out}" + (" (smoke mode: a 1 s run)" if args.smoke else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
