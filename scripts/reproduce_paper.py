"""Reproduce the paper's Tables 1-6 with the bench and write them beside the paper's values.

    python scripts/reproduce_paper.py --out runs/paper          # full (about 2 minutes)
    python scripts/reproduce_paper.py --out /tmp/p --smoke      # seconds: checks the pipeline

Writes DIR/paper_comparison.md and the run directories it came from (ideal/, mujoco/,
identify/, table3/). The paper's values come from bench/analysis/paper.py; its J3 stands beside the
bench's J3_dynamic (eq. (38) on the dynamic force; bench/analysis/paper.py says why), with the bench's
J3 on the total force in a row of its own.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench import scenarios
from bench.analysis import identify
from bench.analysis.paper import (TABLE_1_J1, TABLE_1_J2, TABLE_2_J3, TABLE_3, TABLE_4, TABLE_5_J1,
                                  TABLE_5_J2, TABLE_6_J3)
from bench.app import runner, sweeps
from bench.config import CELL_NAMES, DOF_NAMES

DOFS = (*DOF_NAMES, "overall")
CELLS = (*CELL_NAMES, "overall")


def _fmt(value, digits: int = 3) -> str:
    if value is None or isinstance(value, str):
        return value or "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}"


def _rows(label: str, names: tuple[str, ...], paper, bench: dict) -> list[str]:
    return [f"| {label} (paper) | " + " | ".join(_fmt(v) for v in paper) + " |",
            f"| {label} (bench) | " + " | ".join(_fmt(bench.get(n)) for n in names) + " |"]


def _j3_rows(paper, metrics: dict) -> list[str]:
    """The paper's J3 beside the bench's J3 dynamic (on lam - lam(0); bench/analysis/paper.py says why),
    then the bench's J3 on the total force."""
    return ["| J3 % (paper) | " + " | ".join(_fmt(v) for v in paper) + " |",
            "| J3 dynamic % (bench, on lam - lam(0)) | "
            + " | ".join(_fmt(metrics["J3_dynamic"].get(n)) for n in CELLS) + " |",
            "| J3 % (bench, on the total force) | "
            + " | ".join(_fmt(metrics["J3"].get(n)) for n in CELLS) + " |"]


def _header(names: tuple[str, ...]) -> list[str]:
    return ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/paper"))
    parser.add_argument("--smoke", action="store_true", help="1.5 s runs: checks the pipeline only")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    duration = ["run.duration=1.5"] if args.smoke else []
    args.out.mkdir(parents=True, exist_ok=True)
    lines = ["# The paper's tables reproduced", "",
             "Smoke mode (1.5 s runs): the numbers check the pipeline, not the method." if args.smoke
             else "Full 10 s runs on the default scenarios (seed 0).", ""]

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    say("Tables 1-2: rtht run ideal ...")
    ideal = runner.execute(scenarios.load("ideal", duration), args.out / "ideal",
                           force=True)
    lines += ["## Tables 1-2: vRTHT (`rtht run ideal`)", "", *_header(DOFS)]
    lines += _rows("J1", DOFS, TABLE_1_J1, ideal["J1"]) + _rows("J2 %", DOFS, TABLE_1_J2, ideal["J2"])
    lines += ["", *_header(CELLS), *_j3_rows(TABLE_2_J3, ideal), ""]

    say("Table 3: rtht sweep paper-table3 ...")
    table3 = sweeps.run_sweep(sweeps.load("paper-table3", 1.5 if args.smoke else None),
                              args.out / "table3", workers=args.workers)
    lines += ["## Table 3: model mismatch (`rtht sweep paper-table3`)", "",
              "The paper's J3 beside the bench's J3 dynamic (on lam - lam(0)); J3 on the total "
              "force last.", "",
              "| case | J1 (paper) | J1 | J2 % (paper) | J2 % | J3 % (paper) | J3 dynamic % | "
              "J3 % (total force) |",
              "|---|---|---|---|---|---|---|---|"]
    for row, (case, paper) in zip(table3, TABLE_3.items()):
        lines.append(f"| {row.get('id', case)} | {paper[0]} | {_fmt(row.get('J1'))} | {paper[1]} | "
                     f"{_fmt(row.get('J2'))} | {paper[2]} | {_fmt(row.get('J3_dynamic'))} | "
                     f"{_fmt(row.get('J3'))} |")
    lines.append("")

    say("Table 4: rtht identify ...")
    mujoco_scenario = scenarios.load("mujoco", duration)
    lags = identify.run_identification(mujoco_scenario, args.out / "identify")["lag_steps"]
    lines += ["## Table 4: identified delay (`rtht identify`)", "", *_header(DOFS[:-1] + ("average",)),
              "| lag (paper) | " + " | ".join(_fmt(v) for v in TABLE_4) + " |",
              "| lag (bench) | " + " | ".join(_fmt(lags[n]) for n in (*DOF_NAMES, "average")) + " |", ""]

    say("Tables 5-6: rtht run ...")
    lab = runner.execute(mujoco_scenario, args.out / "mujoco", force=True)
    lines += ["## Tables 5-6: RTHT on the MuJoCo plant (`rtht run`)", "", *_header(DOFS)]
    lines += _rows("J1", DOFS, TABLE_5_J1, lab["J1"]) + _rows("J2 %", DOFS, TABLE_5_J2, lab["J2"])
    lines += ["", *_header(CELLS), *_j3_rows(TABLE_6_J3, lab), ""]

    report = args.out / "paper_comparison.md"
    report.write_text("\n".join(lines) + "\n")
    print(report.read_text())
    failed = [m["status"] for m in (ideal, lab) if m["status"] != "completed"]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
