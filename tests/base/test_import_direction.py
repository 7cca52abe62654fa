"""Imports point down the house (docs/ARCHITECTURE.md): read from the source, not run.

Layers, lowest first: the base modules; ``io``; the stages in pipeline order; the
release reader (``dataset``) and ``viewer``; the sample generator; the command layer and
the CLI. A new subpackage must be given its place in ``LAYERS``. A module may import its own
subpackage, any lower layer's public modules and, from a lower stage, only public
names (never a ``_private`` module or name of another subpackage).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "corpus_tools"

BASE = (
    "errors",
    "checks",
    "cpu",
    "atomic",
    "timecode",
    "textio",
    "products",
    "digests",
    "reuse",
)
LAYERS = (
    "base",
    "io",
    "session",
    "sync",
    "segment",
    "propose",
    "headmotion",
    "face",
    "proxy",
    "qc",
    "release",
    "dataset",
    "viewer",
    "sample",
    "commands",
    "cli",
)


def _layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "base"  # corpus_tools/__init__.py
    top = parts[1]
    return "base" if top in BASE or top == "__init__" else top


def _imports(path: Path, module: str) -> list[tuple[str, int]]:
    """(imported module or module.name, line) for every corpus_tools import."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            found += [(f"{base}.{a.name}", node.lineno) for a in node.names]
    return [(name, line) for name, line in found if name.startswith("corpus_tools")]


def _modules() -> list[tuple[Path, str]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((path, ".".join(parts)))
    return out


def violations_in(path: Path, module: str) -> list[str]:
    """The imports of ``path`` (the source of ``module``) that break the rule."""
    bad = []
    own = _layer(module)
    for name, line in _imports(path, module):
        if name == "corpus_tools.__version__":
            continue
        other = _layer(name)
        where = f"{module}:{line}: imports {name}"
        if LAYERS.index(other) > LAYERS.index(own):
            bad.append(f"{where} (a {own} module importing the higher {other})")
        elif other not in (own, "base"):
            private = [p for p in name.split(".")[2:] if p.startswith("_")]
            if private:
                bad.append(f"{where} (another subpackage's private {private[0]})")
    return bad


def test_every_subpackage_has_a_layer() -> None:
    layers = {_layer(module) for _, module in _modules()}
    assert layers <= set(LAYERS), f"add {sorted(layers - set(LAYERS))} to LAYERS"


def test_imports_point_down() -> None:
    bad = [v for path, module in _modules() for v in violations_in(path, module)]
    assert bad == []


@pytest.mark.parametrize(
    ("module", "source", "why"),
    [
        ("corpus_tools.timecode", "from corpus_tools.sync import Sync", "higher sync"),
        ("corpus_tools.session.probe", "import corpus_tools.qc.measures", "higher qc"),
        ("corpus_tools.qc.measures", "from corpus_tools.sync._core import x", "private"),
        ("corpus_tools.face.mesh", "from corpus_tools.headmotion import _c", "private"),
        ("corpus_tools.face.mesh", "from ..headmotion.rigid import _fit", "private"),
    ],
)
def test_the_guard_sees_a_wrong_import(tmp_path, module, source, why) -> None:
    """The guard itself: an upward import or a sibling's private part is reported,
    a downward public import is not."""
    path = tmp_path / "m.py"
    path.write_text(source + "\n", encoding="utf-8")
    (found,) = violations_in(path, module)
    assert why in found
    path.write_text("from corpus_tools.session.layout import Layout\n", encoding="utf-8")
    assert violations_in(path, "corpus_tools.face.mesh") == []


def test_no_import_cycle() -> None:
    """No chain of imports (top-level or inside functions) leads back to its start;
    a subpackage's ``__init__`` re-exporting its own parts does not count."""
    modules = {module: path for path, module in _modules()}

    def target(name: str) -> str:
        while name not in modules:
            name = name.rsplit(".", 1)[0]
        return name

    graph = {
        m: {target(n) for n, _ in _imports(p, m)} - {m}
        for m, p in modules.items()
        if p.name != "__init__.py"
    }
    for m in graph:
        graph[m] = {t for t in graph[m] if modules[t].name != "__init__.py"}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                cycles.append([*stack[stack.index(t) :], t])
            elif t not in state:
                visit(t, [*stack, t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert cycles == []
