"""The layers of the code, read off its source: imports point one way (the command line above the
studies, the learned baselines, the search, the files and tables, the error and interrupt
modules, and :mod:`wmr_gym` under all of them), no import cycle anywhere (imports inside functions
included; those under ``TYPE_CHECKING`` are exempt), no module imports another's private name,
and every package reaches the wheel."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"tune": ROOT / "tune", "wmr_gym": ROOT / "src" / "wmr_gym"}
# Lowest first; a module may import its own layer's modules and the layers below, never above.
LAYERS = (
    ("wmr_gym",),
    ("tune.errors", "tune.interrupts", "tune.defaults", "tune.blas"),
    ("tune.files", "tune.report"),
    ("tune.search",),
    ("tune.rl",),
    ("tune.studies",),
    ("tune.commands", "tune.__main__"),
)
# tune/__init__.py itself, which imports nothing when imported, and loads tune.run (of
# tune.search) on first use: with the command line, at the top
PACKAGE_ROOT = ("tune", len(LAYERS) - 1)


def module_name(path: Path) -> str:
    for package, folder in SOURCES.items():
        if path.is_relative_to(folder):
            parts = [package, *path.relative_to(folder).with_suffix("").parts]
            return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    raise ValueError(path)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for folder in SOURCES.values() for p in sorted(folder.rglob("*.py"))}


MODULES = project_modules()


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports(path: Path) -> list[tuple[str, list[str]]]:
    """``(module, [names])`` of every import statement in the file, at any depth, but those
    under ``if TYPE_CHECKING:``; relative imports resolved against the file's package."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: list[tuple[str, list[str]]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((alias.name, []) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module
            found.append((target, [alias.name for alias in node.names]))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), str(path)))
    return found


def edges() -> dict[str, set[str]]:
    """Module -> the project modules it names in its imports (``from pkg import mod`` names the
    submodule ``pkg.mod`` where there is one, else the package ``pkg``)."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for module, path in MODULES.items():
        for target, names in imports(path):
            if target.split(".")[0] not in SOURCES:
                continue
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
            if subs:
                graph[module].update(subs)
            if len(subs) < len(names) or not names:
                graph[module].add(target)
    return graph


def layer(module: str) -> int:
    if module == PACKAGE_ROOT[0]:
        return PACKAGE_ROOT[1]
    best = None
    for rank, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[1]:
                    best = (rank, len(prefix))
    assert best is not None, f"{module} is in no layer"
    return best[0]


def test_every_module_is_in_a_layer():
    for module in MODULES:
        layer(module)


def test_imports_point_down_the_layers():
    wrong = [
        f"{module} imports {target}"
        for module, targets in edges().items()
        for target in targets
        if layer(target) > layer(module)
    ]
    assert not wrong, wrong


def test_there_is_no_import_cycle():
    graph = edges()
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        path.append(module)
        for target in sorted(graph.get(module, ())):
            if state.get(target) == 1:
                return path[path.index(target) :] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        state[module] = 2
        path.pop()
        return None

    for module in sorted(graph):
        if module not in state:
            cycle = visit(module)
            assert cycle is None, " -> ".join(cycle)


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


@pytest.mark.parametrize("folder", ["tune", "src", "tests"])
def test_no_module_imports_a_private_name_of_another(folder):
    offenders = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        own = module_name(path) if folder != "tests" else path.stem
        for target, names in imports(path) if folder != "tests" else _test_imports(path):
            if target == own:
                continue
            private = [p for p in target.split(".") if _private(p)] + [
                n for n in names if _private(n)
            ]
            if private:
                offenders.append(f"{path.relative_to(ROOT)}: {target} {private}")
    assert not offenders, offenders


def _test_imports(path: Path) -> list[tuple[str, list[str]]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.extend((alias.name, []) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.append((node.module, [alias.name for alias in node.names]))
    return found


def test_every_package_reaches_the_wheel():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    packages = {module_name(p) for p in MODULES.values() if p.name == "__init__.py"}
    assert listed == packages


def test_the_console_script_is_the_module_entry_point():
    """``wmr-tune`` runs what ``python -m tune`` runs, under the same interrupt contract."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert config["project"]["scripts"] == {"wmr-tune": "tune.__main__:main"}


def test_the_command_line_parses_without_importing_any_extra():
    """Building every command's parser (what ``--help`` and every bad-input refusal do) imports
    none of the optional extras, so ``python -m tune`` runs without them."""
    script = (
        "import sys; from tune.commands import build_parser; build_parser()\n"
        "print(sorted(m for m in ('stable_baselines3', 'torch', 'casadi', 'dask', 'distributed',"
        " 'ray') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout
