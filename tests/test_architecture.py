"""The package's layers run one way (docs/architecture.md).

Every import of a rooftops module by another — at the top of a file or
deferred into a function — is read from the source, and the test fails on an
import of a higher layer, on an import between two packages of the same
layer (recon and synth never import each other), and on any import cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rooftops"

#: layer of each module prefix (longest prefix wins); a module may import its
#: own package and any lower layer
LAYERS = {
    "rooftops.config": 0,
    "rooftops.core": 1,
    "rooftops.recon": 2,
    "rooftops.synth": 2,
    "rooftops.segment": 2,
    "rooftops.roofs": 2,
    "rooftops.segment.pipeline": 3,
    "rooftops.export": 4,
    "rooftops.evaluate": 5,
    "rooftops.tiles": 5,
    "rooftops.cli": 6,
    "rooftops.__main__": 7,
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(path: Path, known: set[str]) -> set[str]:
    """The rooftops modules that ``path`` imports (absolute or relative, anywhere in the file)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "rooftops")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "rooftops":
                continue
            # ``from rooftops.x import y`` where y is a module imports rooftops.x.y
            subs = {f"{target}.{a.name}" for a in node.names} & known
            found.update(subs or {target})
    found.discard(name)
    return {m for m in found if m in known}


def layer(name: str) -> tuple[str, int] | None:
    """(prefix, layer) of a module; None for the package root (rooftops.__version__)."""
    best = None
    for prefix, rank in LAYERS.items():
        if name == prefix or name.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, rank)
    return best


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports(path, set(mods)) for name, path in mods.items()}


def test_every_module_has_a_layer():
    missing = [m for m in modules() if m != "rooftops" and layer(m) is None]
    assert not missing, f"modules outside the declared layers: {missing}"


def test_imports_run_down_the_layers():
    bad = []
    for name, targets in graph().items():
        here = layer(name)
        if here is None:
            continue
        for target in targets:
            there = layer(target)
            if there is None or there[0] == here[0]:
                continue
            if there[1] > here[1]:
                bad.append(f"{name} imports {target} (layer {there[1]} above {here[1]})")
            elif there[1] == here[1]:
                bad.append(f"{name} imports {target} (sibling package of the same layer)")
    assert not bad, "\n".join(sorted(bad))


def test_no_import_cycles():
    g = graph()
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_docs_list_every_module():
    """docs/architecture.md names every module of the package (it stays true)."""
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text()
    missing = []
    for name, path in modules().items():
        if path.name == "__init__.py" and not path.read_text().strip():
            continue
        section = f"**`rooftops/{path.parent.relative_to(PACKAGE).as_posix()}/`**"
        if path.parent == PACKAGE:
            continue
        start = text.find(section)
        end = text.find("**`rooftops/", start + len(section))
        if start < 0 or f"| `{path.name}` |" not in text[start:end if end > 0 else None]:
            missing.append(name)
    assert not missing, f"docs/architecture.md does not list: {missing}"


@pytest.mark.parametrize("upward", ["rooftops.synth.scene", "rooftops.evaluate.metrics"])
def test_the_check_sees_an_upward_import(tmp_path, monkeypatch, upward):
    """The walker itself: a deferred import of a higher layer is found."""
    fake = tmp_path / "rooftops" / "core"
    fake.mkdir(parents=True)
    (tmp_path / "rooftops" / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "x.py").write_text(f"def f():\n    from {upward} import something\n")
    monkeypatch.setattr(f"{__name__}.PACKAGE", tmp_path / "rooftops")
    found = imports(fake / "x.py", {upward, "rooftops.core.x"})
    assert found == {upward}
    assert layer(upward)[1] > layer("rooftops.core.x")[1]
