"""The package layers, read from the source (AST), not from what happens to be imported.

``controllers`` never imports the bench, the MJCF models or MuJoCo: a coordinator sees
measurements and predictive-model arrays only (controllers/base.py). ``models`` builds MJCF
from the configuration and may import only ``bench.config``, ``bench.rig`` and ``bench.errors``
of the bench.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path, with_names: bool = False) -> set[str]:
    """Every module an ``import`` or ``from ... import`` in ``path`` names (absolute names);
    ``with_names``: ``from a import b`` gives ``a.b`` instead of ``a`` (a submodule, or a name
    of ``a`` that :func:`_resolve` maps back to it)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if with_names:
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
            else:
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
    allowed = {"bench.config", "bench.errors", "bench.rig"}
    bad = {m for m in imported_modules(path)
           if m.split(".")[0] == "bench" and m not in allowed or m.split(".")[0] == "controllers"}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_walker_sees_a_forbidden_import(tmp_path):
    """The check can fail: a file that imports the bench is reported."""
    f = tmp_path / "x.py"
    f.write_text("import numpy\nfrom bench.config import DT\n\ndef g():\n    import mujoco\n")
    assert imported_modules(f) == {"numpy", "bench.config", "mujoco"}


#: The bench's layers, lowest first: a module may import its own layer and those below it,
#: never one above (docs/design.md §2). ``bench`` itself and the leaf modules hold the
#: configuration every layer reads.
LAYERS = (
    ("leaf", ("bench", "bench.config", "bench.errors", "bench.limits", "bench.scenarios",
              "bench.load_files", "bench.rig")),
    ("ns", ("bench.ns",)),
    ("ps", ("bench.ps",)),
    ("plants", ("bench.plants",)),
    ("coordinators", ("bench.coordinators",)),
    ("loop", ("bench.loop",)),
    ("analysis", ("bench.analysis",)),
    ("app", ("bench.app", "bench.__main__")),
)


def layer_of(module: str) -> int | None:
    """The index in :data:`LAYERS` of a bench module (by its longest matching prefix), None for
    a module outside the bench."""
    best, rank = -1, None
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), index
    return rank


def imported_bench_modules(path: Path) -> set[str]:
    """:func:`imported_modules` of the bench, with ``from bench import x`` read as ``bench.x``
    (a submodule, or a name of ``bench`` itself, which is then its leaf layer)."""
    names = {m for m in imported_modules(path) if m.split(".")[0] == "bench"}
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module == "bench":
            names.update(f"bench.{alias.name}" for alias in node.names)
    return names


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@pytest.mark.parametrize("path", _sources("bench"), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_bench_module_imports_a_higher_layer(path):
    own = layer_of(module_name(path))
    assert own is not None, f"{path.relative_to(ROOT)} is in no layer of LAYERS"
    bad = sorted(m for m in imported_bench_modules(path) if layer_of(m) > own)
    assert not bad, (f"{path.relative_to(ROOT)} (layer {LAYERS[own][0]}) imports "
                     + ", ".join(f"{m} (layer {LAYERS[layer_of(m)][0]})" for m in bad))


def test_every_bench_package_is_in_a_layer():
    packages = {module_name(p) for p in _sources("bench") if p.name == "__init__.py"}
    assert all(layer_of(p) is not None for p in packages), packages


def test_the_layer_check_sees_an_upward_import(tmp_path):
    """The check can fail: the NS importing the loop is an arrow against the layers."""
    f = tmp_path / "x.py"
    f.write_text("from bench import coordinators\nfrom bench.loop import hybrid\n")
    assert imported_bench_modules(f) == {"bench", "bench.coordinators", "bench.loop"}
    assert layer_of("bench.ns.model") < layer_of("bench.loop.hybrid")
    assert layer_of("bench.config") == 0 and layer_of("bench.app.sweeps.spec") == len(LAYERS) - 1
    assert layer_of("numpy") is None


def _resolve(name: str, modules: set[str]) -> str | None:
    """The bench module ``name`` stands for: itself, or the module it is a name of
    (``bench.app.runner.score`` -> ``bench.app.runner``); None outside the known modules."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(sources: list[Path]) -> dict[str, set[str]]:
    """module -> the bench modules it imports (at any depth of the file: a function's import
    closes a circle as surely as the module's), packages importing their ``__init__`` kept."""
    modules = {module_name(p) for p in sources}
    graph: dict[str, set[str]] = {}
    for path in sources:
        name = module_name(path)
        targets = {_resolve(m, modules) for m in imported_modules(path, with_names=True)}
        graph[name] = {t for t in targets if t is not None and t != name}
    return graph


def cycles_within_layers(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected set of two or more modules of one layer (Tarjan), each as a
    sorted list: an import circle inside a layer."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for nxt in graph.get(node, ()):
            if layer_of(nxt) != layer_of(node) or nxt not in graph:
                continue
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_no_import_circle_inside_a_layer():
    """A module and the modules of its own layer form no circle of imports (bench/app's
    runner, truth, scoring, workers and processes import one way)."""
    circles = cycles_within_layers(import_graph(_sources("bench")))
    assert not circles, "import circles: " + "; ".join(" <-> ".join(c) for c in circles)


def test_the_circle_check_sees_a_circle(tmp_path):
    """The check can fail: two app modules importing each other, one of them in a function."""
    package = tmp_path / "bench" / "app"
    package.mkdir(parents=True)
    (package / "a.py").write_text("from bench.app import b\n")
    (package / "b.py").write_text("def f():\n    from bench.app.a import g\n")
    (package / "c.py").write_text("from bench.app.a import g\n")
    graph = {"bench.app.a": {"bench.app.b"}, "bench.app.b": {"bench.app.a"},
             "bench.app.c": {"bench.app.a"}}
    assert cycles_within_layers(graph) == [["bench.app.a", "bench.app.b"]]
    sources = sorted(package.glob("*.py"))
    modules = {module_name_in(p, tmp_path) for p in sources}
    read = {module_name_in(p, tmp_path): {_resolve(m, modules) for m in imported_modules(p, with_names=True)}
            for p in sources}
    assert read == graph
    assert cycles_within_layers(read) == [["bench.app.a", "bench.app.b"]]


def module_name_in(path: Path, root: Path) -> str:
    return ".".join(path.relative_to(root).with_suffix("").parts)
