"""Mutation testing of the core modules: plant one bug at a time in a copy of the package, run the fast tests
against it, and report the mutants that no test kills.

A *mutant* is one small edit of the source: the hand-written ones below (``NAMED``, each a plausible bug, the
five the test review found first), then simple automatic operators over the core modules (``CORE``): a
comparison flipped (``<`` ↔ ``<=``, ``==`` ↔ ``!=``, ...), an arithmetic operator swapped (``+`` ↔ ``-``,
``*`` ↔ ``/``), ``and`` ↔ ``or``, a ``not`` dropped, ``min`` ↔ ``max``, a number changed (0 → 1, 1 → 0, n → n + 1,
x → 2x), ``True`` ↔ ``False``, or a one-line statement replaced by ``pass``. Strings, docstrings, annotations and
the messages of ``raise``/``warnings.warn`` are never mutated.

The package is never touched: ``sb3_pwcq/``, ``envs/sb3_pwcq_envs/``, ``tests/``, ``pyproject.toml`` and
``README.md`` are copied to a temporary folder, each mutant is written into the copy, ``pytest -x`` runs the
chosen tests from inside it with ``PYTHONPATH=<copy>:<copy>/envs`` (which wins over the venv's editable install;
the script checks that ``import sb3_pwcq`` resolves into the copy, and that the unmutated copy passes), and the
file is restored. A mutant is *killed* when a test fails (or the run exceeds its timeout), *survives* otherwise.
Bytecode is never written (``PYTHONDONTWRITEBYTECODE``), so a same-size edit within the same second cannot
reuse a stale ``.pyc``.

Usage (one worker by default; the machine is shared)::

    python benchmarks/mutation.py --list                     # the mutants, nothing run
    python benchmarks/mutation.py --limit 100                # the named ones + a seeded sample of 100 automatic
    python benchmarks/mutation.py --only 'named:*'           # the named ones only
    python benchmarks/mutation.py --only 'rules.py:*'        # fnmatch patterns on the mutant names
    python benchmarks/mutation.py --limit 0 --json out.json  # every mutant, results as JSON
    python benchmarks/mutation.py --confirm                  # survivors re-run against the whole tests/ folder

Cost, measured on the shared 2-core machine (1 worker): the unmutated fast test set takes ~50 s; a killed
mutant costs 4-15 s (pytest stops at the first failure: most die in the first test files), a survivor the whole
set (~50 s). The named mutants plus ``--limit 120`` took 27.6 min (the README's run); every mutant
(``--limit 0``) takes ~1.5-2 h.
Not in CI for that reason. ``EQUIVALENT`` lists the surviving mutants judged not to change behaviour, each with
its reason; they are reported apart and left out of the score.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tokenize
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPIED = ["sb3_pwcq", "envs/sb3_pwcq_envs", "tests", "pyproject.toml", "README.md"]

#: the modules the automatic operators mutate; a set restricts a module to those functions (by name)
CORE: dict[str, set[str] | None] = {
    "sb3_pwcq/rules.py": None,
    "sb3_pwcq/collectors.py": None,
    "sb3_pwcq/exploration.py": None,
    "sb3_pwcq/grid.py": None,
    "sb3_pwcq/tabular.py": None,
    "envs/sb3_pwcq_envs/task.py": {"perceive", "is_success", "reward"},  # the env's noise, success and reward
    "envs/sb3_pwcq_envs/robot.py": {"command"},  # the wheels' noise
}

#: the fast tests that exercise the core modules, most discriminating first (pytest -x stops at the first failure)
FAST_TESTS = [
    "tests/test_rules.py",
    "tests/test_collectors.py",
    "tests/test_promises.py",
    "tests/test_exploration.py",
    "tests/test_grid.py",
    "tests/test_validation.py",
    "tests/test_sb3_citizenship.py",
    "tests/test_convergence.py",
    "tests/test_two_phase.py",
    "tests/envs/test_robot_env.py",
    "tests/envs/test_robot_actions.py",
]
#: slow tests of the fast files that check something no core mutant can change (subprocess imports, memory,
#: SubprocVecEnv) or repeat a faster test end to end
DESELECTED = [
    "tests/test_two_phase.py::test_import_does_not_load_pybullet",
    "tests/test_two_phase.py::test_module_entry_point",
    "tests/envs/test_robot_env.py::test_thousand_resets_without_memory_growth",
    "tests/envs/test_robot_env.py::test_subproc_vec_env",
    "tests/envs/test_robot_env.py::test_import_does_not_import_pybullet",
]


@dataclass(frozen=True)
class Mutant:
    """One edit: ``old`` (found exactly once, or at ``line``/``col`` for an automatic one) becomes ``new``."""

    name: str
    path: str  #: relative to the repository root
    old: str
    new: str
    description: str
    line: int = 0  #: 1-based; 0: ``old`` is a snippet that occurs exactly once in the file
    col: int = 0  #: 0-based column of ``old`` on ``line``
    end_line: int = 0
    end_col: int = 0
    source_line: str = ""  #: the mutated line as it reads unmutated (for the report and ``EQUIVALENT``)

    def apply(self, text: str) -> str:
        if not self.line:
            if text.count(self.old) != 1:
                raise ValueError(f"{self.name}: {self.old!r} occurs {text.count(self.old)} times in {self.path}")
            return text.replace(self.old, self.new)
        lines = text.splitlines(keepends=True)
        start = sum(len(lines[i]) for i in range(self.line - 1)) + _byte_to_char(lines[self.line - 1], self.col)
        end = sum(len(lines[i]) for i in range(self.end_line - 1)) + _byte_to_char(
            lines[self.end_line - 1], self.end_col
        )
        if text[start:end] != self.old:
            raise ValueError(f"{self.name}: expected {self.old!r} at {self.line}:{self.col}, found {text[start:end]!r}")
        return text[:start] + self.new + text[end:]

    @property
    def key(self) -> str:
        """A name that survives edits elsewhere in the file: the file, the unmutated line, the edit."""
        return (
            f"{self.path} | {self.source_line.strip()} | col {self.col} | {self.description}"
            if self.line
            else self.name
        )


def _byte_to_char(line: str, col: int) -> int:
    """ast columns are UTF-8 byte offsets; the sources hold α, γ, ... in comments on the same lines."""
    return len(line.encode("utf-8")[:col].decode("utf-8"))


# ------------------------------------------------------------------------------------------------ named mutants
NAMED = [
    # the five the test review found (caught by no test, or by one test through a side effect only)
    Mutant(
        "named:epsilon-never-decays",
        "sb3_pwcq/tabular.py",
        "self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)",
        "self.exploration_rate = self.exploration_rate",
        "the exploration schedule is not applied: ε stays at exploration_initial_eps",
    ),
    Mutant(
        "named:truncation-as-termination",
        "sb3_pwcq/tabular.py",
        'terminated = done and not info.get("TimeLimit.truncated", False)',
        "terminated = done",
        "a time-limit truncation is treated as a termination (no bootstrap)",
    ),
    Mutant(
        "named:switch-bootstraps-from-own-action",
        "sb3_pwcq/tabular.py",
        "else table.item(cell, next_action)",
        "else table.item(cell, action)",
        "pretraining: a switch inside a cell bootstraps from Q(s, a) instead of Q(s, a_next)",
    ),
    Mutant(
        "named:success-reward-plus-one",
        "envs/sb3_pwcq_envs/constants.py",
        "SUCCESS_REWARD = 10.0",
        "SUCCESS_REWARD = 1.0",
        "the success reward is +1 instead of +10",
    ),
    Mutant(
        "named:noise-not-growing-with-distance",
        "envs/sb3_pwcq_envs/task.py",
        "sigma = self.distance_noise_floor_cm + self.distance_noise_fraction * distance_cm",
        "sigma = self.distance_noise_floor_cm + self.distance_noise_fraction * C.START_BALL_DISTANCE_CM",
        "the distance noise has the scale of the start distance (250 cm) wherever the ball is",
    ),
    # the README's other promises
    Mutant(
        "named:learning-rate-schedule-ignored",
        "sb3_pwcq/tabular.py",
        "self._lr_varies = callable(self.learning_rate)",
        "self._lr_varies = False",
        "a learning-rate schedule is read once, at progress 1, and never again",
    ),
    Mutant(
        "named:preset-not-applied",
        "sb3_pwcq/tabular.py",
        "elif key not in self._explicit_arguments:",
        "elif False:",
        "the env's preset fills nothing (but its policy_kwargs)",
    ),
    Mutant(
        "named:preset-beats-explicit-arguments",
        "sb3_pwcq/tabular.py",
        "elif key not in self._explicit_arguments:",
        "elif True:",
        "the preset overrides arguments the caller gave",
    ),
    Mutant(
        "named:preset-policy-kwargs-win",
        "sb3_pwcq/tabular.py",
        "self.policy_kwargs = {**value, **self.policy_kwargs}",
        "self.policy_kwargs = {**self.policy_kwargs, **value}",
        "the preset's policy_kwargs override the caller's",
    ),
    Mutant(
        "named:numpy-view-is-a-copy",
        "sb3_pwcq/policies.py",
        "self.q_values: np.ndarray = self.q_table.numpy()",
        "self.q_values: np.ndarray = self.q_table.numpy().copy()",
        "the learner's numpy table is a copy of the torch buffer, not a view of it",
    ),
    Mutant(
        "named:pretrain-ignores-n-epochs",
        "sb3_pwcq/tabular.py",
        "n_epochs = self.demo_epochs if n_epochs is None else n_epochs",
        "n_epochs = self.demo_epochs",
        "pretrain(n_epochs=...) makes the model's demo_epochs passes whatever it is told",
    ),
    Mutant(
        "named:env-reset-keeps-segments",
        "sb3_pwcq/tabular.py",
        "        if env_is_reset:\n            self.collector.reset()\n",
        "",
        "learn() resets the env but keeps the held actions of the previous episode",
    ),
    Mutant(
        "named:default-epsilon-fraction",
        "sb3_pwcq/tabular.py",
        "exploration_fraction: float = 0.1,",
        "exploration_fraction: float = 0.5,",
        "the default ε decays over 50 % of training instead of 10 %",
    ),
    Mutant(
        "named:log-interval-default",
        "sb3_pwcq/tabular.py",
        "log_interval: int = 100,",
        "log_interval: int = 10,",
        "learn() dumps the logs every 10 episodes by default instead of 100",
    ),
    Mutant(
        "named:hold-steps-count-segments",
        "sb3_pwcq/tabular.py",
        "self._log_hold_steps += steps",
        "self._log_hold_steps += 1",
        "train/hold_steps_mean counts segments instead of their steps (always 1)",
    ),
    Mutant(
        "named:td-error-signed",
        "sb3_pwcq/tabular.py",
        "self._log_td_sum += abs(target - q)",
        "self._log_td_sum += target - q",
        "train/td_error is the mean signed error instead of |U − Q|",
    ),
    Mutant(
        "named:angle-noise-grows-with-distance",
        "envs/sb3_pwcq_envs/task.py",
        "a = (angle_deg + self.angle_noise_deg * n_angle + 180.0) % 360.0 - 180.0",
        "a = (angle_deg + self.angle_noise_deg * distance_cm / 100.0 * n_angle + 180.0) % 360.0 - 180.0",
        "the angle noise grows with distance (the README's growth is the distance's only)",
    ),
]

#: surviving automatic mutants judged equivalent (no observable behaviour changes), keyed by ``Mutant.key``
EQUIVALENT: dict[str, str] = {
    "envs/sb3_pwcq_envs/robot.py | f[2][0] * w0 + f[2][1] * w1 + f[2][2] * w2, | col 17 | 0 -> 1": (
        "the forward kinematics' rotation row is 1/(3L) for each wheel (the wheels sit 120 deg apart): f[2][0] and "
        "f[2][1] differ in the last bit only"
    ),
    "envs/sb3_pwcq_envs/task.py | a = (angle_deg + self.angle_noise_deg * n_angle + 180.0) % 360.0 - 180.0 | col 56"
    " | + -> -": "(x + 180) mod 360 = (x - 180) mod 360: the same wrap to [-180, 180), up to rounding",
    "sb3_pwcq/exploration.py | return (center + int(rng.integers(-delta, delta + 1))) % n | col 27 | + -> -": (
        "center - U and center + U have the same law for U uniform on the symmetric window [-δ, δ] (only which seeded "
        "draw gives which index changes, and nothing promises that)"
    ),
    "sb3_pwcq/tabular.py | self._n_updates = 0 | col 8 | statement -> pass": (
        "SB3's BaseAlgorithm.__init__ already sets _n_updates = 0"
    ),
    "sb3_pwcq/tabular.py | def _close_segment(self, next_cell: int, terminated: bool, env_index: int = 0) -> None: |"
    " col 80 | 0 -> 1": "the default is never used: the one caller (_observe) passes env_index",
    # found by the second sample (--seed 1)
    "envs/sb3_pwcq_envs/robot.py | f[2][0] * w0 + f[2][1] * w1 + f[2][2] * w2, | col 32 | 1 -> 0": (
        "f[2][1] -> f[2][0]: the rotation row's entries are all 1/(3L), these two differing in the last bit only"
    ),
    "sb3_pwcq/exploration.py | if epsilon > 0.0 and rng.random() < epsilon: | col 19 | > -> >=": (
        "at ε = 0 the draw rng.random() < 0 is never true: the action is the same, only one more number is taken "
        "from the seeded stream (which later draw meets which tie changes, not its law; nothing promises it)"
    ),
    "sb3_pwcq/rules.py | return target if target < q else q + alpha * (target - q) | col 32 | < -> <=": (
        "at U = Q both branches give Q (U itself, or Q + α·0); the logged lower-bound share is counted apart"
    ),
    'sb3_pwcq/tabular.py | terminated = done and not info.get("TimeLimit.truncated", False) | col 66 | False -> True': (
        "the default is never read: every SB3 VecEnv (DummyVecEnv, SubprocVecEnv, ours) sets TimeLimit.truncated "
        "in each step's info"
    ),
}


# ------------------------------------------------------------------------------------------------ automatic mutants
COMPARE_SWAPS = {
    ast.Lt: ("<", "<="),
    ast.LtE: ("<=", "<"),
    ast.Gt: (">", ">="),
    ast.GtE: (">=", ">"),
    ast.Eq: ("==", "!="),
    ast.NotEq: ("!=", "=="),
}
BINOP_SWAPS = {
    ast.Add: ("+", "-"),
    ast.Sub: ("-", "+"),
    ast.Mult: ("*", "/"),
    ast.Div: ("/", "*"),
    ast.Pow: ("**", "*"),
}
AUGOP_SWAPS = {ast.Add: ("+=", "-="), ast.Sub: ("-=", "+="), ast.Mult: ("*=", "/="), ast.Div: ("/=", "*=")}


def _changed_number(value: int | float) -> int | float:
    if isinstance(value, int):
        return {0: 1, 1: 0}.get(value, value + 1)
    return 1.0 if value == 0.0 else value * 2


class _Finder(ast.NodeVisitor):
    """Collects (line, col, end_line, end_col, old, new, operator) edits of one module."""

    def __init__(self, source: str, functions: set[str] | None) -> None:
        self.source, self.functions = source, functions
        self.lines = source.splitlines(keepends=True)
        self.tokens = [
            t for t in tokenize.generate_tokens(io.StringIO(source).readline) if t.type in (tokenize.OP, tokenize.NAME)
        ]
        self.edits: list[tuple[int, int, int, int, str, str, str]] = []
        self._in_function: list[str] = []
        self._skip = 0

    # --------------------------------------------------------------- where not to mutate
    def _active(self) -> bool:
        if self._skip:
            return False
        return self.functions is None or any(f in self.functions for f in self._in_function)

    def _skipped(self, node: ast.AST | None) -> None:
        if node is not None:
            self._skip += 1
            self.visit(node)
            self._skip -= 1

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self._in_function.append(node.name)
        for decorator in node.decorator_list:
            self._skipped(decorator)
        for arg in [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs, node.args.vararg, node.args.kwarg]:
            if arg is not None:
                self._skipped(arg.annotation)
        self._skipped(node.returns)
        for default in [*node.args.defaults, *node.args.kw_defaults]:
            if default is not None:
                self.visit(default)
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:]  # the docstring
        for statement in body:
            self.visit(statement)
        self._in_function.pop()

    visit_AsyncFunctionDef = visit_FunctionDef  # type: ignore[assignment]

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:]
        for statement in body:
            self.visit(statement)

    def visit_AnnAssign(self, node: ast.AnnAssign) -> None:
        self._skipped(node.annotation)
        if node.value is not None:
            self.visit(node.value)
        self._statement(node)

    def visit_Raise(self, node: ast.Raise) -> None:
        self._skipped(node.exc)  # the message; the raise itself may still be removed
        self._statement(node)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        if isinstance(func, ast.Attribute) and func.attr == "warn":  # warnings.warn(message, ...)
            self._skip += 1
            self.generic_visit(node)
            self._skip -= 1
            return
        if self._active() and isinstance(func, ast.Name) and func.id in ("min", "max"):
            other = "max" if func.id == "min" else "min"
            self._edit(func, func.id, other, f"{func.id} -> {other}")
        self.generic_visit(node)

    def visit_JoinedStr(self, node: ast.JoinedStr) -> None:
        return  # f-strings are messages

    def visit_Import(self, node: ast.Import) -> None:
        return

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        return

    # --------------------------------------------------------------- operators
    def _edit(self, node: ast.AST, old: str, new: str, operator: str) -> None:
        segment = ast.get_source_segment(self.source, node)
        if segment != old:
            return
        self.edits.append((node.lineno, node.col_offset, node.end_lineno, node.end_col_offset, old, new, operator))

    def _token_between(self, after: ast.AST, before: ast.AST, text: str) -> tokenize.TokenInfo | None:
        start, end = (after.end_lineno, after.end_col_offset), (before.lineno, before.col_offset)
        for token in self.tokens:
            position = (token.start[0], self._byte_col(token.start))
            if start <= position and (token.end[0], self._byte_col(token.end)) <= end and token.string == text:
                return token
        return None

    def _byte_col(self, position: tuple[int, int]) -> int:
        line, col = position
        return len(self.lines[line - 1][:col].encode("utf-8"))

    def _token_edit(self, token: tokenize.TokenInfo, new: str, operator: str) -> None:
        (line, col), (end_line, end_col) = token.start, token.end
        self.edits.append(
            (
                line,
                self._byte_col((line, col)),
                end_line,
                self._byte_col((end_line, end_col)),
                token.string,
                new,
                operator,
            )
        )

    def visit_Compare(self, node: ast.Compare) -> None:
        if self._active():
            previous = node.left
            for op, right in zip(node.ops, node.comparators, strict=True):
                if type(op) in COMPARE_SWAPS:
                    old, new = COMPARE_SWAPS[type(op)]
                    token = self._token_between(previous, right, old)
                    if token is not None:
                        self._token_edit(token, new, f"{old} -> {new}")
                previous = right
        self.generic_visit(node)

    def visit_BinOp(self, node: ast.BinOp) -> None:
        textual = any(
            isinstance(side, ast.JoinedStr) or (isinstance(side, ast.Constant) and isinstance(side.value, str))
            for side in (node.left, node.right)
        )
        if self._active() and type(node.op) in BINOP_SWAPS and not textual:
            old, new = BINOP_SWAPS[type(node.op)]
            token = self._token_between(node.left, node.right, old)
            if token is not None:
                self._token_edit(token, new, f"{old} -> {new}")
        self.generic_visit(node)

    def visit_AugAssign(self, node: ast.AugAssign) -> None:
        if self._active() and type(node.op) in AUGOP_SWAPS:
            old, new = AUGOP_SWAPS[type(node.op)]
            token = self._token_between(node.target, node.value, old)
            if token is not None:
                self._token_edit(token, new, f"{old} -> {new}")
        self.generic_visit(node)
        self._statement(node)

    def visit_BoolOp(self, node: ast.BoolOp) -> None:
        if self._active():
            old, new = ("and", "or") if isinstance(node.op, ast.And) else ("or", "and")
            for left, right in zip(node.values, node.values[1:], strict=False):
                token = self._token_between(left, right, old)
                if token is not None:
                    self._token_edit(token, new, f"{old} -> {new}")
        self.generic_visit(node)

    def visit_UnaryOp(self, node: ast.UnaryOp) -> None:
        if self._active() and isinstance(node.op, ast.Not):
            segment = ast.get_source_segment(self.source, node)
            operand = ast.get_source_segment(self.source, node.operand)
            if segment and operand and node.lineno == node.end_lineno and segment.startswith("not "):
                self._edit(
                    node,
                    segment,
                    operand if isinstance(node.operand, ast.Name | ast.Call | ast.Attribute) else f"({operand})",
                    "drop not",
                )
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        if not self._active():
            return
        value = node.value
        if isinstance(value, bool):
            self._edit(node, repr(value), repr(not value), f"{value} -> {not value}")
        elif isinstance(value, int | float):
            old = ast.get_source_segment(self.source, node)
            if old is not None:
                new = repr(_changed_number(value))
                self._edit(node, old, new, f"{old} -> {new}")

    def visit_Expr(self, node: ast.Expr) -> None:
        if isinstance(node.value, ast.Constant):
            return  # a docstring or a bare constant
        self.generic_visit(node)
        self._statement(node)

    def visit_Assign(self, node: ast.Assign) -> None:
        self.generic_visit(node)
        self._statement(node)

    def _statement(self, node: ast.stmt) -> None:
        """A one-line statement inside a function, replaced by ``pass``."""
        if not self._active() or not self._in_function or node.lineno != node.end_lineno:
            return
        segment = ast.get_source_segment(self.source, node)
        if segment is not None:
            self._edit(node, segment, "pass", "statement -> pass")


def automatic_mutants(root: Path = ROOT) -> list[Mutant]:
    mutants = []
    for path, functions in CORE.items():
        source = (root / path).read_text()
        finder = _Finder(source, functions)
        finder.visit(ast.parse(source))
        lines = source.splitlines()
        seen: Counter[str] = Counter()
        for line, col, end_line, end_col, old, new, operator in sorted(set(finder.edits)):
            base = f"{Path(path).name}:{line}:{col}"
            seen[base] += 1
            mutants.append(
                Mutant(
                    name=f"{base} {operator}" if seen[base] == 1 else f"{base}#{seen[base]} {operator}",
                    path=path,
                    old=old,
                    new=new,
                    description=operator,
                    line=line,
                    col=col,
                    end_line=end_line,
                    end_col=end_col,
                    source_line=lines[line - 1],
                )
            )
    for mutant in mutants:  # every edit must apply and leave valid Python
        ast.parse(mutant.apply((root / mutant.path).read_text()))
    return mutants


# ------------------------------------------------------------------------------------------------ running
@dataclass
class Result:
    name: str
    key: str
    path: str
    description: str
    source_line: str
    status: str  #: "killed", "timeout", "survived", "equivalent" (survived, and listed in EQUIVALENT)
    seconds: float
    killed_by: str = ""
    equivalent_reason: str = ""
    confirmed: str = ""  #: with --confirm: "survived the whole suite" or the test that killed it
    killers: list[str] = field(default_factory=list)  #: every failing test (all of them with --all-failures)


def make_copy(rev: str | None = None) -> Path:
    """A copy of the package, its env and its tests: of the working tree, or of the commit ``rev``."""
    copy = Path(tempfile.mkdtemp(prefix="sb3-pwcq-mutants-"))
    if rev is not None:
        archive = subprocess.run(
            ["git", "archive", "--format=tar", rev, "--", *COPIED], cwd=ROOT, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(copy)], input=archive, check=True)
        return copy
    for item in COPIED:
        source, target = ROOT / item, copy / item
        if source.is_dir():
            shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache"))
        elif source.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    return copy


def copy_environment(copy: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTEST_ADDOPTS")}
    env.update(PYTHONPATH=f"{copy}{os.pathsep}{copy / 'envs'}", PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    env.setdefault("OMP_NUM_THREADS", "1")  # the machine is shared
    return env


def check_imports_resolve_into(copy: Path) -> None:
    code = "import sb3_pwcq, sb3_pwcq_envs; print(sb3_pwcq.__file__); print(sb3_pwcq_envs.__file__)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=copy, env=copy_environment(copy), capture_output=True, text=True, check=True
    ).stdout.split()
    for path in out:
        if not Path(path).resolve().is_relative_to(copy.resolve()):
            raise SystemExit(f"import resolves to {path}, not into the copy {copy}: mutants would not be tested")


def run_tests(copy: Path, tests: list[str], timeout: float, stop: bool = True) -> tuple[str, float, list[str]]:
    """``("passed" | "failed" | "timeout", seconds, failing tests)`` of one pytest run in the copy (``stop``: at
    the first failure)."""
    command = [sys.executable, "-m", "pytest", *(["-x"] if stop else []), "-q", "-p", "no:cacheprovider"]
    command += ["--tb=no", "-rfE", *tests]
    command += [f"--deselect={test}" for test in DESELECTED]
    start = time.perf_counter()
    process = subprocess.Popen(
        command,
        cwd=copy,
        env=copy_environment(copy),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group, so a timeout ends the workers it spawned too
    )
    try:
        out, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        return "timeout", time.perf_counter() - start, []
    seconds = time.perf_counter() - start
    if process.returncode == 0:
        return "passed", seconds, []
    failing = [
        line.split(" ", 1)[1].split(" - ")[0] for line in out.splitlines() if line.startswith(("FAILED ", "ERROR "))
    ]
    return "failed", seconds, failing or [out.strip().splitlines()[-1] if out.strip() else "?"]


def ordered_for(mutant: Mutant, tests: list[str]) -> list[str]:
    """The env's tests first for a mutant of the env (pytest -x then stops sooner)."""
    if not mutant.path.startswith("envs/"):
        return tests
    return [t for t in tests if t.startswith("tests/envs/")] + [t for t in tests if not t.startswith("tests/envs/")]


