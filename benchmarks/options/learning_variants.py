"""Variants of PWC-Q_LB that were measured and rejected: does any of them close more of the gap?

Each variant is a small subclass of :class:`sb3_pwcq.PWCQLB` defined here (the package is untouched), run
through the unchanged two-phase protocol beside the recommended configuration, on the same recordings and
seeds. Each one tests a hypothesis of the docs' "Closing the gap to the expert" (docs/learning_level.md):

- ``episode-replay``: after each learning episode, its segments are applied once more, latest first, so the
  value of reaching the ball travels back along the whole episode at once (Lin's experience replay, backward).
  Hypothesis: on-line learning is slow because value moves one segment per episode.
- ``soft-drop``: a worse target moves Q half way (``Q ← Q + 0.5 (U − Q)``) instead of all the way.
  Hypothesis: taking every worse case at once keeps the table pinned near the −100 floor.
- ``informed-drop``: a worse target is taken at once only when its bootstrap cell carries information (its
  best value above the −100 start); a bootstrap from a cell still at the start is an ordinary α-step.
  Hypothesis: the floor is absorbing because a target bootstrapping from a −100 cell is exactly −100.
- ``demo-lr-0.3`` / ``demo-lr-1.0`` (with the preset's single chronological pass, and with 10 reverse passes):
  the supervised phase uses its own, larger step size, so the demonstrated paths leave pretraining with
  informative values (their worst returns) instead of values 1e-6 above the floor.
  Hypothesis: the flat floor after pretraining is what keeps the learner near its teacher.

The variants are added to :data:`sb3_pwcq.learners.LEARNERS` under their names when this module is
imported (also by the process pool's workers), so :func:`run_two_phase` builds them with the robot preset
filled in exactly as for ``pwcqlb``.

    python benchmarks/options/learning_variants.py [--seeds 100 ... 109] [--workers 2] [--curves FILE.json]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from options.option_sweep import TUNING_SEEDS, curves_table, print_table, record, save_curves  # recordings, tables

from sb3_pwcq import PWCQLB
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import TwoPhaseConfig, reference_steps, run_two_phase
from sb3_pwcq.learners import LEARNERS
from sb3_pwcq.rules import LowerBoundRule, StandardRule
from sb3_pwcq.scaleout import process_pool

ENV = "OmniRobotGoToBall-v0"


class EpisodeReplay(PWCQLB):
    """After each learning episode, its segments once more, latest first, with targets from the table as it is."""

    def _close_segment(self, next_cell: int, terminated: bool, env_index: int = 0) -> None:
        c = self.collector
        segment = (c.start[env_index], c.held[env_index], c.returns[env_index], c.discounts[env_index])
        self.__dict__.setdefault("_episode", {}).setdefault(env_index, []).append((*segment, next_cell, terminated))
        super()._close_segment(next_cell, terminated, env_index)

    def _observe(self, env_index: int, next_cell: int, reward: float, done: bool, info: dict) -> None:
        super()._observe(env_index, next_cell, reward, done, info)
        if done:
            for cell, action, ret, discount, reached, terminated in reversed(self._episode.pop(env_index, [])):
                self._update(cell, action, ret if terminated else ret + discount * self.policy.row_max[reached])


class HalfwayDropRule(LowerBoundRule):
    """Q_LB whose worse case moves Q half way instead of all the way."""

    def __call__(self, q: float, target: float, alpha: float) -> float:
        return q + (0.5 if target < q else alpha) * (target - q)


class SoftDrop(PWCQLB):
    rule_class = HalfwayDropRule


class InformedDrop(PWCQLB):
    """A worse target bootstrapping from a cell still at the start value is an ordinary α-step."""

    def _apply_segment(self, cell: int, action: int, ret: float, discount: float, steps: int, bootstrap: Any) -> None:
        lower_bound = self.rule
        if bootstrap is not None and bootstrap <= self.initial_q_value():
            self.rule = StandardRule()
        try:
            super()._apply_segment(cell, action, ret, discount, steps, bootstrap)
        finally:
            self.rule = lower_bound


def with_demo_learning_rate(alpha: float) -> type[PWCQLB]:
    """PWC-Q_LB whose supervised phase uses the step size ``alpha`` (the on-line phase keeps its own)."""

    class DemoLearningRate(PWCQLB):
        def pretrain(self, *args: Any, **kwargs: Any) -> PWCQLB:
            online, self._current_lr = self._current_lr, alpha
            try:
                return super().pretrain(*args, **kwargs)
            finally:
                self._current_lr = online

    return DemoLearningRate


REVERSE_10 = {"demo_replay_order": "reverse", "demo_epochs": 10}  # the Figure 2 grid's reverse-replay ablation
VARIANTS: dict[str, tuple[type[PWCQLB], dict]] = {
    "recommended (the preset)": (PWCQLB, {}),
    "episode-replay": (EpisodeReplay, {}),
    "soft-drop": (SoftDrop, {}),
    "informed-drop": (InformedDrop, {}),
    "demo-lr-0.3": (with_demo_learning_rate(0.3), {}),
    "demo-lr-0.3, 10 reverse passes": (with_demo_learning_rate(0.3), REVERSE_10),
    "demo-lr-1.0": (with_demo_learning_rate(1.0), {}),
    "demo-lr-1.0, 10 reverse passes": (with_demo_learning_rate(1.0), REVERSE_10),
}
# workers import this module too; each variant learns as PWC-Q_LB does, with its own class
LEARNERS.update(
    {name: replace(LEARNERS["pwcqlb"], name=name, label=name, class_path=algo) for name, (algo, _) in VARIANTS.items()}
)


def one_run(name: str, seed: int, demos: Demonstrations, references: dict) -> list[int]:
    config = TwoPhaseConfig(algo=name, env_id=ENV, seed=seed, hyperparameters=VARIANTS[name][1])
    return [t.steps for t in run_two_phase(config, demos, references).trials]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(TUNING_SEEDS))
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--curves", type=Path, help="also write every run's exploitation-trial steps to this JSON")
    args = parser.parse_args()

    with process_pool(args.workers) as pool:
        references = pool.submit(reference_steps, ENV)
        demos = dict(zip(args.seeds, pool.map(record, [ENV] * len(args.seeds), args.seeds), strict=True))
        references = references.result()
        jobs = [(name, seed) for name in args.variants for seed in args.seeds]
        curves = pool.map(one_run, *zip(*[(n, s, demos[s], references) for n, s in jobs], strict=True))
        results = dict(zip(jobs, curves, strict=True))

    title = f"PWC-Q_LB variants on {ENV}"
    print_table(title, args.variants, args.seeds, results, references)
    if args.curves:
        settings = {name: VARIANTS[name][1] for name in args.variants}
        save_curves(args.curves, title, settings, references, results, args.seeds)


def variants_table(data: Path) -> str:
    """The docs' table (``benchmarks/tables.py``), from the committed curves of the command above."""
    return curves_table(data / "learning-variants.json")


if __name__ == "__main__":  # the process pool spawns workers that import this file
    main()
