"""The package's layers (docs/architecture.md): its imports run one way, with no cycle, function-local imports
included; the list of learners reads without torch; nothing below the CLI imports the fair fight."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import sb3_pwcq

PACKAGE = Path(sb3_pwcq.__file__).parent


def imported_modules(tree: ast.Module, name: str, is_package: bool) -> set[str]:
    """The ``sb3_pwcq`` modules a module's source imports anywhere (in functions too), but under
    ``if TYPE_CHECKING:``; ``from sb3_pwcq import x`` counts as ``sb3_pwcq.x`` where ``x`` is a module."""
    skipped = {
        id(inner)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for statement in node.body
        for inner in ast.walk(statement)
    }
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package
                parts = name.split(".")[: len(name.split(".")) - node.level + is_package]
                base = ".".join([*parts, *([base] if base else [])])
            found.add(base)
            found |= {f"{base}.{alias.name}" for alias in node.names}
    return {module for module in found if module.split(".")[0] == "sb3_pwcq"}


def face_homes(face: Path) -> dict[str, str]:
    """``sb3_pwcq.Name`` → the module the package's face imports ``Name`` from on first use (its ``_HOMES``)."""
    table = next(
        node.value
        for node in ast.walk(ast.parse(face.read_text()))
        if isinstance(node, ast.Assign) and ast.unparse(node.targets[0]) == "_HOMES"
    )
    pairs = zip(table.keys, table.values, strict=True)
    return {f"sb3_pwcq.{ast.literal_eval(k)}": ast.literal_eval(v) for k, v in pairs}


def import_graph(package: Path) -> dict[str, set[str]]:
    """Module → the package's modules it imports; ``from sb3_pwcq import PWCQLB`` imports the module the face
    names for it (the face itself, ``sb3_pwcq/__init__.py``, imports nothing of the package at its top)."""
    paths = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(package.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        paths[name] = path
    homes = face_homes(package / "__init__.py")
    graph = {}
    for name, path in paths.items():
        if name != "sb3_pwcq":
            found = imported_modules(ast.parse(path.read_text()), name, path.name == "__init__.py")
            graph[name] = {homes.get(m, m) for m in found} & set(paths) - {name, "sb3_pwcq"}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (its modules in order, the first again at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        path.append(module)
        for target in sorted(graph.get(module, ())):
            if state.get(target) == 1:
                return [*path[path.index(target) :], target]
            if target not in state and (cycle := visit(target)):
                return cycle
        path.pop()
        state[module] = 2
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module)):
            return cycle
    return None


def test_the_package_has_no_import_cycle() -> None:
    assert find_cycle(import_graph(PACKAGE)) is None


def test_a_function_local_import_that_closes_a_cycle_is_found(tmp_path: Path) -> None:
    copy = tmp_path / "sb3_pwcq"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    learners = copy / "learners.py"
    # the list is imported by the CLI; a helper of the list that reaches back up closes a loop
    planted = "\n\ndef planted():\n    from sb3_pwcq.cli import main\n\n    return main\n"
    learners.write_text(learners.read_text() + planted)
    cycle = find_cycle(import_graph(copy))
    assert cycle is not None and "sb3_pwcq.learners" in cycle and "sb3_pwcq.cli" in cycle
    learners.write_text(learners.read_text().replace("from sb3_pwcq.cli import main", "import json as main"))
    assert find_cycle(import_graph(copy)) is None


def test_an_import_of_a_public_name_is_an_edge_to_its_module(tmp_path: Path) -> None:
    copy = tmp_path / "sb3_pwcq"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert "sb3_pwcq.algorithms" not in import_graph(copy)["sb3_pwcq.stats"]
    stats = copy / "stats.py"
    stats.write_text(stats.read_text() + "\n\ndef planted():\n    from sb3_pwcq import PWCQLB\n\n    return PWCQLB\n")
    assert "sb3_pwcq.algorithms" in import_graph(copy)["sb3_pwcq.stats"]


def test_a_type_checking_import_is_no_edge() -> None:
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from sb3_pwcq.cli import main\n")
    assert imported_modules(tree, "sb3_pwcq.learners", False) == set()


def test_nothing_below_the_cli_imports_the_fair_fight() -> None:
    graph = import_graph(PACKAGE)
    importers = {module for module, targets in graph.items() if "sb3_pwcq.fair_fight" in targets}
    assert importers <= {"sb3_pwcq.cli"}
    below = {"sb3_pwcq.experiment", "sb3_pwcq.builder", "sb3_pwcq.checkpoints", "sb3_pwcq.learners"}
    assert not any(graph[module] & {"sb3_pwcq.fair_fight", "sb3_pwcq.reproduce", "sb3_pwcq.cli"} for module in below)


def test_the_list_names_twelve_learners_and_reads_without_torch() -> None:
    code = (
        "import sys\nfrom sb3_pwcq.learners import LEARNERS, TABULAR, DEEP\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules, sorted(sys.modules)\n"
        "print(len(LEARNERS), len(TABULAR), len(DEEP))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.split() == ["12", "5", "7"], done.stderr[-2000:]


def test_every_learner_s_class_is_where_the_list_says() -> None:
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_pwcq.learners import LEARNERS

    for name, learner in LEARNERS.items():
        cls = learner.algorithm_class()
        assert issubclass(cls, BaseAlgorithm), name
        assert learner.tabular == (learner.space is None), name  # a tabular space is the env's preset's
