"""The package's layering: no import runs upwards, no import cycle, a small top level.

Every import counts, those inside functions too; imports under ``if TYPE_CHECKING:`` do not
(they never run), nor do the lazy re-exports of a package ``__init__`` (names in a table,
imported on first use). The layer order is the one ``docs/design.md`` writes down.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "rslpf"

#: Lowest first. A module may import from its own layer's folder and from layers below it;
#: folders sharing a layer do not import each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("rslpf.errors",),
    ("rslpf", "rslpf.geometry", "rslpf.cache", "rslpf.cli", "rslpf.memory"),
    ("rslpf.radar", "rslpf.maps"),
    ("rslpf.net", "rslpf.sim"),
    ("rslpf.data",),
    ("rslpf.sensor",),
    ("rslpf.estimators",),
    ("rslpf.training", "rslpf.evaluation"),
    ("rslpf.baselines",),
    ("rslpf.run", "rslpf.evaluate", "rslpf.show", "rslpf.train", "rslpf.calibrate", "rslpf.export"),
)
MAX_TOP_LEVEL_MODULES = 14


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}


def _type_checking_blocks(tree: ast.AST) -> set[int]:
    """Line numbers inside ``if TYPE_CHECKING:`` blocks."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(name: str) -> set[str]:
    """The rslpf modules that ``name`` imports (resolved to modules, not names)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text())
    skip = _type_checking_blocks(tree)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            targets = [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [(module, a.name) for a in node.names]
        else:
            continue
        for module, attr in targets:
            if not module.startswith("rslpf"):
                continue
            if attr and f"{module}.{attr}" in MODULES:
                found.add(f"{module}.{attr}")
            elif module in MODULES:
                found.add(module)
    found.discard(name)
    return found


GRAPH = {name: imports_of(name) for name in MODULES}


def layer_of(name: str) -> tuple[int, str]:
    """(layer index, folder) of a module: the longest prefix among the layer entries."""
    best = None
    for i, folders in enumerate(LAYERS):
        for folder in folders:
            if (name == folder or name.startswith(folder + ".")) and (best is None or len(folder) > len(best[1])):
                best = (i, folder)
    assert best is not None, f"{name} belongs to no layer; add it to LAYERS and docs/design.md"
    return best


def test_top_level_is_small() -> None:
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top


def test_every_module_has_a_layer() -> None:
    for name in MODULES:
        layer_of(name)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_import_runs_upwards(name: str) -> None:
    mine, folder = layer_of(name)
    for target in sorted(GRAPH[name]):
        theirs, their_folder = layer_of(target)
        assert theirs < mine or (theirs == mine and their_folder == folder), (
            f"{name} (layer {mine}, {folder}) imports {target} (layer {theirs}, {their_folder})"
        )


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (a path that ends where it starts), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for name in sorted(graph):
        if name not in state and (found := visit(name)):
            return found
    return None


def test_no_import_cycles() -> None:
    cycle = find_cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_checker_finds_cycles_and_imports_inside_functions() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    # rslpf.evaluate imports the drives only inside main()
    assert "rslpf.data.drives" in imports_of("rslpf.evaluate")
