"""Update rules: given ``Q(s, a)``, a target ``U`` and a step size ``α``, the new ``Q(s, a)``.

The target ``U`` is built by the collector (``r + γ max Q(s', ·)`` per step, or the SMDP target
``Σ γ^(i−1) r_i + γ^N max Q(s', ·)`` for a held action); a rule only decides how ``Q`` moves toward it.
"""

from __future__ import annotations


class UpdateRule:
    """Base class. ``uses_step_size`` is False for rules that ignore ``α`` (Heger's minimax)."""

    uses_step_size = True
    #: whether ``train/lower_bound_fraction`` (share of updates with ``U < Q``) is logged
    logs_lower_bound_fraction = False

    def __call__(self, q: float, target: float, alpha: float) -> float:
        raise NotImplementedError


class StandardRule(UpdateRule):
    """Watkins' Q-learning: ``Q ← (1 − α) Q + α U``."""

    def __call__(self, q: float, target: float, alpha: float) -> float:
        return q + alpha * (target - q)


class MinimaxRule(UpdateRule):
    """Heger's Q̂-learning: ``Q ← min(Q, U)``. Needs an optimistic start; keeps the worst case ever seen."""

    uses_step_size = False

    def __call__(self, q: float, target: float, alpha: float) -> float:
        return target if target < q else q


class LowerBoundRule(UpdateRule):
    """Q_LB: a worse case is taken at once (``U < Q`` → ``Q ← U``), otherwise an ordinary α-step.

    As α decays a worst case that stops recurring is washed out; with α = 0 it is Heger's rule.
    """

    logs_lower_bound_fraction = True

    def __call__(self, q: float, target: float, alpha: float) -> float:
        return target if target < q else q + alpha * (target - q)
