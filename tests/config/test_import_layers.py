"""The packages' layers import one way: checked in fresh interpreters and on the source."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUN_LAYER = {"cosim.lockstep", "cosim.netrun", "cosim.runner", "cosim.sweep"}
CONFIG_LAYER = ["cosim.configload", "cosim.scenario", "cosim.sweepconfig"]


def _imported_by(code: str) -> set[str]:
    """Modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    ("code", "never"),
    [
        ("import channels", {"torch", "cosim", "learners"}),
        ("import learners", {"simpy", "numba", "cosim"}),
        *[(f"import {m}", {"torch", *RUN_LAYER}) for m in CONFIG_LAYER],
        # validating a learning scenario reads the learner configs, not their torch code
        (
            "from cosim.scenario import load_scenario\nload_scenario('scenarios/paper_exp2.yaml')",
            {"torch", "simpy", *RUN_LAYER},
        ),
        ("import learners", {"torch"}),  # the configs load with the package, the rest lazily
        # validating a network-only scenario needs neither torch nor the run code
        (
            "from cosim.scenario import scenario_from_dict\n"
            "scenario_from_dict({'network': {'topology': {'kind': 'grid', 'n_agents': 9}},"
            " 'traffic': {}, 'sweep': {'seeds': [0, 1]}})",
            {"torch", *RUN_LAYER},
        ),
    ],
)
def test_layers_import_one_way(code: str, never: set[str]) -> None:
    got = _imported_by(code)
    assert not {m for m in got if m in never or m.split(".")[0] in never}


def test_learners_use_only_the_config_kit_of_channels() -> None:
    """``learners`` shares the config kit (``channels.fields``) and nothing else of
    ``channels``: the package's names load lazily, so the network code stays out."""
    got = _imported_by("import learners")
    assert {m for m in got if m.split(".")[0] == "channels"} == {"channels", "channels.fields"}


def test_the_config_kit_imports_only_the_standard_library() -> None:
    got = _imported_by("import channels.fields")
    assert not {m for m in got if m.split(".")[0] in ("numpy", "simpy", "yaml", "torch")}


def _static_imports(path: Path, package: str) -> set[str]:
    """Every ``cosim``/``channels``/``learners`` module ``path`` imports, at any depth of
    the file (function-level imports included: a circle through them is still a circle;
    imports under ``if TYPE_CHECKING:`` left out, they never run)."""
    tree = ast.parse(path.read_text())
    for block in ast.walk(tree):  # imports for type checkers only never run: not a circle
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test):
            block.body = []
    mods: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods.add(node.module)
            mods.update(f"{node.module}.{a.name}" for a in node.names)
    known = {p.stem for p in (ROOT / package).glob("*.py")}
    return {
        m
        for m in mods
        if m.split(".")[0] in ("cosim", "channels", "learners")
        and ((m.count(".") == 1 and m.split(".")[1] in known) or m.split(".")[0] != package)
    }


def _find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (depth first), or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return [*path[path.index(dep) :], dep]
            if dep not in state:
                found = visit(dep, [*path, dep])
                if found:
                    return found
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node, [node])
            if found:
                return found
    return None


def test_the_circle_finder_finds_circles() -> None:
    assert _find_circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_circle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


@pytest.mark.parametrize("package", ["cosim", "channels", "learners"])
def test_no_import_circles_in_the_packages(package: str) -> None:
    """Modules of one package form no cycle of imports (so each layer can be read and
    loaded on its own)."""
    graph: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).glob("*.py")):
        name = f"{package}.{path.stem}" if path.stem != "__init__" else package
        deps = _static_imports(path, package)
        graph[name] = {d for d in deps if d.startswith(f"{package}.") and d != name}
    circle = _find_circle(graph)
    assert circle is None, "import circle: " + " -> ".join(circle or [])
