"""Reproduce the paper's Tables 1-6 with the bench and write them beside the paper's values.

    python scripts/reproduce_paper.py --out runs/paper          # full (about 2 minutes)
    python scripts/reproduce_paper.py --out /tmp/p --smoke      # seconds: checks the pipeline

Writes DIR/paper_comparison.md and the run directories it came from (ideal/, mujoco/,
identify/, table3/).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench import identify, runner, scenarios, sweeps
from bench.config import CELL_NAMES, DOF_NAMES

# Source: paper Table 1 (J1, J2 of the vRTHT) and Table 2 (J3).
TABLE_1_J2 = (0.024, 0.018, 0.057, 0.012, 0.014, 0.004, 0.017)
TABLE_2_J3 = (0.009, 0.013, 0.008, 0.013, 0.011)
# Source: paper Table 3 (J1, J2, J3 for baseline, k/2, 2k, tau/2, 2tau).
TABLE_3 = {"baseline": (0, 0.017, 0.011), "k_half": (0, 0.319, 0.020), "k_double": (0, 0.207, 0.006),
           "tau_half": (1, 2.321, 0.018), "tau_double": (0, 1.353, 0.010)}
# Source: paper Table 4 (identified lag, control steps) and its average.
TABLE_4 = (103, 97, 92, 84, 89, 90, 92.5)
# Source: paper Table 5 (J1, J2 of the RTHT) and Table 6 (J3).
TABLE_5_J1 = (10, 4, 3, -9, -4, -1, 9)
TABLE_5_J2 = (1.47, 1.11, 2.55, 1.28, 0.76, 5.48, 1.42)
TABLE_6_J3 = (8.72, 10.94, 5.88, 13.99, 11.26)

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

    ideal = runner.execute(scenarios.load("ideal", duration), args.out / "ideal")
    lines += ["## Tables 1-2: vRTHT (`rtht run ideal`)", "", *_header(DOFS)]
    lines += _rows("J1", DOFS, (0,) * 7, ideal["J1"]) + _rows("J2 %", DOFS, TABLE_1_J2, ideal["J2"])
    lines += ["", *_header(CELLS), *_rows("J3 %", CELLS, TABLE_2_J3, ideal["J3"]), ""]

    table3 = sweeps.run_sweep(sweeps.load("paper-table3", 1.5 if args.smoke else None),
                              args.out / "table3", workers=args.workers)
    lines += ["## Table 3: model mismatch (`rtht sweep paper-table3`)", "",
              "| case | J1 (paper) | J1 | J2 % (paper) | J2 % | J3 % (paper) | J3 % |",
              "|---|---|---|---|---|---|---|"]
    for row, (case, paper) in zip(table3, TABLE_3.items()):
        lines.append(f"| {row.get('id', case)} | {paper[0]} | {_fmt(row.get('J1'))} | {paper[1]} | "
                     f"{_fmt(row.get('J2'))} | {paper[2]} | {_fmt(row.get('J3'))} |")
    lines.append("")

    mujoco_scenario = scenarios.load("mujoco", duration)
    lags = identify.run_identification(mujoco_scenario, args.out / "identify")["lag_steps"]
    lines += ["## Table 4: identified delay (`rtht identify`)", "", *_header(DOFS[:-1] + ("average",)),
              "| lag (paper) | " + " | ".join(_fmt(v) for v in TABLE_4) + " |",
              "| lag (bench) | " + " | ".join(_fmt(lags[n]) for n in (*DOF_NAMES, "average")) + " |", ""]

    lab = runner.execute(mujoco_scenario, args.out / "mujoco")
    lines += ["## Tables 5-6: RTHT on the MuJoCo plant (`rtht run`)", "", *_header(DOFS)]
    lines += _rows("J1", DOFS, TABLE_5_J1, lab["J1"]) + _rows("J2 %", DOFS, TABLE_5_J2, lab["J2"])
    lines += ["", *_header(CELLS), *_rows("J3 %", CELLS, TABLE_6_J3, lab["J3"]),
              *_rows("J3 dynamic %", CELLS, ("-",) * 5, lab["J3_dynamic"]), ""]

    report = args.out / "paper_comparison.md"
    report.write_text("\n".join(lines) + "\n")
    print(report.read_text())
    failed = [m["status"] for m in (ideal, lab) if m["status"] != "completed"]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
