"""The fair fight: SB3's deep learners against PWC-Q_LB on the robot under the paper's protocol, at equal env
steps. Its plan (methods × budgets × seeds, :data:`PLAN`), the budget, one run of it (resumable mid-run) and its
``runs.csv`` rows. It sits above the runner; nothing below it imports it.

``benchmarks/headline/baselines.py`` runs the grid and reports it, through :func:`run`.

**The methods** (the deep learners of :data:`sb3_pwcq.learners.LEARNERS`), each on one env (one robot), with an
exploitation trial every 5 learning episodes (:class:`BudgetedTrials`, the tabular runs'
:class:`~sb3_pwcq.protocol.ExploitationTrials`):

- ``ppo``, ``sac``, ``td3``: SB3's PPO, SAC, TD3 on ``OmniRobotKickoffContinuous-v0`` (a ``Box(-1, 1, (3,))``
  body-frame velocity command, applied to the wheels as given), observation through
  :class:`~sb3_pwcq.wrappers.PolarFeatures` (distance scaled to [-1, 1], cos and sin of the angle);
- ``dqn``: SB3's DQN on ``OmniRobotKickoff-v0``, the 1,296 actions flattened
  (:class:`~sb3_pwcq.wrappers.FlattenMultiDiscreteAction`), the same observation;
- ``sac_demos``: :class:`~sb3_pwcq.deep.DemoSAC` (RLPD's recipe on SB3's SAC) on the continuous id, with the
  tabular runs' recording of the same seed (``record_demonstrations(TwoPhaseConfig(env_id="OmniRobotKickoff-v0",
  seed=seed, demo_episodes=60))``), each recorded action turned into the box command that drives the robot the
  same way (:func:`sb3_pwcq_envs.actions.action_to_box`), in its second replay buffer;
- ``pwc_dqn``: :class:`~sb3_pwcq.PWCDQN` as it is, on the discrete id with the observation rescaled to [-1, 1]
  (:func:`~sb3_pwcq.wrappers.scale_observation`: its grid needs the per-dimension cells of the raw observation,
  which cos / sin do not have) and the preset's 5 × 24 grid mapped onto it.

**The budget** counts every env step the robot takes: the recording (``sac_demos``), learning, and the greedy
trials. 1× is the mean of that count over the reported PWC-Q_LB runs (seeds 0–19) of the Figure 2 kick-off grid
(:func:`budget_steps`, read from ``docs/results/data/figure2-kickoff/runs.csv``, whose ``total_env_steps`` is
``demo_steps + learning steps + trial steps`` of each run); 10× is ten times that. A run stops at the first
step where its count reaches the budget (a trial under way when it does finishes first).

**One runner**: :func:`run` makes each run through :func:`sb3_pwcq.experiment.run_two_phase`, the one behind
``sb3-pwcq train`` (:func:`run_config` says how a :class:`RunSpec` becomes its config), so its checkpoints are
:mod:`sb3_pwcq.checkpoints`' (the model, its replay buffer or PPO's rollout in progress with its recording,
the protocol's counters, every random stream and the robot's state between episodes): a run continues from
the latest one in its folder, bit-identical to a run never stopped (``tests/test_baselines.py`` checks it).
"""

from __future__ import annotations

import hashlib
import json
import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import TwoPhaseConfig, env_kwargs_key, record_demonstrations, run_or_resume
from sb3_pwcq.exposure import EpisodeExposure, summary_columns
from sb3_pwcq.learners import CONTINUOUS, DEFAULT_DEMO_EPISODES, KICKOFF, LEARNERS
from sb3_pwcq.protocol import BudgetedTrials, ExploitationTrial
from sb3_pwcq.reproduce import read_grid_data
from sb3_pwcq.scaleout import software_stack
from sb3_pwcq.stats import EXPERT_FACTOR, REPORTED_SEEDS, first_reaching, last10_mean, late_timeouts
from sb3_pwcq.stopping import OperatorStop

__all__ = ["CONTINUOUS", "KICKOFF"]  # the learners', kept importable from here

GRID_DATA = "figure2-kickoff"  #: the Figure 2 kick-off grid's folder in ``docs/results/data/``
EVERY = 5  #: learning episodes between two exploitation trials
SECONDS_PER_STEP = 0.04  #: the robot's control period: robot time of an env step
BUDGETS = {"1x": 1, "10x": 10}  #: budget name → multiple of the PWC-Q_LB runs' mean env steps


#: the bars: runs per method and budget the docs' table reports (issue 26)
PLAN: dict[tuple[str, str], int] = {
    ("ppo", "1x"): 20,
    ("dqn", "1x"): 20,
    ("sac", "1x"): 10,
    ("sac_demos", "1x"): 10,
    ("ppo", "10x"): 5,
    ("sac_demos", "10x"): 2,
}


# ----------------------------------------------------------------------------------------------- the recording
def recording(seed: int, episodes: int = DEFAULT_DEMO_EPISODES) -> Demonstrations:
    """The tabular runs' recording of ``seed``: the kick-off preset's demonstrator, ``episodes`` episodes on the
    discrete id (the same call the Figure 2 grid makes, so the same steps)."""
    return record_demonstrations(TwoPhaseConfig(env_id=KICKOFF, seed=seed, demo_episodes=episodes))


