"""The package's shape: stages in folders, an import graph without cycles, light imports.

The import graph is read from the source (every ``import`` and ``from ...
import``, function-level ones included, ``if TYPE_CHECKING:`` blocks left
out), so a cycle hidden behind a late import fails here as a top-level one
would.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vlctrl"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The vlctrl modules ``path`` imports anywhere in its body, TYPE_CHECKING aside."""
    this = _module_name(path)
    package = this if path.name == "__init__.py" else this.rpartition(".")[0]
    found: set[str] = set()

    def resolve(name: str) -> str | None:
        # the module itself, or the package an attribute is imported from
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for statement in node.orelse:
                visit(statement)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("vlctrl") and (target := resolve(alias.name)):
                    found.add(target)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            if base.startswith("vlctrl"):
                for alias in node.names:
                    target = resolve(f"{base}.{alias.name}") or resolve(base)
                    if target:
                        found.add(target)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    found.discard(this)
    return found


def _graph() -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {_module_name(path) for path in files}
    return {_module_name(path): _imports(path, modules) for path in files}


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def walk(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            # importing a package runs its __init__, so an edge to a package is an edge to it
            if state.get(target) == 1:
                return [*stack[stack.index(target) :], target]
            if target not in state and (cycle := walk(target)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := walk(node)):
            return cycle
    return None


def test_the_import_graph_has_no_cycle() -> None:
    graph = _graph()
    assert "vlctrl.controller" in graph and graph["vlctrl.scenario.specs"] <= {
        "vlctrl.errors",
        "vlctrl.scenario",
        "vlctrl.scenario.paper",
    }
    assert _find_cycle(graph) is None, " -> ".join(_find_cycle(graph) or [])


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_top_of_the_package_is_small_and_shadows_no_standard_module() -> None:
    top = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert len(top) <= 10, top
    assert {"controller", "bondgraph_ref"} <= set(top)  # the design card's files
    names = {_module_name(p).rpartition(".")[2] for p in PACKAGE.rglob("*.py")}
    assert not names & set(sys.stdlib_module_names) - {"__init__"}, names & set(
        sys.stdlib_module_names
    )
    stages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    expected = {"scenario", "arm", "references", "control", "sim", "results", "studies"}
    assert expected | {"bondgraph", "cli"} <= stages


def _loaded_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport sys; print(' '.join(sorted(sys.modules)))"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return set(out.split())


HEAVY = {"mujoco", "numba", "scipy", "control", "matplotlib"}


@pytest.mark.parametrize("code", ["import vlctrl", "import vlctrl.errors", "import vlctrl.cli"])
def test_importing_the_package_loads_no_heavy_library(code: str) -> None:
    assert not _loaded_after(code) & HEAVY


@pytest.mark.parametrize(
    ("argv", "allowed"),
    [
        (["--help"], set()),
        (["list"], set()),
        (["run", "--help"], set()),
        (["inspect", "--help"], set()),
        (["model", "--links", "4"], {"mujoco"}),  # it compiles what it prints
    ],
)
def test_commands_that_run_nothing_load_no_heavy_library(
    argv: list[str], allowed: set[str]
) -> None:
    code = (
        "import contextlib, io\n"
        "from vlctrl.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit:\n"
        "        pass"
    )
    assert not _loaded_after(code) & (HEAVY - allowed), _loaded_after(code) & HEAVY


def test_importing_the_sim_loop_for_a_python_controller_loads_no_numba() -> None:
    loaded = _loaded_after("import vlctrl.sim.loop, vlctrl.sim.runner")
    assert "numba" not in loaded and "mujoco" in loaded


def test_a_stale_numba_cache_is_dropped_when_what_it_inlines_changes(tmp_path: Path) -> None:
    from vlctrl.jit import drop_stale_cache

    module = tmp_path / "loops.py"
    module.write_text("x = 1\n")
    cached = [tmp_path / "loops.run-10.py311.nbi", tmp_path / "loops.run-10.py311.1.nbc"]
    other = tmp_path / "kernels.law-3.py311.nbi"
    for path in [*cached, other]:
        path.write_text("cached")
    sys.path.insert(0, str(tmp_path))
    try:
        assert drop_stale_cache(tmp_path, str(module), ["loops"])  # first sight: no stamp yet
        assert not any(path.exists() for path in cached) and other.exists()
        for path in cached:
            path.write_text("cached")
        assert not drop_stale_cache(tmp_path, str(module), ["loops"])  # unchanged: kept
        assert all(path.exists() for path in cached)
        module.write_text("x = 2\n")
        assert drop_stale_cache(tmp_path, str(module), ["loops"])  # a dependency changed
        assert not any(path.exists() for path in cached)
    finally:
        sys.path.remove(str(tmp_path))
