"""The package's structure: no import cycles, no private names across modules, one source per name.

The import graph is read from the sources (every ``from . import``, also those
inside functions, which is how a cycle used to hide: ``control`` imported
``singular`` lazily, ``simulation`` imported ``fast``); a cycle among the
package's modules fails the test and names its members.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import reactionless

PACKAGE = Path(reactionless.__file__).resolve().parent
EXTENSIONS = {"_engine"}  # compiled, not a source module


def _modules() -> dict[str, Path]:
    mods = {}
    for f in PACKAGE.rglob("*.py"):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = f
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]):
    """``(target module, imported names)`` of every relative import of module ``name``."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
            yield target, [a.name for a in node.names]


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph = {m: set() for m in mods}
    for m, path in mods.items():
        for target, names in _imports(m, path, mods):
            submodules = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods]
            if submodules:
                graph[m].update(submodules)
            elif target in mods and target != "reactionless":  # the package itself is imported first anyway
                graph[m].add(target)
            graph[m].discard(m)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    """The check itself: a planted two-module and three-module cycle are found, a chain is not."""
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_graph_sees_lazy_imports():
    """An import inside a function is an edge too (``sim.simulate`` imports ``sim.compiled`` lazily)."""
    graph = _graph()
    assert "reactionless.sim.compiled" in graph["reactionless.sim"]
    assert "reactionless.singular" in graph["reactionless.laws"]
    assert "reactionless.sim.phase" in graph["reactionless.sim"]


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_no_private_name_is_imported_from_another_module():
    mods = _modules()
    offenders = []
    for m, path in mods.items():
        for target, names in _imports(m, path, mods):
            for n in names:
                if n.startswith("_") and not n.startswith("__") and n not in EXTENSIONS and n != "_threads":
                    offenders.append(f"{m} imports {target}.{n}")
    assert offenders == []


def test_law_names_live_in_the_registry_alone():
    """No module but ``laws`` (and each law's own class) spells the list of built-in laws."""
    from reactionless import laws

    pattern = re.compile(r"""["']paper["']\s*,\s*["'](dls|no-rns)["']""")
    hits = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py") if pattern.search(p.read_text(encoding="utf-8"))]
    assert hits == []
    assert laws.NAMES[0] == "paper"


def test_engine_names_live_in_one_place():
    """The engine names are spelled as a list only in ``engines``; the CLI, the config and the loops read them."""
    pattern = re.compile(r"""[\[(]\s*["']fast["']\s*,\s*["']reference["']\s*[\])]""")
    hits = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py") if pattern.search(p.read_text(encoding="utf-8"))]
    assert hits == ["engines.py"]
