"""Mutation testing of the core modules with mutmut, and the named plausible bugs, on a copy of a commit.

mutmut (``[tool.mutmut]`` in ``pyproject.toml``: the modules, the fast tests, the timeout) mutates a copy (``git
archive``, ``envs/sb3_pwcq_envs/`` moved to the top as mutmut needs): every mutant of ``rules.py`` (that run also
maps the tests to the functions they reach), then a seeded sample of the other modules' and of ``ENV_FUNCTIONS``';
each runs the fast tests that reach its function. The named bugs of ``mutation.toml`` are planted by hand in a
second copy, beside it, each against the same tests. Survivors in its ``EQUIVALENT`` are left out of the score.
Usage (not in CI: about an hour on the shared 2-core machine)::

    python benchmarks/test_strength/mutation.py               # rules.py + a sample of 120 (--seed 0), the named bugs
    python benchmarks/test_strength/mutation.py --sample 0    # every mutant (hours)
    python benchmarks/test_strength/mutation.py --rejudge     # match the recorded survivors to an edited EQUIVALENT
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from sb3_pwcq.extras import require_extra

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))  # tables.py: the docs' tables, imported where used
DATA = ROOT / "docs" / "results" / "data"
COPIED = ["sb3_pwcq", "envs/sb3_pwcq_envs", "tests", "pyproject.toml", "README.md"]
#: the env's functions kept: its reward, its success test, the sensor's noise (task.py), the wheels' (robot.py)
ENV_FUNCTIONS = ("sb3_pwcq_envs.task.xǁGoToBallTaskǁperceive__", "sb3_pwcq_envs.task.xǁGoToBallTaskǁis_success__",
                 "sb3_pwcq_envs.task.xǁGoToBallTaskǁreward__", "sb3_pwcq_envs.robot.xǁOmniRobotǁcommand__")
#: ``[[named]]``: file, original text (found exactly once), planted text, the bug it models; ``[[equivalent]]``:
#: a mutant's function, the line mutmut planted, why it changes nothing observable
LISTS = tomllib.loads(Path(__file__).with_name("mutation.toml").read_text(encoding="utf-8"))
NAMED: list[dict[str, str]] = LISTS["named"]
EQUIVALENT: list[dict[str, str]] = LISTS["equivalent"]


def make_copy(rev: str) -> Path:
    """``git archive rev`` of ``COPIED`` in a new folder, ``envs/sb3_pwcq_envs/`` moved to its top."""
    copy = Path(tempfile.mkdtemp(prefix="sb3-pwcq-mutmut-"))
    tar = subprocess.run(["git", "archive", rev, "--", *COPIED], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(copy)], input=tar, check=True)
    (copy / "envs" / "sb3_pwcq_envs").rename(copy / "sb3_pwcq_envs")
    return copy


def plant(text: str, original: str, planted: str, name: str = "") -> str:
    """``text`` with its one ``original`` replaced by ``planted``."""
    if text.count(original) != 1:
        raise ValueError(f"named bug {name}: {original!r} occurs {text.count(original)} times, not once")
    return text.replace(original, planted)


def environment(copy: Path | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTEST_ADDOPTS")}
    env.update(PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg", OMP_NUM_THREADS="1")
    return env | ({"PYTHONPATH": str(copy)} if copy else {})  # the copy wins over the venv's editable install


def run_named(copy: Path, tests: list[str], timeout: float) -> list[dict]:
    """Each named bug planted in ``copy`` in turn, and ``pytest -x`` on ``tests``."""
    check = "import sb3_pwcq, sb3_pwcq_envs; print(sb3_pwcq.__file__, sb3_pwcq_envs.__file__)"
    run = subprocess.run([sys.executable, "-c", check], cwd=copy, env=environment(copy), capture_output=True, text=True)
    assert all(Path(p).is_relative_to(copy) for p in run.stdout.split()), f"imports resolve to {run.stdout}"
    results = []
    for bug in NAMED:
        name, target = bug["name"], copy / bug["file"].removeprefix("envs/")
        text = target.read_text()
        target.write_text(plant(text, bug["original"], bug["planted"], name))
        start, killed_by = time.perf_counter(), ""
        try:
            run = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "--tb=no", "-rfE", *tests], cwd=copy,
                                 env=environment(copy), capture_output=True, text=True, timeout=timeout)
            status = "survived" if run.returncode == 0 else "killed"
            failed = (line.split()[1] for line in run.stdout.splitlines() if line.startswith(("FAILED", "ERROR")))
            killed_by = next(failed, "")
        except subprocess.TimeoutExpired:
            status = "timeout"
        finally:
            target.write_text(text)
        print(f"named {name}: {status} {killed_by} ({(seconds := time.perf_counter() - start):.0f} s)", flush=True)
        results.append(dict(name=name, models=bug["models"], status=status, killed_by=killed_by, seconds=seconds))
    return results


def mutmut(copy: Path, *args: str) -> str:
    """One mutmut command in ``copy``; its output (a run's progress goes to ``copy/mutmut.log``)."""
    command = [str(Path(sys.executable).with_name("mutmut")), *args]  # the venv's (not python -m: mutmut says)
    with open(copy / "mutmut.log", "a") as log:
        out = subprocess.run(command, cwd=copy, env=environment(), check=True, text=True,
                             stdout=log if args[0] == "run" else subprocess.PIPE, stderr=subprocess.STDOUT)
    return out.stdout or ""


def statuses(copy: Path) -> dict[str, str]:
    lines = mutmut(copy, "results", "--all", "true").splitlines()
    return dict(line.strip().rsplit(": ", 1) for line in lines if line.startswith("    "))


def details(copy: Path, name: str) -> dict[str, str]:
    """The mutated line: ``-`` the original, ``+`` what mutmut planted."""
    diff = mutmut(copy, "show", name).splitlines()
    original = " / ".join(d[1:].strip() for d in diff if d.startswith("-") and not d.startswith("---"))
    planted = " / ".join(d[1:].strip() for d in diff if d.startswith("+") and not d.startswith("+++"))
    return dict(original=original, planted=planted)


def judge(data: dict) -> dict:
    """Each survivor's reason from ``EQUIVALENT``, "" if it has none."""
    for name, x in data["details"].items():
        key = (name.partition("__mutmut_")[0], x["planted"])
        x["equivalent"] = next((e["reason"] for e in EQUIVALENT if (e["function"], e["planted"]) == key), "")
    return data


def write(data: dict) -> None:
    """The data file and its table (which lists the survivors to judge)."""
    (DATA / "mutation.json").write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    from tables import write_table  # benchmarks/tables.py
    print(write_table("mutation.md", "benchmarks/test_strength/mutation.py:score_table").read_text())


def score_table(data: Path) -> str:
    """The score, the named bugs' outcome and the mutants no test caught, from ``data / "mutation.json"``."""
    d = json.loads((data / "mutation.json").read_text(encoding="utf-8"))
    status, bar = list(d["mutants"].values()), "\\|"  # bar: a "|" inside a table cell
    caught = status.count("killed") + status.count("timeout")
    scored = len(status) - sum(bool(x["equivalent"]) for x in d["details"].values())
    rows = [
        f"{d['tool']} on {d['rev']}: the {d['rules_mutants']} mutants of `rules.py` and a sample of {d['sample']} "
        f"(`--seed {d['seed']}`) of the {d['population']} others; {d['wall_seconds'] / 60:.1f} min\n",
        "| mutants | killed | timeouts | equivalent | surviving | score (caught / non-equivalent) |",
        "|---:|---:|---:|---:|---:|---:|",
        f"| {len(status)} | {status.count('killed')} | {status.count('timeout')} | {len(status) - scored} "
        f"| {scored - caught} | {caught} / {scored} = {100 * caught / max(1, scored):.1f} % |",
        "\n| named bug | what it models | outcome |",
        "|---|---|---|",
        *(f"| `{n['name']}` | {n['models'].replace('|', bar)} | {n['status']} by `{n['killed_by'] or '?'}` |"
          for n in d["named"]),
        "\n| mutant no test caught | mutmut planted | equivalent because |",
        "|---|---|---|",
        *(f"| `{m}` | `{x['planted'].replace('|', bar)}` | {x['equivalent'].replace('|', bar) or '(not equivalent)'} |"
          for m, x in d["details"].items()),
    ]
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sample", type=int, default=120, help="mutants sampled besides rules.py's (0: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample")
    parser.add_argument("--rev", default="HEAD", help="the commit mutated")
    parser.add_argument("--max-children", default="1", help="mutmut's parallel workers (the machine is shared)")
    parser.add_argument("--named-timeout", type=float, default=900.0, help="seconds per named bug's test run")
    parser.add_argument("--keep", action="store_true", help="keep the copies (then mutmut show, browse in them)")
    parser.add_argument("--rejudge", action="store_true", help="only match the recorded survivors to EQUIVALENT")
    args = parser.parse_args(argv)
    if args.rejudge:
        write(judge(json.loads((DATA / "mutation.json").read_text(encoding="utf-8"))))
        return 0
    require_extra("mutation", "benchmarks/test_strength/mutation.py", command=True)
    rev = subprocess.check_output(["git", "rev-parse", "--short", args.rev], cwd=ROOT, text=True).strip()
    copy, named_copy = make_copy(rev), make_copy(rev)
    config = tomllib.loads((copy / "pyproject.toml").read_text())["tool"]["mutmut"]
    tests = [*config["pytest_add_cli_args_test_selection"], *config["pytest_add_cli_args"]]
    print(f"mutating {rev} in {copy} (log: mutmut.log); named bugs in {named_copy}", flush=True)
    start = time.perf_counter()
    try:
        with ThreadPoolExecutor(1) as pool:  # the named bugs beside mutmut: one more process on the machine
            named = pool.submit(run_named, named_copy, tests, args.named_timeout)
            mutmut(copy, "run", "--max-children", args.max_children, "sb3_pwcq.rules.*")  # makes every mutant
            everything = statuses(copy)
            rules = [m for m in everything if m.startswith("sb3_pwcq.rules.")]
            others = sorted(m for m in everything if m not in rules and m.startswith(("sb3_pwcq.", *ENV_FUNCTIONS)))
            sample = others if args.sample == 0 else random.Random(args.seed).sample(others, args.sample)
            mutmut(copy, "run", "--max-children", args.max_children, *sample)
            status = {m: s for m, s in statuses(copy).items() if m in rules or m in sample}
            data = dict(tool=f"mutmut {version('mutmut')}", rev=rev, seed=args.seed,
                        sample=len(sample), population=len(others), rules_mutants=len(rules), mutants=status,
                        details={m: details(copy, m) for m, s in status.items() if s not in ("killed", "timeout")},
                        named=named.result(), wall_seconds=time.perf_counter() - start)
        write(judge(data))
    finally:
        for folder in [] if args.keep else [copy, named_copy]:
            shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
