"""The paper's five algorithms: each names its update rule and its collector, nothing more.

|                      | per-step collector | piecewise-constant collector |
|----------------------|--------------------|------------------------------|
| standard rule        | ``QLearning``      | ``PWCQ``                     |
| minimax rule (Heger) | ``QHat``           |                              |
| lower-bound rule     | ``QLB``            | ``PWCQLB``                   |

All take the hyperparameters documented on :class:`sb3_pwcq.tabular.TabularAlgorithm`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stable_baselines3.common.save_util import load_from_zip_file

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


def load_model(path: str | Path, env: Any = None, **kwargs: Any) -> TabularAlgorithm:
    """Load a saved model with the class that saved it (``QLearning``, ..., ``PWCQLB``)."""
    data, _, _ = load_from_zip_file(path, load_data=True)
    name = (data or {}).get("algorithm_name")
    classes = {cls.__name__: cls for cls in (QLearning, QHat, QLB, PWCQ, PWCQLB)}
    if name not in classes:
        raise ValueError(f"{path} was not saved by an sb3-pwcq algorithm (algorithm_name={name!r}).")
    return classes[name].load(path, env=env, **kwargs)


def learner_class(path: str | Path) -> type[Any]:
    """The class that saved ``path``: a tabular algorithm (its ``algorithm_name``), a deep learner of
    :data:`sb3_pwcq.baselines.METHODS` trained by ``sb3-pwcq train`` (its ``sb3_pwcq_learner``), read from the
    archive's JSON alone.

    :raises ValueError: for any other file
    """
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path} is not a saved SB3 model ({error}).") from None
    classes = {cls.__name__: cls for cls in (QLearning, QHat, QLB, PWCQ, PWCQLB)}
    if data.get("algorithm_name") in classes:
        return classes[data["algorithm_name"]]
    from sb3_pwcq.baselines import METHODS

    if data.get("sb3_pwcq_learner") in METHODS:
        return METHODS[data["sb3_pwcq_learner"]].algorithm_class()
    raise ValueError(f"{path} was not saved by sb3-pwcq train (neither a tabular algorithm nor a learner it names).")


def load_learner(path: str | Path, env: Any = None, **kwargs: Any) -> Any:
    """Load any model ``sb3-pwcq train`` saved, tabular or deep, with the class that saved it
    (:func:`learner_class`); ``kwargs`` go to its ``load`` (``device="cpu"`` unless given)."""
    return learner_class(path).load(path, env=env, **{"device": "cpu", **kwargs})
