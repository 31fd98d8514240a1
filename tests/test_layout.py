"""The package's layout is its design: each layer imports only the layers below it (README "Layout"),
no module is longer than 400 lines, and the library never imports the top-level ``analysis`` package."""
import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "afcjax"
# Lowest first. A module may import its own layer and those before it.
LAYERS = (
    ("afcjax._struct", "afcjax.validation", "afcjax._split", "afcjax.unroll", "afcjax.fused"),
    ("afcjax.physics",),
    ("afcjax.control",),
    ("afcjax.sim",),
    ("afcjax.io",),
    ("afcjax.paper",),
    ("afcjax.sweep",),
    ("afcjax.tune",),
    ("afcjax.mjx", "afcjax.cli", "afcjax"),
)
MAX_LINES = 400


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(module: str) -> int:
    best, level = -1, None
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, level = len(prefix), i
    return level


def import_graph() -> dict[str, set[str]]:
    """{module: afcjax modules it imports} over every module of the package, function-level imports too."""
    graph = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        name = _module_name(path)
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                for a in node.names:  # "from P import M" imports the module P.M when there is one, else P
                    sub = PACKAGE.parent / f"{node.module}.{a.name}".replace(".", "/")
                    is_module = sub.with_suffix(".py").exists() or (sub / "__init__.py").exists()
                    deps.add(f"{node.module}.{a.name}" if is_module else node.module)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
        graph[name] = {d for d in deps if d == "afcjax" or d.startswith(("afcjax.", "analysis"))} - {name}
    return graph


def test_every_module_has_a_layer():
    assert [m for m in import_graph() if _layer(m) is None] == []


def test_layers_import_only_downward():
    upward = []
    for module, deps in import_graph().items():
        for dep in deps:
            if dep.startswith("analysis") or dep == "afcjax" and module != "afcjax":
                upward.append((module, dep))
            elif dep != "afcjax" and _layer(dep) > _layer(module):
                upward.append((module, dep))
    assert upward == []


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_over_400_lines(path):
    assert len(path.read_text().splitlines()) <= MAX_LINES