# ----------------------------------------------------------------------------------------------- the budget
def pwcqlb_runs(data: Path) -> list[dict[str, Any]]:
    """The reported PWC-Q_LB runs (seeds 0–19) of the Figure 2 kick-off grid, as
    :func:`sb3_pwcq.reproduce.read_grid_data` reads them."""
    runs, _ = read_grid_data(Path(data) / GRID_DATA)
    return [r for r in runs if r["name"] == "pwcqlb" and r["env"] == KICKOFF and r["seed"] in REPORTED_SEEDS]


def budget_steps(data: Path, budget: str = "1x") -> int:
    """The budget in env steps: ``BUDGETS[budget]`` × the mean ``total_env_steps`` (recording + learning +
    trials) of the reported PWC-Q_LB runs of the kick-off grid in ``data``, rounded to a step."""
    runs = pwcqlb_runs(data)
    if not runs:
        raise ValueError(f"No PWC-Q_LB run of {KICKOFF} (seeds 0-19) in {Path(data) / GRID_DATA}.")
    return round(BUDGETS[budget] * statistics.mean(r["total_env_steps"] for r in runs))


def grid_references(data: Path) -> dict[str, float]:
    """The kick-off id's reference controllers' mean steps as the Figure 2 grid measured them
    (:func:`sb3_pwcq.experiment.reference_steps`, 20 episodes each)."""
    return json.loads((Path(data) / GRID_DATA / "references.json").read_text())[KICKOFF]


# ----------------------------------------------------------------------------------------------- one run
def run_key(method: str, budget_name: str, seed: int | str, env_kwargs: Mapping[str, Any] | None = None) -> str:
    """A run's name in the data folder (``trials/<key>.csv``) and in a grid's records; the env's keyword arguments
    after the budget if any (``sac_demos-1x+speed_separation=true-s0``)."""
    return f"{method}-{budget_name}{env_kwargs_key(env_kwargs)}-s{seed}"


@dataclass(frozen=True)
class RunSpec:
    """One run: plain data (sent to spawned workers; its :meth:`config` identifies a finished run).

    :param method: a name of :data:`LEARNERS`
    :param seed: seeds the model, the env and (``sac_demos``) the recording
    :param budget_name: ``"1x"``, ``"10x"`` (or any label)
    :param budget: env steps (recording + learning + trials)
    :param hyperparameters: flat hyperparameters (see :func:`model_kwargs`)
    :param source: where they come from (the tuned YAML, or "untuned: SB3's defaults")
    :param demo_episodes: the recording's episodes (``sac_demos``; the tabular runs' 60)
    :param env_kwargs: keyword arguments of the env (``{"speed_separation": True}``), in the run's key
    """

    method: str
    seed: int
    budget_name: str
    budget: int
    hyperparameters: Mapping[str, Any]
    source: str = ""
    demo_episodes: int = DEFAULT_DEMO_EPISODES
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return run_key(self.method, self.budget_name, self.seed, self.env_kwargs)

    def config(self) -> dict[str, Any]:
        given = {"env_kwargs": dict(self.env_kwargs)} if self.env_kwargs else {}  # the committed runs' as they were
        return {
            **given,
            "method": self.method,
            "env_id": LEARNERS[self.method].env_id,
            "seed": self.seed,
            "budget_name": self.budget_name,
            "budget": self.budget,
            "hyperparameters": dict(self.hyperparameters),
            "demo_episodes": self.demo_episodes if LEARNERS[self.method].demonstrations else 0,
        }


@dataclass
class Run:
    """What one run produced (JSON data but the trials, see :meth:`summary`)."""

    spec: RunSpec
    trials: list[ExploitationTrial]
    demo_steps: int
    learning_steps: int
    trial_steps: int
    wall_seconds: float
    learn_seconds: float  #: of which learning and trials (not the recording, not checkpoints)
    resumed: int  #: how many times it continued from a checkpoint
    policy_sha256: str = ""  #: of the final policy's parameters: equal runs end with equal networks
    exposure: list[EpisodeExposure] = field(default_factory=list)  #: every on-line episode's (ExposureMonitor)

    @property
    def env_steps(self) -> int:
        return self.demo_steps + self.learning_steps + self.trial_steps

    def summary(self) -> dict[str, Any]:
        done = self.learning_steps + self.trial_steps
        return {
            **self.spec.config(),
            "source": self.spec.source,
            "demo_steps": self.demo_steps,
            "learning_steps": self.learning_steps,
            "trial_steps": self.trial_steps,
            "env_steps": self.env_steps,
            "wall_seconds": self.wall_seconds,
            "env_steps_per_second": done / self.learn_seconds if self.learn_seconds > 0 else None,
            "resumed": self.resumed,
            "policy_sha256": self.policy_sha256,
            **summary_columns(self.exposure),
            "stack": software_stack(),
        }


