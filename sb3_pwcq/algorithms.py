"""The paper's five algorithms: each names its update rule and its collector, nothing more.

|                      | per-step collector | piecewise-constant collector |
|----------------------|--------------------|------------------------------|
| standard rule        | ``QLearning``      | ``PWCQ``                     |
| minimax rule (Heger) | ``QHat``           |                              |
| lower-bound rule     | ``QLB``            | ``PWCQLB``                   |

All take the hyperparameters documented on :class:`sb3_pwcq.tabular.TabularAlgorithm`.
"""

from __future__ import annotations

from sb3_pwcq.collectors import PerStepCollector, PiecewiseConstantCollector
from sb3_pwcq.rules import LowerBoundRule, MinimaxRule, StandardRule
from sb3_pwcq.tabular import TabularAlgorithm


class QLearning(TabularAlgorithm):
    """Watkins' Q-learning: one ``Q ← (1 − α) Q + α (r + γ max Q(s', ·))`` update per env step."""

    rule_class = StandardRule
    collector_class = PerStepCollector
    preset_name = "q"


class QHat(TabularAlgorithm):
    """Heger's minimax Q̂-learning: ``Q ← min(Q, r + γ max Q(s', ·))`` per step, from an optimistic start.

    ``learning_rate`` and ``visit_decay`` are ignored (the rule has no step size). The start is ``q_init``,
    or ``max_reward / (1 − γ)`` from ``max_reward`` or the env's ``pwcq_defaults``.
    """

    rule_class = MinimaxRule
    collector_class = PerStepCollector
    preset_name = "qhat"


class QLB(TabularAlgorithm):
    """Q_LB-learning: per step, a worse target is taken at once (``U < Q → Q ← U``), else an α-step."""

    rule_class = LowerBoundRule
    collector_class = PerStepCollector
    preset_name = "qlb"


class PWCQ(TabularAlgorithm):
    """Piecewise-constant Q-learning: hold the action until the cell changes, then one SMDP update."""

    rule_class = StandardRule
    collector_class = PiecewiseConstantCollector
    preset_name = "pwcq"


class PWCQLB(TabularAlgorithm):
    """Piecewise-constant Q_LB: held actions as :class:`PWCQ`, updated with the lower-bound rule."""

    rule_class = LowerBoundRule
    collector_class = PiecewiseConstantCollector
    preset_name = "pwcqlb"
