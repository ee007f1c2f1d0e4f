"""Regenerate bench/ns/generated.py from the symbolic Kane model (takes about a minute)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.ns import codegen, kane


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).resolve().parents[1] / "bench" / "ns" / "generated.py")
    parser.add_argument("--smoke", action="store_true", help="derive and generate, write nothing")
    args = parser.parse_args(argv)
    source = codegen.generate(kane.derive())
    if args.smoke:
        compile(source, "generated.py", "exec")
        print(f"generated {len(source.splitlines())} lines (not written)")
        return 0
    args.out.write_text(source)
    print(f"wrote {args.out} ({len(source.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
