"""The package layers, read from the source (AST), not from what happens to be imported.

``controllers`` never imports the bench, the MJCF models or MuJoCo: a coordinator sees
measurements and predictive-model arrays only (controllers/base.py). ``models`` builds MJCF
from the configuration and may import only ``bench.config`` and ``bench.errors`` of the bench.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    """Every module an ``import`` or ``from ... import`` in ``path`` names (absolute names)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("path", _sources("controllers"), ids=lambda p: p.name)
def test_controllers_never_import_the_bench(path):
    bad = {m for m in imported_modules(path)
           if m.split(".")[0] in ("bench", "models", "mujoco")}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", _sources("models"), ids=lambda p: p.name)
def test_models_import_only_the_configuration(path):
    allowed = {"bench.config", "bench.errors"}
    bad = {m for m in imported_modules(path)
           if m.split(".")[0] == "bench" and m not in allowed or m.split(".")[0] == "controllers"}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_walker_sees_a_forbidden_import(tmp_path):
    """The check can fail: a file that imports the bench is reported."""
    f = tmp_path / "x.py"
    f.write_text("import numpy\nfrom bench.config import DT\n\ndef g():\n    import mujoco\n")
    assert imported_modules(f) == {"numpy", "bench.config", "mujoco"}
