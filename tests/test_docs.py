"""Documents the code, help texts and docs cite must be in the repository.

A clone must carry its own documentation: every document named in a source, test, script,
TOML or Markdown file of the repository exists in it. A document is a ``*.md`` name with a
capital letter (README.md) or under ``docs/``; lower-case names elsewhere are the
bench's own output files (summary.md, paper_comparison.md).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: A file name ending in .md, with an optional directory part (docs/design.md, README.md).
CITED = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.md)\b")


def tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:      # not a git checkout (an sdist): every file below the root
        return [p for p in ROOT.rglob("*") if p.is_file() and ".venv" not in p.parts]
    return [ROOT / line for line in out.stdout.splitlines()]


def cited_documents(text: str) -> set[str]:
    return {name for name in CITED.findall(text)
            if name.startswith("docs/") or any(c.isupper() for c in name.rsplit("/", 1)[-1])}


def test_the_pattern_finds_citations():
    missing = "NOTES" + ".md"          # built here, so this file cites no missing document
    text = (f"see docs/design.md §3 and README.md; models/README.md and {missing}, "
            "not x.mdx, a.md5 or the output DIR/summary.md")
    assert cited_documents(text) == {"docs/design.md", "README.md", "models/README.md",
                                     missing}


def test_every_cited_document_exists():
    files = tracked_files()
    names = {p.name for p in files}
    paths = {p.relative_to(ROOT).as_posix() for p in files}
    missing = []
    for path in files:
        if path.suffix not in (".py", ".md", ".toml", ".txt") or not path.is_file():
            continue
        if path.resolve() == Path(__file__).resolve():
            continue                       # this file's own examples of citations
        for doc in cited_documents(path.read_text(encoding="utf-8", errors="replace")):
            found = doc in paths if "/" in doc else doc in names
            if not found:
                missing.append(f"{path.relative_to(ROOT)}: {doc}")
    assert not missing, "cited documents that the repository does not contain: " + "; ".join(missing)
