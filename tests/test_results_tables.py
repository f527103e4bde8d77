"""The docs' result tables are the ones their committed data give, the pages include them rather than carry
their own, and the README stays a front page whose links resolve."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from rliable import metrics

from sb3_pwcq import stats

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(ROOT / "benchmarks"))
import tables  # noqa: E402  (benchmarks/tables.py: a script, not a package module)

TABLE_ROW = re.compile(r"^\s*\|.*\|\s*$")
INCLUDE = re.compile(r"```\{include\}\s+(\S+)|\.\. include:: (\S+)")


@pytest.fixture(autouse=True)
def algorithms_left_as_found():
    """Rendering imports the benchmark scripts; ``learning_variants.py`` registers its variants in
    :data:`sb3_pwcq.learners.LEARNERS` (its workers need them), which no other test may see."""
    from sb3_pwcq.learners import LEARNERS

    before = dict(LEARNERS)
    yield
    LEARNERS.clear()
    LEARNERS.update(before)


@pytest.mark.slow  # renders every results table from its data, intervals included
def test_every_table_is_what_its_data_give() -> None:
    assert tables.tables(), "no generated table in docs/results/"
    assert tables.stale() == [], "python benchmarks/tables.py rewrites them from their data"


def test_a_stale_table_and_a_stale_readme_block_are_named(tmp_path: Path) -> None:
    results = tmp_path / "results"
    (results / "data").mkdir(parents=True)
    (results / "data" / "main-job").mkdir()
    for name in ("exploit.csv", "references.json"):
        (results / "data" / "main-job" / name).write_bytes((tables.DATA / "main-job" / name).read_bytes())
    tables.write_table("main-job.md", "sb3_pwcq.cli:main_job_table", results)
    readme = tmp_path / "README.md"
    readme.write_text("front\n<!-- table: main-job.md -->\nold numbers\n<!-- end table -->\n")
    assert tables.stale(results, readme) == ["README.md"]
    readme.write_text(tables.with_readme_blocks(readme.read_text(), results))
    assert tables.stale(results, readme) == []
    table = results / "main-job.md"
    table.write_text(table.read_text().replace("86.0", "68.0"))  # a number typed over
    assert tables.stale(results, readme) == ["main-job.md", "README.md"]


@pytest.mark.slow  # rliable's bootstrap intervals computed afresh
def test_the_remembered_intervals_are_rliables() -> None:
    """The memo the tables read holds what rliable computes from the same inputs: one setting of a committed
    sweep, its summary and a probability of improvement, computed afresh (no memo) and looked up."""
    saved = json.loads((tables.DATA / "learning-level.json").read_text())
    first, second = list(saved["curves"])[:2]
    by_seed = {name: {int(seed): curve for seed, curve in saved["curves"][name].items()} for name in (first, second)}
    scores = {
        name: stats.RunScores.from_curves([c for _, c in sorted(curves.items())]) for name, curves in by_seed.items()
    }
    memo = json.loads((tables.DATA / tables.INTERVALS).read_text())
    fresh = stats.summarize(scores[first], saved["references"])
    for interval, values, aggregate in (
        (fresh.iqm, scores[first].last_steps, metrics.aggregate_iqm),
        (fresh.mean, scores[first].last_steps, metrics.aggregate_mean),
        (fresh.timeout_rate, scores[first].timeout_rates, metrics.aggregate_mean),
    ):
        key = stats.IntervalMemo.key(f"interval:{aggregate.__module__}.{aggregate.__qualname__}", stats.REPS, values)
        assert memo[key] == [interval.value, interval.low, interval.high]
    p = stats.improvement(scores[second], scores[first]).timeouts
    key = stats.IntervalMemo.key(
        "probability_of_improvement", stats.REPS, -scores[second].timeout_rates, -scores[first].timeout_rates
    )
    assert memo[key] == [p.value, p.low, p.high]


def test_the_memo_answers_only_for_the_same_inputs(tmp_path: Path) -> None:
    path = tmp_path / "intervals.json"
    values = np.array([3.0, 1.0, 2.0, 5.0])
    with stats.remembered_intervals(path, save="add"):
        first = stats.interval(values, metrics.aggregate_mean, reps=50)
    assert len(json.loads(path.read_text())) == 1
    path.write_text(json.dumps({key: [9.0, 8.0, 10.0] for key in json.loads(path.read_text())}))
    with stats.remembered_intervals(path, save="exactly") as memo:
        assert stats.interval(values, metrics.aggregate_mean, reps=50) == stats.Interval(9.0, 8.0, 10.0)  # looked up
        other = stats.interval(values + 1, metrics.aggregate_mean, reps=50)  # new inputs: computed
        assert len(memo.used) == 2
    assert other.value == pytest.approx(first.value + 1)
    assert stats.interval(values, metrics.aggregate_mean, reps=50) == first  # outside the block: no memo
    with stats.remembered_intervals(path, save="exactly") as memo:
        stats.interval(values, lambda scores: float(np.mean(scores)), reps=50)
        assert memo.used == {}  # a lambda says nothing of what it computes: never remembered


def pages() -> list[Path]:
    """The docs' own Markdown: every page but the one that includes the README, and the included page parts."""
    return [p for p in [*DOCS.glob("*.md"), *DOCS.glob("_include/*.md")] if p.name != "readme.md"]


@pytest.mark.parametrize("page", pages(), ids=lambda p: p.name)
def test_a_page_includes_its_tables(page: Path) -> None:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # code blocks may show anything
    assert not [line for line in text.splitlines() if TABLE_ROW.match(line)], f"{page.name} carries its own table"
    for match in INCLUDE.finditer(page.read_text()):
        target = match.group(1) or match.group(2)
        assert (page.parent / target).is_file() or (DOCS / target).is_file(), f"{page.name}: {target} is missing"


def test_the_readme_is_a_front_page() -> None:
    readme = tables.README.read_text()
    assert len(readme.encode()) <= 16_000
    assert tables.readme_blocks(readme), "the headline table"
    for command in (".venv/bin/sb3-pwcq train --algo pwcqlb", ".venv/bin/python -m pytest"):
        assert command in readme
    links = re.findall(r"\]\((docs/[^)#]+)", readme)
    assert links and all((ROOT / link).is_file() for link in links), links