def run_mutant(copy: Path, mutant: Mutant, tests: list[str], timeout: float, stop: bool = True) -> Result:
    target = copy / mutant.path
    original = target.read_text()
    try:
        target.write_text(mutant.apply(original))
        outcome, seconds, failing = run_tests(copy, ordered_for(mutant, tests), timeout, stop)
    finally:
        target.write_text(original)
    status = {"failed": "killed", "timeout": "timeout", "passed": "survived"}[outcome]
    reason = EQUIVALENT.get(mutant.key, "")
    if status == "survived" and reason:
        status = "equivalent"
    return Result(
        mutant.name,
        mutant.key,
        mutant.path,
        mutant.description,
        mutant.source_line.strip(),
        status,
        seconds,
        failing[0] if failing else "",
        reason,
        killers=failing,
    )


def select(mutants: list[Mutant], only: list[str], limit: int | None, seed: int) -> list[Mutant]:
    named = [m for m in mutants if m.name.startswith("named:")]
    automatic = [m for m in mutants if not m.name.startswith("named:")]
    if only:
        return [
            m for m in mutants if any(fnmatch.fnmatchcase(m.name, p) or fnmatch.fnmatchcase(m.key, p) for p in only)
        ]
    if limit:  # a seeded sample, spread over the modules in proportion to their mutants
        rng = random.Random(seed)
        by_module: dict[str, list[Mutant]] = {}
        for m in automatic:
            by_module.setdefault(m.path, []).append(m)
        chosen = []
        for group in by_module.values():
            share = max(1, round(limit * len(group) / len(automatic)))
            chosen += rng.sample(group, min(share, len(group)))
        automatic = sorted(chosen, key=lambda m: (m.path, m.line, m.col, m.name))
    return named + automatic


