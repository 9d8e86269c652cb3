"""The package's layers import one way only (docs/design.md, "Layout")."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "drake_flexloop"

#: Rank of each layer: a module may import only from layers of lower or equal rank.
RANK = {"resources": 0, "parallel": 0, "outputs": 0, "model": 1, "control": 2, "systems": 3, "experiments": 4, "analysis": 5, "sweeps": 6, "plots": 7,
        "cli": 8}


def _layer(module: str) -> str:
    """The layer of a dotted module name inside the package."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path):
    """Dotted names of the drake_flexloop modules that ``path`` imports."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("drake_flexloop."):
                yield node.module
            elif node.module == "drake_flexloop":
                for alias in node.names:
                    if not alias.name.startswith("__"):  # __version__ and the like are not modules
                        yield f"drake_flexloop.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("drake_flexloop."):
                    yield alias.name


MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


def test_every_module_is_in_a_layer():
    """Each module of the package belongs to one of the named layers."""
    for path in MODULES:
        rel = path.relative_to(PACKAGE)
        if rel.name == "__init__.py" and len(rel.parts) == 1:
            continue
        assert rel.parts[0].removesuffix(".py") in RANK, rel


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path):
    """No module imports from a layer above its own ((resources, parallel, outputs) <- model <- control <- systems <-
    experiments <- analysis <- sweeps <- plots <- cli)."""
    rel = path.relative_to(PACKAGE)
    own = rel.parts[0].removesuffix(".py")
    if own not in RANK:
        return
    for target in _imports(path):
        layer = _layer(target)
        assert layer in RANK, f"{rel} imports {target}, which is in no layer"
        assert RANK[layer] <= RANK[own], f"{rel} ({own}) imports {target} ({layer}), a layer above it"


@pytest.mark.parametrize("name", ["resources", "parallel", "outputs"])
def test_the_bottom_layer_imports_nothing_of_the_package(name):
    """resources.py, parallel.py and outputs.py sit below every layer: the studies and the command line share
    them, so they import no module of the package (the package's ``__version__`` is not a module)."""
    assert list(_imports(PACKAGE / f"{name}.py")) == []
