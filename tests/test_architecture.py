"""The package's import structure: one-way stages, no import cycle, no private name shared.

The imports of every module under ``aris_ctrl/`` are read with :mod:`ast` (the code is not
run), resolved to ``aris_ctrl`` modules, and checked against the stage order documented in
``aris_ctrl/__init__.py`` (:data:`aris_ctrl.STAGES`): a module may import only from its own
stage or from stages before it.  Run this file directly (``python tests/test_architecture.py``)
to print the stage order and the import graph between stages.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "aris_ctrl"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The aris_ctrl module that ``name`` (a dotted module or module.attribute) is."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(mod: str, path: Path):
    """Yield (module, name, local, line) for each import of an aris_ctrl module: ``name``
    is the imported attribute (None when a module itself is imported) and ``local`` the
    name the import binds."""
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "aris_ctrl":
                    yield _resolve(a.name), None, a.asname or a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = node.module or ""
            if node.level:
                base = package.split(".")
                target = ".".join(base[: len(base) - node.level + 1] + [target])
                target = target.rstrip(".")
            if target.split(".")[0] != "aris_ctrl":
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in MODULES:  # `from package import module`
                    yield sub, None, a.asname or a.name, node.lineno
                else:
                    yield _resolve(target), a.name, a.asname or a.name, node.lineno


def import_graph() -> dict[str, set[str]]:
    """Module → the aris_ctrl modules it imports (anywhere in its body)."""
    graph = {m: set() for m in MODULES}
    for mod, path in MODULES.items():
        for target, _name, _local, _line in _imports(mod, path):
            if target and target != mod:
                graph[mod].add(target)
    return graph


def stage_of(mod: str) -> str:
    """The stage of a module: ``aris_ctrl.<stage>[.…]`` (the top package itself: ``""``)."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else ""


def _stages() -> list[str]:
    sys.path.insert(0, str(PKG.parent))
    import aris_ctrl

    return list(aris_ctrl.STAGES)


def _find_cycle(graph):
    """One import cycle as a list of modules, or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = dict.fromkeys(graph, WHITE)
    stack: list[str] = []

    def visit(m):
        colour[m] = GREY
        stack.append(m)
        for n in sorted(graph[m]):
            if colour[n] == GREY:
                return stack[stack.index(n):] + [n]
            if colour[n] == WHITE:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        colour[m] = BLACK
        return None

    for m in sorted(graph):
        if colour[m] == WHITE:
            found = visit(m)
            if found:
                return found
    return None


def stage_graph() -> dict[str, set[str]]:
    """Stage → the other stages it imports from."""
    out = defaultdict(set)
    for mod, targets in import_graph().items():
        for t in targets:
            if stage_of(t) != stage_of(mod):
                out[stage_of(mod)].add(stage_of(t))
    return out


def describe() -> str:
    """The stage order and which stages each imports from (the closing note's picture)."""
    stages = _stages()
    sg = stage_graph()
    lines = ["stage order (each imports only from stages above it):"]
    for s in stages:
        deps = sorted(sg.get(s, set()) - {""}, key=stages.index)
        mods = sorted(m for m in MODULES if stage_of(m) == s and m != "aris_ctrl")
        lines.append(f"  {s:<12} <- {', '.join(deps) or '(nothing in aris_ctrl)'}"
                     f"   [{len(mods)} module{'s' if len(mods) != 1 else ''}]")
    return "\n".join(lines)


def test_every_module_belongs_to_a_stage():
    stages = set(_stages())
    loose = sorted(m for m in MODULES if m != "aris_ctrl" and stage_of(m) not in stages)
    assert not loose, f"modules outside the stages of aris_ctrl.STAGES: {loose}"


def test_no_import_cycle():
    cycle = _find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_imports_run_down_the_pipeline():
    stages = _stages()
    rank = {s: i for i, s in enumerate(stages)}
    rank[""] = -1  # the top package (its __version__, STAGES)
    upward = []
    for mod, targets in import_graph().items():
        for t in targets:
            if mod != "aris_ctrl" and rank[stage_of(t)] > rank[stage_of(mod)]:
                upward.append(f"{mod} imports {t}")
    print(describe())
    assert not upward, "imports against the stage order:\n" + "\n".join(sorted(upward))


def test_no_private_name_crosses_a_module():
    """Neither ``from X import _name`` nor ``X._name`` with X another aris_ctrl module."""
    shared = []
    for mod, path in MODULES.items():
        where = path.relative_to(PKG.parent)
        modules = {}  # local name → the aris_ctrl module it is bound to
        for target, name, local, line in _imports(mod, path):
            if not target or target == mod:
                continue
            if name is None:  # `import aris_ctrl.a.b` binds aris_ctrl; `as Z` binds Z
                modules[local.split(".")[0]] = "aris_ctrl" if "." in local else target
            elif name.startswith("_") and not name.startswith("__"):
                shared.append(f"{where}:{line}: from {target} import {name}")
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                continue
            dotted, v = [], node.value
            while isinstance(v, ast.Attribute):
                dotted.insert(0, v.attr)
                v = v.value
            if not isinstance(v, ast.Name) or v.id not in modules:
                continue
            owner = _resolve(".".join([modules[v.id], *dotted]))
            if owner and owner != mod:
                shared.append(f"{where}:{node.lineno}: {owner}.{node.attr}")
    assert not shared, "private names used across modules:\n" + "\n".join(sorted(shared))


@pytest.mark.parametrize("stage", ["numerics"])
def test_leaf_stages_import_no_aris_stage(stage):
    """``numerics`` compiles and caches any CasADi Function: it knows nothing of ARIS."""
    allowed = {"", "errors", "conventions", "files", stage}
    bad = sorted(f"{m} imports {t}" for m, ts in import_graph().items()
                 if stage_of(m) == stage for t in ts if stage_of(t) not in allowed)
    assert not bad, "\n".join(bad)


if __name__ == "__main__":
    print(describe())