def report(results: list[Result], wall: float) -> str:
    lines = []
    scored = [r for r in results if r.status != "equivalent"]
    killed = [r for r in scored if r.status in ("killed", "timeout")]
    by_module: dict[str, list[Result]] = {}
    for r in scored:
        by_module.setdefault(Path(r.path).name, []).append(r)
    lines.append(f"{len(results)} mutants in {wall / 60:.1f} min ({wall / max(1, len(results)):.1f} s per mutant)")
    lines.append(
        f"mutation score: {len(killed)}/{len(scored)} killed = {100 * len(killed) / max(1, len(scored)):.1f} %"
        f" ({sum(r.status == 'equivalent' for r in results)} equivalent mutants left out)"
    )
    for module, group in sorted(by_module.items()):
        k = sum(r.status in ("killed", "timeout") for r in group)
        lines.append(f"  {module:<16} {k:>4}/{len(group):<4} {100 * k / len(group):5.1f} %")
    survivors = [r for r in results if r.status == "survived"]
    if survivors:
        lines.append("survivors:")
        for r in survivors:
            confirmed = f"  [{r.confirmed}]" if r.confirmed else ""
            lines.append(f"  {r.name}: {r.description}\n      {r.source_line}{confirmed}")
    equivalent = [r for r in results if r.status == "equivalent"]
    if equivalent:
        lines.append("equivalent (survived; see EQUIVALENT):")
        for r in equivalent:
            lines.append(f"  {r.name}: {r.equivalent_reason}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="list the selected mutants and stop")
    parser.add_argument("--only", action="append", default=[], help="fnmatch pattern on names or keys (repeatable)")
    parser.add_argument("--limit", type=int, default=None, help="sample this many automatic mutants (0: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample")
    parser.add_argument("--workers", type=int, default=1, help="parallel pytest runs (each on its own copy)")
    parser.add_argument("--tests", nargs="+", default=FAST_TESTS, help="test files or ids run against each mutant")
    parser.add_argument("--timeout-factor", type=float, default=3.0, help="timeout = factor x the unmutated run")
    parser.add_argument("--confirm", action="store_true", help="re-run each survivor against the whole tests/")
    parser.add_argument(
        "--all-failures", action="store_true", help="run every test against each mutant (no -x): which tests kill it"
    )
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--rev", default=None, help="copy this commit (git archive) instead of the working tree")
    args = parser.parse_args(argv)

    copies = [make_copy(args.rev) for _ in range(max(1, args.workers))]
    try:
        # the mutants are found in the copy itself, so edits made to the checkout meanwhile cannot shift them
        mutants = select([*NAMED, *automatic_mutants(copies[0])], args.only, args.limit, args.seed)
        for m in NAMED:  # every named mutant still applies to the sources as they are
            m.apply((copies[0] / m.path).read_text())
        if args.list:
            for m in mutants:
                print(f"{m.name}: {m.description}" + (f"\n    {m.source_line.strip()}" if m.source_line else ""))
            print(f"{len(mutants)} mutants")
            return 0
        source = args.rev or "the working tree"
        if args.rev:
            source += (
                " = "
                + subprocess.run(
                    ["git", "rev-parse", "--short", args.rev], cwd=ROOT, capture_output=True, text=True, check=True
                ).stdout.strip()
            )
        print(f"mutating a copy of {source} in {copies[0]}", flush=True)
        check_imports_resolve_into(copies[0])
        outcome, baseline, failing = run_tests(copies[0], args.tests, timeout=3600)
        if outcome != "passed":
            raise SystemExit(f"the unmutated copy does not pass the tests ({', '.join(failing)}); fix that first")
        timeout = max(args.timeout_factor * baseline, baseline + 60)
        print(
            f"unmutated run: {baseline:.0f} s, timeout per mutant {timeout:.0f} s; {len(mutants)} mutants", flush=True
        )
        start = time.perf_counter()
        results: list[Result] = []

        def one(index: int, mutant: Mutant, copy: Path) -> Result:
            result = run_mutant(copy, mutant, args.tests, timeout, stop=not args.all_failures)
            where = f" by {', '.join(result.killers)}" if result.killers else ""
            print(
                f"[{index + 1}/{len(mutants)} {time.perf_counter() - start:6.0f} s] {result.status:<10} "
                f"{mutant.name} ({result.seconds:.0f} s){where}",
                flush=True,
            )
            return result

        if len(copies) == 1:
            results = [one(i, m, copies[0]) for i, m in enumerate(mutants)]
        else:
            from concurrent.futures import ThreadPoolExecutor
            from queue import Queue

            free: Queue[Path] = Queue()
            for copy in copies:
                free.put(copy)

            def pooled(item: tuple[int, Mutant]) -> Result:
                copy = free.get()
                try:
                    return one(*item, copy)
                finally:
                    free.put(copy)

            with ThreadPoolExecutor(len(copies)) as pool:
                results = list(pool.map(pooled, enumerate(mutants)))
        if args.confirm:
            by_name = {m.name: m for m in mutants}
            for r in results:
                if r.status == "survived":
                    again = run_mutant(copies[0], by_name[r.name], ["tests"], 10 * timeout)
                    r.confirmed = (
                        "survived the whole suite" if again.status == "survived" else f"killed by {again.killed_by}"
                    )
                    print(f"confirm {r.name}: {r.confirmed}", flush=True)
        wall = time.perf_counter() - start
        text = report(results, wall)
        print(text)
        if args.json:
            args.json.write_text(
                json.dumps(
                    {"wall_seconds": wall, "baseline_seconds": baseline, "results": [asdict(r) for r in results]},
                    indent=1,
                )
            )
        return 0
    finally:
        for copy in copies:
            shutil.rmtree(copy, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