def run_config(spec: RunSpec, checkpoint_every: int = 0) -> TwoPhaseConfig:
    """The run as the one runner (:func:`sb3_pwcq.experiment.run_two_phase`) takes it: the method's env,
    ``spec``'s hyperparameters in full, a trial every :data:`EVERY` learning episodes, and the budget, which
    stops learning before any episode count could (``episodes`` is the budget: an episode takes a step at
    least)."""
    method = LEARNERS[spec.method]
    return TwoPhaseConfig(
        algo=spec.method,
        env_id=method.env_id,
        seed=spec.seed,
        demo_episodes=spec.demo_episodes if method.demonstrations else 0,
        episodes=spec.budget,
        exploit_every=EVERY,
        hyperparameters=dict(spec.hyperparameters),
        budget=spec.budget,
        checkpoint_every=checkpoint_every,
        tuned=False,
        env_kwargs=dict(spec.env_kwargs),
    )


def run(
    spec: RunSpec,
    folder: Path | None = None,
    checkpoint_every: int | None = None,
    on_trial: Callable[[BudgetedTrials], None] | None = None,
    stop: OperatorStop | None = None,
) -> Run:
    """One run of ``spec`` through the one runner, continuing from the latest checkpoint in ``folder`` if
    there is one (:mod:`sb3_pwcq.checkpoints`, as ``sb3-pwcq train --resume`` does).

    :param folder: the run's checkpoint folder; None: no checkpoint
    :param checkpoint_every: learning env steps between checkpoints (None or 0: none)
    :param on_trial: called after each exploitation trial (Optuna's pruning)
    :param stop: an operator stop (:class:`~sb3_pwcq.stopping.OperatorStop`; a test's e-stop)
    :raises Interrupted: if ``stop`` ended the run (its checkpoints stay in ``folder``)
    """
    from sb3_pwcq.checkpoints import remove_checkpoints

    checkpoints = Path(folder) if folder is not None and checkpoint_every else None
    config = run_config(spec, checkpoint_every or 0)
    result = run_or_resume(config, checkpoints, references={}, stop=stop, on_trial=on_trial)
    result.model.get_env().close()  # the pybullet client goes
    if result.stopped is not None:
        raise Interrupted(f"{spec.key}: stopped by {result.stopped}; its checkpoints are in {checkpoints}")
    if checkpoints is not None:
        remove_checkpoints(checkpoints)
    return Run(
        spec,
        list(result.trials),
        result.demo_steps,
        result.learning_steps,
        result.trial_steps,
        wall_seconds=result.wall_seconds,
        learn_seconds=result.learn_seconds,
        resumed=result.resumed,
        policy_sha256=parameters_sha256(result.model),
        exposure=list(result.exposure),
    )


def parameters_sha256(model: BaseAlgorithm) -> str:
    """A digest of the policy's parameters and buffers, in their order."""
    digest = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        digest.update(name.encode() + tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


class Interrupted(RuntimeError):
    """Raised by :func:`run` when an operator stop ended it."""


def run_row(summary: Mapping[str, Any], trials: Sequence[Mapping[str, Any]], references: Mapping[str, float]) -> dict:
    """One ``runs.csv`` row from a run's summary and its trials."""
    offset = int(summary["demo_steps"])
    steps = [int(t["steps"]) for t in trials]
    timeouts, late = late_timeouts(trials)
    beat = first_reaching(trials, offset, references["sub_optimal"], strictly=True)
    expert = first_reaching(trials, offset, EXPERT_FACTOR * references["expert"], strictly=False)
    return {
        "algorithm": summary["method"],
        "env_id": summary["env_id"],
        "budget": summary["budget_name"],
        "seed": summary["seed"],
        "last10_mean": round(last10_mean(steps), 6) if steps else "",
        "late_timeouts": timeouts,
        "late_trials": late,
        "trials": len(steps),
        "env_steps": summary["env_steps"],
        "budget_steps": summary["budget"],
        "demo_steps": offset,
        "steps_to_beat_demonstrator": "" if beat is None else beat,
        "steps_to_expert_level": "" if expert is None else expert,
        "wall_seconds": round(float(summary["wall_seconds"]), 1),
        "env_steps_per_second": round(float(summary["env_steps_per_second"] or 0.0), 1),
        "resumed": summary.get("resumed", 0),
        "hyperparameters": summary.get("source", ""),
        **{name: summary.get(name, "") for name in EXPOSURE_FIELDS},
    }


RUN_FIELDS = [
    "algorithm",
    "env_id",
    "budget",
    "seed",
    "last10_mean",
    "late_timeouts",
    "late_trials",
    "trials",
    "env_steps",
    "budget_steps",
    "demo_steps",
    "steps_to_beat_demonstrator",
    "steps_to_expert_level",
    "wall_seconds",
    "env_steps_per_second",
    "resumed",
    "hyperparameters",
]
#: runs.csv's exposure columns (:func:`sb3_pwcq.exposure.summary_columns`) and the software the run ran on
EXPOSURE_FIELDS = [*summary_columns([]), "stack"]
RUN_FIELDS += EXPOSURE_FIELDS
