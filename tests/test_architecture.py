"""The package's shape: stages in folders, an import graph without cycles, light imports.

The import graph is read from the source (every ``import`` and ``from ...
import``, function-level ones included, ``if TYPE_CHECKING:`` blocks left
out), so a cycle hidden behind a late import fails here as a top-level one
would. It is checked twice: between modules, and between folders (each
subpackage of ``vlctrl/`` one node, each top-level module its own), where
data flows one way: no two folders import each other, directly or round a loop.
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
        "vlctrl.scenario.spelling",  # a leaf: how a message names a setting
    }
    assert _find_cycle(graph) is None, " -> ".join(_find_cycle(graph) or [])


def _folder(module: str) -> str:
    """The folder of ``vlctrl/`` a module is in (``sim``), or a top-level module's own name."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _folder_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module graph between folders: folder A -> B if a module of A imports one of B."""
    folders: dict[str, set[str]] = {}
    for source, targets in graph.items():
        here = _folder(source)
        folders.setdefault(here, set()).update(_folder(t) for t in targets if _folder(t) != here)
    return folders


def _imports_between(graph: dict[str, set[str]], a: str, b: str) -> list[str]:
    """The module imports that make folder ``a`` import folder ``b`` (for messages)."""
    return sorted(
        f"{source} -> {target}"
        for source, targets in graph.items()
        if _folder(source) == a
        for target in targets
        if _folder(target) == b
    )


def _two_way(folders: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted((a, b) for a in folders for b in folders[a] if a < b and a in folders.get(b, ()))


# Two-way imports known and not yet broken (none now). The test below fails as soon as one
# of them is gone, so that its entry is removed with the change that breaks it.
PENDING_TWO_WAY: set[tuple[str, str]] = set()


def test_no_two_folders_import_each_other() -> None:
    graph = _graph()
    folders = _folder_graph(graph)
    assert {"sim", "results", "scenario", "control", "api", "vlctrl"} <= set(folders)
    both = _two_way(folders)
    assert PENDING_TWO_WAY <= set(both), f"no longer two-way: {PENDING_TWO_WAY - set(both)}"
    new = [pair for pair in both if pair not in PENDING_TWO_WAY]
    assert not new, "; ".join(
        f"{a} <-> {b}: {_imports_between(graph, a, b)} / {_imports_between(graph, b, a)}"
        for a, b in new
    )


def _without_pending(folders: dict[str, set[str]]) -> dict[str, set[str]]:
    return {
        a: {b for b in targets if (a, b) not in PENDING_TWO_WAY} for a, targets in folders.items()
    }


def test_the_folders_import_each_other_without_a_cycle() -> None:
    folders = _without_pending(_folder_graph(_graph()))
    assert _find_cycle(folders) is None, " -> ".join(_find_cycle(folders) or [])


def _reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen: set[str] = set()
    todo = [start]
    while todo:
        node = todo.pop()
        for target in graph.get(node, ()):
            if target not in seen:
                seen.add(target)
                todo.append(target)
    return seen


@pytest.mark.parametrize(
    ("source", "target"),
    [
        ("sim", "results"),  # sim steps and records; scoring is the pipeline's
        ("results", "sim"),  # results scores and writes what it is given
        ("scenario", "control"),  # the scenario loader is given the registries
        ("scenario", "references"),
        ("api", "cli"),  # the API and the CLI are peers over the pipeline
        ("recording", "sim"),  # the recording contract is a leaf
        ("recording", "results"),
    ],
)
def test_a_stage_does_not_reach_what_it_must_not(source: str, target: str) -> None:
    folders = _without_pending(_folder_graph(_graph()))
    reached = _reachable(folders, source)
    assert target not in reached, f"{source} reaches {target} through {sorted(reached)}"


def test_the_folder_checks_find_what_they_look_for() -> None:
    graph = {
        "vlctrl.sim.batch": {"vlctrl.results.metrics"},
        "vlctrl.results.mcap.recorder": {"vlctrl.sim.loop"},
        "vlctrl.api": {"vlctrl.pipeline.runs"},
        "vlctrl.pipeline.runs": {"vlctrl.cli.run"},
    }
    folders = _folder_graph(graph)
    assert folders == {
        "sim": {"results"},
        "results": {"sim"},
        "api": {"pipeline"},
        "pipeline": {"cli"},
    }
    assert _two_way(folders) == [("results", "sim")]
    assert _find_cycle(folders) == ["results", "sim", "results"]
    assert "cli" in _reachable(folders, "api")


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
