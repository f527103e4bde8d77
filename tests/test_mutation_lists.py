"""The lists of benchmarks/test_strength/mutation.py cannot rot silently: each named bug still applies to the sources
as they are, each equivalent mutant names a function that exists, and the score table counts what it should."""

from __future__ import annotations

import ast
import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mutation_script():
    spec = importlib.util.spec_from_file_location(
        "_mutation_script", ROOT / "benchmarks" / "test_strength" / "mutation.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


mutation = _mutation_script()


@pytest.mark.parametrize("bug", mutation.NAMED, ids=[bug["name"] for bug in mutation.NAMED])
def test_each_named_bug_applies_once_and_leaves_valid_python(bug: dict[str, str]) -> None:
    text = (ROOT / bug["file"]).read_text(encoding="utf-8")
    planted = mutation.plant(text, bug["original"], bug["planted"], bug["name"])  # raises unless found exactly once
    assert planted != text
    ast.parse(planted)
    assert bug["models"]


def test_names_are_unique_and_each_equivalent_mutant_has_a_reason_and_an_existing_function() -> None:
    names = [bug["name"] for bug in mutation.NAMED]
    assert len(names) == len(set(names))
    for entry in mutation.EQUIVALENT:
        module, _, function = entry["function"].rpartition(".")
        path = ROOT / (module.replace("sb3_pwcq_envs", "envs/sb3_pwcq_envs", 1).replace(".", "/") + ".py")
        name = function.removeprefix("x_").split("ǁ")[-1]  # mutmut's x_f (a function) or xǁClassǁmethod
        assert f"def {name}(" in path.read_text(encoding="utf-8"), entry
        assert entry["planted"] and len(entry["reason"]) > 20, entry


def test_plant_refuses_a_text_that_is_not_there_exactly_once() -> None:
    with pytest.raises(ValueError, match="occurs 2 times"):
        mutation.plant("a = 1\na = 1\n", "a = 1", "a = 2", "twice")


def test_score_table_leaves_equivalent_mutants_out_of_the_score(tmp_path: Path) -> None:
    data = dict(
        tool="mutmut 3", rev="abc", seed=0, sample=3, population=9, rules_mutants=1, wall_seconds=60.0,
        mutants={"m.x_f__mutmut_1": "killed", "m.x_f__mutmut_2": "timeout", "m.x_f__mutmut_3": "survived",
                 "m.x_f__mutmut_4": "survived"},
        details={"m.x_f__mutmut_3": {"original": "a", "planted": "b", "equivalent": "why"},
                 "m.x_f__mutmut_4": {"original": "a", "planted": "c", "equivalent": ""}},
        named=[dict(name="bug", models="a bug", status="killed", killed_by="tests/t.py::test", seconds=1.0)],
    )  # fmt: skip
    (tmp_path / "mutation.json").write_text(json.dumps(data))
    table = mutation.score_table(tmp_path)
    assert "| 4 | 1 | 1 | 1 | 1 | 2 / 3 = 66.7 % |" in table
    assert "| `bug` | a bug | killed by `tests/t.py::test` |" in table
