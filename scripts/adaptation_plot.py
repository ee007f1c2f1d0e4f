"""The adaptive regulation coordinator's online estimates converging: docs/adaptation.png.

Runs the ``mujoco-adaptive`` scenario (started from the configured pure-delay model, paper
Table 4) and draws its delay, transfer-system gain and cord-stiffness estimates over the
run, with the delay + lag model that ``rtht identify`` fits to the same plant (dashed: its
delay plus lag, the pure delay equivalent at low frequency)::

    python scripts/adaptation_plot.py                     # 10 s run, writes docs/adaptation.png
    python scripts/adaptation_plot.py --smoke --out /tmp/a.png   # 1 s run: checks the pipeline
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "adaptation.png"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="the PNG to write")
    parser.add_argument("--smoke", action="store_true", help="1 s run: checks the pipeline only")
    args = parser.parse_args(argv)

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
