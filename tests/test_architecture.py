"""The import graph of the four packages, read from the sources (every `import`, also those inside
functions): no cycles, imports go one way (firmware_io and robot_bridge are leaves, scenarios sits on them,
hrc_localizer on top), and the composition root of `run` (runtime/session.py) is no library of the runtime:
no module under hrc_localizer/runtime imports it (the CLI and the loop benchmark do)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("firmware_io", "robot_bridge", "scenarios", "hrc_localizer")
ALLOWED = {"firmware_io": set(), "robot_bridge": set(), "scenarios": {"firmware_io", "robot_bridge"},
           "hrc_localizer": {"firmware_io", "robot_bridge", "scenarios"}}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The first-party module an import names (a name inside a module resolves to that module)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                names = [f"{base}.{a.name}" for a in node.names] or [base]
            else:
                continue
            for name in names:
                target = _resolve(name, modules)
                if target is not None and target != mod and target.split(".")[0] in PACKAGES:
                    graph[mod].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


GRAPH = import_graph()


def _is_package_init(mod: str) -> bool:
    return _modules()[mod].name == "__init__.py"


def test_the_graph_sees_the_code():
    assert "hrc_localizer.runtime.compose" in GRAPH["hrc_localizer.runtime.localizer_process"]
    assert "robot_bridge.panda_model" in GRAPH["scenarios.spec"]


def test_no_import_cycles():
    # a package's __init__ re-exporting its modules is not a cycle of the code: leave those edges out
    graph = {m: {t for t in ts if not (_is_package_init(t) and m.startswith(t + "."))} for m, ts in GRAPH.items()}
    assert _cycles(graph) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_go_one_way(package):
    wrong = sorted(f"{m} -> {t}" for m, ts in GRAPH.items() if m.split(".")[0] == package
                   for t in ts if t.split(".")[0] not in ALLOWED[package] | {package})
    assert wrong == []


def test_no_runtime_module_imports_the_composition_root_of_run():
    users = sorted(m for m, ts in GRAPH.items() if "hrc_localizer.runtime.session" in ts)
    assert "hrc_localizer.cli.run" in users
    assert [u for u in users if u.startswith("hrc_localizer.runtime.")] == []
