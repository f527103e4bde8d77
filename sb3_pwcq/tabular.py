"""``TabularAlgorithm``: the shared SB3 ``BaseAlgorithm`` behind all five algorithms.

An algorithm is an update rule (:mod:`sb3_pwcq.rules`) times a collector (:mod:`sb3_pwcq.collectors`);
everything else — construction and validation, the learn loop, exploration, logging, saving — is here.

Consistency guarantees
    Within a step the table is updated first, then ``callback.on_step()`` runs, so a callback sees the
    table including that step, and a callback returning False stops training with the table consistent.
    An exception from the env (or a ``KeyboardInterrupt``) inside ``env.step`` leaves the table, visit
    counts and the open segments as they were before that step: at most the interrupted transition is
    lost, and the model can be saved and trained on. Loading a saved model resets the env, so a held
    action that was in progress at save time is dropped.
"""

from __future__ import annotations

import functools
import inspect
import io
import pathlib
import sys
import time
import warnings
from collections.abc import Callable, Iterable
from typing import Any, ClassVar, TypeVar

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule, configure_logger, safe_mean
from stable_baselines3.common.vec_env import VecEnv

from sb3_pwcq.collectors import Collector
from sb3_pwcq.demonstrations import Demonstrations, DemonstrationSource, as_demonstrations, space_to_json
from sb3_pwcq.exploration import EpsilonGreedy
from sb3_pwcq.grid import ActionCodec, StateGrid, UnsupportedSpaceError
from sb3_pwcq.policies import TabularPolicy
from sb3_pwcq.presets import load_preset
from sb3_pwcq.random_stream import RandomStream
from sb3_pwcq.rules import MinimaxRule, StandardRule, UpdateRule
from sb3_pwcq.saving import RUN_BOOKKEEPING as SB3_RUN_BOOKKEEPING
from sb3_pwcq.saving import save_model
from sb3_pwcq.vec_env import ArrayCopyDummyVecEnv, copy_infos, vectorize
from sb3_pwcq.wrappers import ControlPeriod

SelfTabularAlgorithm = TypeVar("SelfTabularAlgorithm", bound="TabularAlgorithm")

#: the env hook: ``env.unwrapped.pwcq_defaults`` may hold any of these keys
HOOK_KEYS = ("bins", "circular_actions", "max_reward")
#: attributes that describe one ``learn()`` call, not the model: not saved (see :meth:`TabularAlgorithm.save`):
#: SB3's (:data:`sb3_pwcq.saving.RUN_BOOKKEEPING`) and this class's log window and accumulators.
RUN_BOOKKEEPING = (
    *SB3_RUN_BOOKKEEPING,
    "_episodes_at_last_dump",
    "_log_updates",
    "_log_td_sum",
    "_log_lower",
    "_log_segments",
    "_log_hold_steps",
    "_step_periods",  # the env's control periods, read when learn() starts
)


def _remember_explicit_arguments(init: Callable[..., None]) -> Callable[..., None]:
    """Record which constructor arguments the caller gave (``self._explicit_arguments``): the env's preset
    fills only the others."""
    signature = inspect.signature(init)

    @functools.wraps(init)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> None:
        # sorted, not a set: a set pickles in an order that varies between processes, and this is saved
        self._explicit_arguments = tuple(sorted(set(signature.bind(self, *args, **kwargs).arguments) - {"self"}))
        init(self, *args, **kwargs)

    return wrapper


def _accept_sb3_keyword_env(init: Callable[..., None]) -> Callable[..., None]:
    """Accept SB3's ``Algo("TabularPolicy", env=env)``: the first positional argument is then the policy (as in
    SB3's signature), where Python would bind it to ``env`` and fail on ``env`` given twice."""

    @functools.wraps(init)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> None:
        if args and "env" in kwargs and "policy" not in kwargs:
            kwargs["policy"], args = args[0], args[1:]
        init(self, *args, **kwargs)

    return wrapper


class TabularAlgorithm(BaseAlgorithm):
    """Tabular Q-learning family on a state grid, as an SB3 algorithm.

    :param env: the environment (a gymnasium env, a VecEnv, or a registered id). Its observation space
        must be ``Discrete``, ``MultiDiscrete``, ``MultiBinary``, or a 1-D ``Box`` gridded by
        ``policy_kwargs=dict(bins=...)`` (or by the env's ``pwcq_defaults``); its action space ``Discrete``,
        ``MultiDiscrete`` or 1-D ``MultiBinary``. SB3's order ``Algo("TabularPolicy", env)`` is accepted too.
    :param policy: the policy, ``"TabularPolicy"`` (the only one) or its class
    :param learning_rate: the step size α: a float for a constant α, or a schedule (a function of the
        remaining progress, 1 → 0) as elsewhere in SB3. Ignored by ``QHat``.
    :param gamma: the discount factor γ, in [0, 1)
    :param discount_by: what the discount counts: ``"steps"`` (the paper: a segment held for N steps is
        discounted by ``γ^N``) or ``"elapsed_time"`` (a departure, for a real robot whose steps do not all
        last a period: each step counts as its measured duration in periods, ``info["step_duration_s"] /
        period_s``, so the reward of step i is discounted by ``γ^(time elapsed before it / period)`` and the
        bootstrap by ``γ^(the segment's whole duration / period)``; exactly the step count when every step
        lasts one period). ``"elapsed_time"`` needs every env wrapped in
        :class:`~sb3_pwcq.wrappers.ControlPeriod`, whose ``period_s`` is the unit; the demonstrations'
        replay (:meth:`pretrain`), whose recordings hold no durations, counts steps.
    :param visit_decay: exponent ω ≥ 0 of the per-pair decay: a pair already updated ``n`` times gets
        ``α = learning_rate / (1 + n)^ω``. 0 turns the decay off. The default 0.8 lies in (1/2, 1], where
        the step sizes satisfy Robbins–Monro (Σα = ∞, Σα² < ∞); below 1 it converges polynomially fast,
        where ω = 1 is exponentially slow in 1/(1 − γ) (Even-Dar & Mansour, 2003). Ignored by ``QHat``.
    :param first_update: how a pair's first update treats the start value: ``"step"`` (the paper: an
        ordinary step of the rule from ``q_init``) or ``"replace"`` (a departure: the first target replaces
        the start value, which carries no information about the pair, so a newly tried action is judged by
        what it did at once instead of climbing from the start over many visits; later updates are the rule's)
    :param q_init: the initial value of every table entry. ``None`` means 0, except for ``QHat``, whose
        minimax rule can only lower values and so needs an optimistic start: ``max_reward / (1 − γ)``.
    :param max_reward: the largest one-step reward, used for ``QHat``'s optimistic start when ``q_init``
        is ``None`` (the env hook can provide it)
    :param exploration_initial_eps: ε at the start of training, in [0, 1]
    :param exploration_final_eps: ε at the end of the decay, in [0, 1]
    :param exploration_fraction: fraction of the training over which ε decays linearly, in [0, 1]
    :param exploration_delta: ``None`` for ordinary ε-greedy (an explorative action is uniform over all
        actions); an int, or one int per actuator, for local ε-greedy: each actuator's explorative index is
        drawn uniformly within ``±δ`` of the greedy one (see :mod:`sb3_pwcq.exploration`)
    :param circular_actions: one bool per actuator: a circular actuator (a heading) wraps around in local
        exploration; the others stay within their range. Default: the env hook's, else none circular.
    :param exploration_actuators: which actuators an explorative action changes, in local ε-greedy:
        ``"all"`` (the paper: every actuator is drawn in its window, so a change of one actuator alone is
        rare) or ``"one"`` (a departure from the paper: one actuator, chosen uniformly, moves to another
        index in its window; the others keep the greedy index)
    :param demo_epochs: passes over the demonstrations in :meth:`pretrain` (the paper: one)
    :param demonstrations: a recording to learn from before the first on-line step: the first ``learn()``
        replays it with :meth:`pretrain` (unless ``pretrain`` was called already). A
        :class:`~sb3_pwcq.demonstrations.Demonstrations`, a path to its ``.npz``, a Minari dataset (or its id),
        or a sequence of trajectories shaped as the ``imitation`` library's (``obs`` with T + 1 rows, ``acts``,
        ``rews``, ``terminal``). Not saved with the model.
    :param demo_rule: the update rule of :meth:`pretrain`: ``"same"`` (the paper: the algorithm's own) or
        ``"standard"`` (a departure: the demonstrations are averaged with Watkins' rule, so a demonstrated
        action keeps the value of what it usually led to; the on-line phase then uses the algorithm's rule)
    :param demo_replay_order: order in which :meth:`pretrain` applies the demonstrations' segments:
        ``"chronological"`` (the paper) or ``"reverse"`` (a departure: latest first, so the goal's value
        reaches back along a whole demonstration in one pass)
    :param stats_window_size: window size for the rollout logging (episodes)
    :param tensorboard_log: folder for tensorboard logs (None: no logging)
    :param policy_kwargs: keyword arguments of the policy, e.g. ``bins`` for a Box observation space
    :param verbose: 0 silent, 1 training info, 2 debug
    :param seed: seed of every random draw (exploration, env); same seed and env → identical table
    :param device: accepted for SB3 compatibility; the table always lives on the CPU
    :param _init_setup_model: whether to build the table on construction (SB3's ``load`` passes False)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"TabularPolicy": TabularPolicy}
    policy: TabularPolicy
    #: the update rule and the collector: the two axes every concrete algorithm picks from
    rule_class: ClassVar[type[UpdateRule]]
    collector_class: ClassVar[type[Collector]]
    #: this algorithm's name in the presets and the CLI (``pwcqlb``); None: no preset applies
    preset_name: ClassVar[str | None] = None

    @_accept_sb3_keyword_env
    @_remember_explicit_arguments
    def __init__(
        self,
        env: GymEnv | str | None,
        policy: str | type[TabularPolicy] = "TabularPolicy",
        learning_rate: float | Schedule = 0.5,
        gamma: float = 0.99,
        discount_by: str = "steps",
        visit_decay: float = 0.8,
        first_update: str = "step",
        q_init: float | None = None,
        max_reward: float | None = None,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        exploration_fraction: float = 0.1,
        exploration_delta: int | list[int] | None = None,
        circular_actions: bool | list[bool] | None = None,
        exploration_actuators: str = "all",
        demo_epochs: int = 1,
        demo_replay_order: str = "chronological",
        demo_rule: str = "same",
        demonstrations: DemonstrationSource | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        env, policy = _accept_sb3_argument_order(env, policy, self.policy_aliases)
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device="cpu",
            support_multi_env=True,
            seed=seed,
        )
        self.gamma = gamma
        self.discount_by = discount_by
        self.visit_decay = visit_decay
        self.first_update = first_update
        self.q_init = q_init
        self.max_reward = max_reward
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_fraction = exploration_fraction
        self.exploration_delta = exploration_delta
        self.circular_actions = circular_actions
        self.exploration_actuators = exploration_actuators
        self.demo_epochs = demo_epochs
        self.demo_replay_order = demo_replay_order
        self.demo_rule = demo_rule
        self.demonstrations: Demonstrations | None = None
        self._demonstrations_replayed = False
        #: saved with the model, so :func:`sb3_pwcq.load_model` and the CLI can rebuild it without being told
        self.algorithm_name = type(self).__name__
        self.env_id = _env_id(self.env)
        # A silent logger until learn() configures the real one, so `model.logger` never raises.
        self._logger = Logger(folder=None, output_formats=[])
        self._rng_state: dict[str, Any] | None = None
        self._logger_from_pretrain = False
        #: each sub-env's ControlPeriod period while learn() discounts by elapsed time, else None (by steps)
        self._step_periods: list[float] | None = None
        self._n_updates = 0
        self._reset_log_accumulators()
        if self.env is not None:
            self._check_spaces()
        if _init_setup_model:  # SB3's load() restores the saved hyperparameters itself, then sets up
            if self.env is not None:
                self._apply_env_hook()
                self._apply_preset()
            self._check_hyperparameters()
            self._setup_model()
            if demonstrations is not None:
                self.demonstrations = as_demonstrations(demonstrations, self.observation_space, self.action_space)
                self._check_demonstration_spaces(self.demonstrations)
        self.exploration_rate = self.exploration_initial_eps

    # ------------------------------------------------------------------ construction and validation
    def _check_spaces(self) -> None:
        """Raise early on spaces the table cannot hold (the policy would, but with less context).

        The error is an :class:`~sb3_pwcq.grid.UnsupportedSpaceError`: a ``TypeError``, and an ``AssertionError``
        as SB3's algorithms raise for an unsupported space."""
        if not isinstance(self.action_space, spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
            raise UnsupportedSpaceError(
                f"{type(self).__name__} needs Discrete, MultiDiscrete or MultiBinary actions, got {self.action_space}; "
                "for a Box action space wrap the env in gymnasium.wrappers.DiscretizeAction."
            )
        if isinstance(self.action_space, spaces.MultiBinary):
            ActionCodec(self.action_space)  # raises SB3's message for a multi-dimensional MultiBinary
        if not isinstance(
            self.observation_space, spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary | spaces.Box
        ):
            raise UnsupportedSpaceError(
                f"{type(self).__name__} needs Discrete, MultiDiscrete, MultiBinary or Box observations, got "
                f"{self.observation_space}; flatten Dict/Tuple spaces (gymnasium.wrappers.FlattenObservation)."
            )

    def _apply_env_hook(self) -> None:
        """Fill what the caller left unset from ``env.unwrapped.pwcq_defaults``; explicit arguments win."""
        try:
            hook = self.env.get_attr("pwcq_defaults", indices=[0])[0] or {}
        except AttributeError:
            hook = {}
        unknown = set(hook) - set(HOOK_KEYS)
        if unknown:
            raise ValueError(f"pwcq_defaults has unknown keys {sorted(unknown)}; allowed: {HOOK_KEYS}.")
        if "bins" in hook and "bins" not in self.policy_kwargs:
            self.policy_kwargs = {**self.policy_kwargs, "bins": hook["bins"]}
        if self.circular_actions is None:
            self.circular_actions = hook.get("circular_actions")
        if self.max_reward is None:
            self.max_reward = hook.get("max_reward")

    def _apply_preset(self) -> None:
        """Fill every hyperparameter the caller did not give from the env's preset (the one the CLI and
        rl-zoo3 read too: :mod:`sb3_pwcq.presets`); explicit arguments win, ``policy_kwargs`` merge."""
        if self.preset_name is None or self.env_id is None:
            return
        for key, value in load_preset(self.env_id).hyperparameters_for(self.preset_name).items():
            if key == "policy_kwargs":
                self.policy_kwargs = {**value, **self.policy_kwargs}
            elif key not in self._explicit_arguments:
                setattr(self, key, value)

    def _check_hyperparameters(self) -> None:
        def require(ok: bool, message: str) -> None:
            if not ok:
                raise ValueError(f"{type(self).__name__}: {message}")

        require(0.0 <= self.gamma < 1.0, f"gamma={self.gamma} must lie in [0, 1).")
        require(self.visit_decay >= 0.0, f"visit_decay={self.visit_decay} must be ≥ 0 (0 turns it off).")
        if not callable(self.learning_rate):
            require(self.learning_rate >= 0.0, f"learning_rate={self.learning_rate} must be ≥ 0.")
        for name in ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction"):
            value = getattr(self, name)
            require(0.0 <= value <= 1.0, f"{name}={value} must lie in [0, 1].")
        _check_replay(self.demo_epochs, self.demo_replay_order, "demo_epochs", "demo_replay_order")
        require(
            self.first_update in FIRST_UPDATES, f"first_update={self.first_update!r}: choose one of {FIRST_UPDATES}."
        )
        require(self.demo_rule in DEMO_RULES, f"demo_rule={self.demo_rule!r}: choose one of {DEMO_RULES}.")
        require(self.discount_by in DISCOUNT_BY, f"discount_by={self.discount_by!r}: choose one of {DISCOUNT_BY}.")
        if self.q_init is not None:
            require(bool(np.isfinite(self.q_init)), f"q_init={self.q_init} must be finite.")
        if self.max_reward is not None:
            require(bool(np.isfinite(self.max_reward)), f"max_reward={self.max_reward} must be finite.")
        if self.env is not None:
            self.initial_q_value()  # raises for QHat without a start value
            StateGrid(self.observation_space, self.policy_kwargs.get("bins"))  # raises on a bad grid
            self._make_explorer(ActionCodec(self.action_space))  # raises on a bad δ / circular flags
            if self.discount_by == "elapsed_time":
                self._control_periods()  # raises for an env without a ControlPeriod wrapper

    def initial_q_value(self) -> float:
        """The value every table entry starts from."""
        if self.q_init is not None:
            return float(self.q_init)
        if self.rule_class is not MinimaxRule:
            return 0.0
        if self.max_reward is None:
            raise ValueError(
                f"{type(self).__name__} (Heger's minimax rule) can only lower values, so it needs an "
                "optimistic start: pass q_init=..., or max_reward=... (start = max_reward / (1 − gamma)), "
                "or give the env a pwcq_defaults hook with 'max_reward'."
            )
        return float(self.max_reward) / (1.0 - self.gamma)

    def _control_periods(self) -> list[float]:
        """Each sub-env's :class:`~sb3_pwcq.wrappers.ControlPeriod` ``period_s``: the time unit of
        ``discount_by="elapsed_time"`` (``ValueError`` naming the fix if a sub-env has no such wrapper)."""
        wrapped = self.env.env_is_wrapped(ControlPeriod)
        if not all(wrapped):
            raise ValueError(
                f"{type(self).__name__}: discount_by='elapsed_time' discounts each step by its measured duration, "
                "info['step_duration_s'] of a ControlPeriod wrapper, in its periods; "
                f"{wrapped.count(False)} of {len(wrapped)} envs have none. Wrap each env: "
                "sb3_pwcq.wrappers.ControlPeriod(env, period_s=0.04), or keep discount_by='steps'."
            )
        return [float(period) for period in self.env.get_attr("period_s")]

    def _make_explorer(self, codec: ActionCodec) -> EpsilonGreedy:
        circular = False if self.circular_actions is None else self.circular_actions
        return EpsilonGreedy(
            codec.actuator_table, codec.nvec, self.exploration_delta, circular, self.exploration_actuators
        )

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, with :class:`~sb3_pwcq.vec_env.ArrayCopyDummyVecEnv` for a plain env (that
        module says why)."""
        return BaseAlgorithm._wrap_env(vectorize(env, verbose, monitor_wrapper), verbose, monitor_wrapper)

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        self.policy = self.policy_class(self.observation_space, self.action_space, **self.policy_kwargs)
        self.policy.set_q_values(np.full_like(self.policy.q_values, self.initial_q_value()))
        self.policy.start_value = self.initial_q_value()
        self.explorer = self._make_explorer(self.policy.codec)
        self.rule = self.rule_class()
        self.collector = self.collector_class(self.n_envs, self.gamma)
        self._rng = RandomStream.seeded(self.seed)  # numpy's draws, in blocks (that module says why)
        if self._rng_state is not None:
            self._rng.bit_generator.state = self._rng_state
        self._current_lr = float(self.lr_schedule(self._current_progress_remaining))
        self._lr_varies = callable(self.learning_rate)  # a constant α needs no per-step schedule call
        self._replace_first = self.first_update == "replace"

    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed everything SB3 seeds, and this algorithm's own generator (exploration, tie draws)."""
        super().set_random_seed(seed)
        if seed is not None and hasattr(self, "_rng"):
            self._rng = RandomStream.seeded(seed)

    def _excluded_save_params(self) -> list[str]:
        # Rebuilt by _setup_model; the random state is saved as a plain dict (_rng_state) instead.
        excluded = ["explorer", "rule", "collector", "_rng", "exploration_schedule", "demonstrations"]
        return [*super()._excluded_save_params(), *excluded, *RUN_BOOKKEEPING]

    saves_reproducibly: ClassVar[bool] = True  #: :meth:`save` gives the same bytes for the same model

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save``, reproducibly: the same model gives the same bytes, whenever and in whichever process
        it is saved (:func:`sb3_pwcq.saving.save_model`: the archive canonical), and what only describes one
        ``learn()`` call (:data:`RUN_BOOKKEEPING`: its wall clock, the log window, the log accumulators) is left
        out, so a run resumed from a checkpoint saves the very bytes the uninterrupted run saves."""
        self._rng_state = self._rng.bit_generator.state
        save_model(self, path, exclude, include)

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        if force_reset or self.collector.n_envs != self.n_envs:
            self.collector = self.collector_class(self.n_envs, self.gamma)

    # ------------------------------------------------------------------ the table
    @property
    def q_table(self) -> np.ndarray:
        """The live Q-table, shape ``(n_states, n_actions)``: a read-only numpy view of the policy's buffer.

        Assign ``model.q_table = values`` to replace it (that keeps the greedy cache exact).
        """
        view = self.policy.q_values.view()
        view.flags.writeable = False
        return view

    @q_table.setter
    def q_table(self, values: np.ndarray) -> None:
        self.policy.set_q_values(values)

    def _update(self, cell: int, action: int, target: float) -> None:
        """One application of the rule to ``Q(cell, action)`` toward ``target``."""
        table = self.policy.table
        q = table.q_values.item(cell, action)
        visits = table.visits
        n = visits.item(cell, action)
        alpha = self._current_lr
        if self.visit_decay and self.rule.uses_step_size:
            alpha /= (1.0 + n) ** self.visit_decay
        table.write(cell, action, target if n == 0 and self._replace_first else self.rule(q, target, alpha), q)
        visits[cell, action] = n + 1
        self._n_updates += 1
        self._log_updates += 1
        self._log_td_sum += abs(target - q)
        self._log_lower += target < q

    def _close_segment(self, next_cell: int, terminated: bool, env_index: int = 0) -> None:
        """Pop the on-line collector's segment and update it toward ``return + γ^N max Q(next_cell, ·)``
        (no bootstrap on termination)."""
        cell, action, ret, discount, steps = self.collector.pop(env_index)
        self._apply_segment(
            cell, action, ret, discount, steps, None if terminated else self.policy.table.row_max[next_cell]
        )

    def _apply_segment(
        self, cell: int, action: int, ret: float, discount: float, steps: int, bootstrap: float | None
    ) -> None:
        """One (SMDP) update of ``Q(cell, action)`` toward ``ret + discount · bootstrap`` (``ret`` when
        ``bootstrap`` is None: the segment ended the episode)."""
        self._update(cell, action, ret if bootstrap is None else ret + discount * bootstrap)
        self._log_segments += 1
        self._log_hold_steps += steps

    # ------------------------------------------------------------------ acting
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy actions if ``deterministic``, else ε-greedy with the current rate and rule (as DQN)."""
        if deterministic:
            return self.policy.predict(observation, state, episode_start, deterministic=True)
        cells, vectorized = self.policy.observation_cells(observation)
        greedy = [self.policy.sample_greedy(cell, self._rng) for cell in cells.tolist()]
        chosen = [self.explorer.choose(a, self.exploration_rate, self._rng) for a in greedy]
        return self.policy.env_actions(np.array(chosen), vectorized), state

    def export_policy(self, path: str | pathlib.Path) -> pathlib.Path:
        """Write the greedy policy as a ``.npz`` that :func:`sb3_pwcq.deploy.load` runs with numpy alone (no
        torch, SB3 nor gymnasium, no pickle); its ``predict`` returns what ``predict(obs, deterministic=True)``
        returns here. The file format: :mod:`sb3_pwcq.deploy`.

        :param path: the file to write (``.npz`` is appended if the name lacks it)
        :return: the path written
        """
        from sb3_pwcq.deploy import export_policy

        return export_policy(self, path)

    # ------------------------------------------------------------------ learning
    def learn(
        self: SelfTabularAlgorithm,
        total_timesteps: int = 100_000,
        callback: MaybeCallback = None,
        log_interval: int = 100,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTabularAlgorithm:
        """Learn on-line for ``total_timesteps`` env steps (summed over sub-envs).

        :param total_timesteps: env steps to learn for
        :param callback: SB3 callback(s), called after each step's table update
        :param log_interval: dump the logs every this many episodes (and at the end)
        :param tb_log_name: tensorboard run name (default: the class name)
        :param reset_num_timesteps: False continues the previous ``learn()`` (counters, held actions)
        :param progress_bar: show a tqdm/rich progress bar
        """
        # the env may have been set since construction: its periods are read (and checked) before any work
        by_time = self.discount_by == "elapsed_time" and self.env is not None
        self._step_periods = self._control_periods() if by_time else None
        if self.demonstrations is not None and not self._demonstrations_replayed:
            self.pretrain(self.demonstrations)  # the constructor's recording, before the first step
        env_is_reset = reset_num_timesteps or self._last_obs is None
        reuse_pretrain_logger, self._logger_from_pretrain = self._logger_from_pretrain, False
        if reuse_pretrain_logger:  # the first learn() after pretrain() writes into the same run
            self._custom_logger = True
        try:
            total_timesteps, callback = self._setup_learn(
                total_timesteps, callback, reset_num_timesteps, tb_log_name or type(self).__name__, progress_bar
            )
        finally:
            if reuse_pretrain_logger:
                self._custom_logger = False
        if env_is_reset:
            self.collector.reset()
        self._last_cells = self.policy.grid.cell_list(self._last_obs)
        self._episodes_at_last_dump = self._episode_num
        callback.on_training_start(locals(), globals())
        # learn(callback=None): SB3's stand-in callback does nothing with the step's locals, so they are not handed over
        step_callback = None if type(callback) is ConvertCallback and callback.callback is None else callback
        if step_callback is None and isinstance(self.env, ArrayCopyDummyVecEnv) and self.env.num_envs == 1:
            self._learn_one_env(total_timesteps, log_interval)
        while self.num_timesteps < total_timesteps:
            keep_going = self._collect_step(step_callback)
            if log_interval and self._episode_num - self._episodes_at_last_dump >= log_interval:
                self._dump_logs()
            if not keep_going:
                break
        if self._log_updates or self._episode_num > self._episodes_at_last_dump:
            self._dump_logs()
        # SB3's algorithms leave their last train/ values in the logger after learn(); so do we, for the counters
        # (model.logger.name_to_value["train/n_updates"]). The next dump records them afresh.
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if self.rule.uses_step_size:
            self.logger.record("train/learning_rate", self._current_lr)
        callback.on_training_end()
        return self

    def _collect_step(self, callback: BaseCallback | None) -> bool:
        """One env step of every sub-env: choose, step, update; returns the callback's verdict (True without one).

        Every env step pays for this function, so it binds what it uses once and calls the VecEnv's
        ``step_async``/``step_wait`` itself (what ``VecEnv.step`` does)."""
        collector, cells, policy, rng, env = self.collector, self._last_cells, self.policy, self._rng, self.env
        held, n_envs = collector.held, self.n_envs
        for i in range(n_envs):
            if held[i] < 0:
                greedy = policy.table.sample_greedy(cells[i], rng)
                collector.begin(i, cells[i], self.explorer.choose(greedy, self.exploration_rate, rng))
        actions = policy.codec.to_env_from_list(held)
        env.step_async(actions)
        new_obs, rewards, dones, infos = env.step_wait()
        try:
            next_cells = [policy.grid.batch_cell(new_obs)] if n_envs == 1 else policy.grid.cell_list(new_obs)
        except ValueError:  # a sensor fault: the env moved on, so the next learn() must start afresh
            self._last_obs = None
            self.collector.reset()
            raise
        observe = self._observe if self._step_periods is None else self._observe_elapsed
        if n_envs == 1:
            done = bool(dones[0])
            observe(0, next_cells[0], rewards.item(0), done, infos[0])
            self._episode_num += done
            episode_ended = done or infos[0].get("episode") is not None
        else:
            for i, (reward, done) in enumerate(zip(rewards.tolist(), dones.tolist(), strict=True)):
                observe(i, next_cells[i], reward, done, infos[i])
                self._episode_num += done
            episode_ended = True
        self.num_timesteps += n_envs
        self._last_obs, self._last_cells, self._last_episode_starts = new_obs, next_cells, dones
        if episode_ended:  # SB3's buffers take an info's "episode", and "is_success" at a done: else a no-op
            self._update_info_buffer(infos, dones)
        self._advance_progress()
        if callback is None:
            return True
        callback.update_locals(
            {"actions": actions, "new_obs": new_obs, "rewards": rewards, "dones": dones, "infos": infos}
        )
        return callback.on_step()

    def _learn_one_env(self, total_timesteps: int, log_interval: int) -> None:
        """:meth:`_collect_step`'s loop for one :class:`~sb3_pwcq.vec_env.ArrayCopyDummyVecEnv` and no callback.

        The same steps, draws and updates, but the env is stepped with ``step_lent``: with no callback, nothing
        keeps a step's observation batch, rewards, dones or infos past the step, so the copies ``step_wait``
        hands out are not made; the learner copies what it keeps (an ended episode's info, the last
        observation when the loop stops). If it stops after the env stepped and before the learner took the
        step in (a sensor fault, an interrupt), the next ``learn()`` starts afresh, as after a sensor fault.

        With the per-step collector every segment is the step itself, so (unless a subclass replaced a link of
        the update chain) the step goes straight to ``_apply_segment`` with the collector's one-step segment,
        and no segment is left open between steps. With ``discount_by="elapsed_time"`` every step takes the
        general path, through :meth:`_observe_elapsed`.
        """
        env, policy, collector, rng = self.env, self.policy, self.collector, self._rng
        buffer, held, observe, apply_segment = (
            env.observation_buffer,
            collector.held,
            self._observe,
            self._apply_segment,
        )
        row_max, reached, one_step = policy.table.row_max, self._reached, getattr(collector, "one_step", None)
        if self._update_chain_replaced():
            one_step = None
        if self._step_periods is not None:  # each step brings its own discount: the general path books it
            observe, one_step = self._observe_elapsed, None
        batch_cell, to_env, sample_greedy, choose = (
            policy.grid.batch_cell,
            policy.codec.to_env_from_list,
            policy.table.sample_greedy,
            self.explorer.choose,
        )
        cell, last_done, stepped = self._last_cells[0], None, False
        try:
            while self.num_timesteps < total_timesteps:
                if one_step is not None:
                    action = choose(sample_greedy(cell, rng), self.exploration_rate, rng)
                else:
                    if held[0] < 0:
                        collector.begin(0, cell, choose(sample_greedy(cell, rng), self.exploration_rate, rng))
                    action = held[0]
                reward, done, info = env.step_lent(to_env([action]))
                stepped = True
                next_cell = batch_cell(buffer)
                if one_step is not None:
                    bootstrap_cell, terminated = reached(next_cell, done, info)
                    bootstrap = None if terminated else row_max[bootstrap_cell]
                    apply_segment(cell, action, *one_step(reward), bootstrap)
                else:
                    observe(0, next_cell, reward, done, info)
                self._episode_num += done
                self.num_timesteps += 1
                cell, last_done, stepped = next_cell, done, False
                if done or info.get("episode") is not None:  # as in _collect_step
                    self._update_info_buffer(copy_infos([info]), np.array([done]))
                self._advance_progress()
                if log_interval and self._episode_num - self._episodes_at_last_dump >= log_interval:
                    self._dump_logs()
        finally:
            if stepped:
                self._last_obs = None
                collector.reset()
            elif last_done is not None:
                self._last_obs, self._last_cells = buffer.copy(), [cell]
                self._last_episode_starts = np.array([last_done])

    def _advance_progress(self) -> None:
        """After a step: the remaining progress (``BaseAlgorithm._update_current_progress_remaining``'s formula,
        inline), then ε and, if it is scheduled, α."""
        self._current_progress_remaining = progress = 1.0 - float(self.num_timesteps) / float(self._total_timesteps)
        self.exploration_rate = self.exploration_schedule(progress)
        if self._lr_varies:
            self._current_lr = float(self.lr_schedule(progress))

    def _observe(self, env_index: int, next_cell: int, reward: float, done: bool, info: dict) -> None:
        """Add one step to the env's segment and close it if the collector says so."""
        next_cell, terminated = self._reached(next_cell, done, info)
        if self.collector.add(env_index, reward, next_cell, done):
            self._close_segment(next_cell, terminated, env_index)

    def _observe_elapsed(self, env_index: int, next_cell: int, reward: float, done: bool, info: dict) -> None:
        """:meth:`_observe` when discounting by elapsed time (it takes ``_observe``'s place in the update chain):
        the step is booked with the factor ``γ^(info["step_duration_s"] / period_s)`` instead of ``γ``. With a
        duration of exactly one period the factor is ``γ`` itself (``γ ** 1.0``), so the update is the same
        floats as by steps."""
        try:
            duration = info["step_duration_s"]
        except KeyError:
            raise KeyError(
                f"{type(self).__name__}: discount_by='elapsed_time' needs info['step_duration_s'] on every step; "
                "this step's info has none (a wrapper outside ControlPeriod replaced the info?)."
            ) from None
        step_discount = self.gamma ** (duration / self._step_periods[env_index])
        next_cell, terminated = self._reached(next_cell, done, info)
        if self.collector.add_with_discount(env_index, reward, next_cell, done, step_discount):
            self._close_segment(next_cell, terminated, env_index)

    def _reached(self, next_cell: int, done: bool, info: dict) -> tuple[int, bool]:
        """The cell a step bootstraps from, and whether its episode terminated. A truncated episode bootstraps
        from its last real observation, not from the reset one."""
        terminated = done and not info.get("TimeLimit.truncated", False)
        if done and not terminated:
            next_cell = self.policy.grid.cell(info["terminal_observation"])
        return next_cell, terminated

    def _update_chain_replaced(self) -> bool:
        """Whether a subclass or the instance itself replaced a link of the on-line update chain
        (``_observe`` → ``_close_segment`` → ``_apply_segment``)."""
        return any(
            name in vars(self) or getattr(type(self), name) is not getattr(TabularAlgorithm, name)
            for name in ("_observe", "_close_segment", "_apply_segment")
        )

    # ------------------------------------------------------------------ the supervised phase
    def pretrain(
        self: SelfTabularAlgorithm,
        demonstrations: Demonstrations,
        n_epochs: int | None = None,
        replay_order: str | None = None,
    ) -> SelfTabularAlgorithm:
        """Replay recorded transitions through this algorithm's own rule and collector (the paper's first phase).

                Per-step algorithms update every transition. Piecewise-constant ones replay the recording as held
                actions: a segment ends when the cell changes or the episode ends (an ordinary SMDP update), or
                when the demonstrator changes its action inside the same cell ``s``. In that last case the held
                action ``a`` is closed with the target ``Σ γ^(i−1) r_i + γ^N Q(s, a_next)``: it bootstraps from the
                action the demonstrator switched to, never from ``Q(s, a)`` itself (which would be a self-update).

                The segments are cut once, in time order; each target is computed from the table as it stands when
                that segment is applied. In ``"reverse"`` order the segments are applied latest first (last episode
                first, and each episode from its end), so the value of reaching the goal travels back along a whole
                demonstration in one pass instead of one segment per pass.

                Each transition's (cell, action) is also counted in the policy's ``demo_action_counts`` (what
                ``uninformed_action="demonstrated"`` consults), once per call whatever ``n_epochs``.

        Logs ``pretrain/...`` keys to the model's logger (configuring it as ``learn()`` would, if needed)
                and does not advance ``num_timesteps``.

                :param demonstrations: the recording (its spaces must be this model's)
                :param n_epochs: number of passes over the recording (default: the model's ``demo_epochs``)
                :param replay_order: ``"chronological"`` or ``"reverse"`` (default: the model's ``demo_replay_order``)
        """
        n_epochs = self.demo_epochs if n_epochs is None else n_epochs
        replay_order = self.demo_replay_order if replay_order is None else replay_order
        self._check_demonstration_spaces(demonstrations)
        _check_replay(n_epochs, replay_order, "n_epochs", "replay_order")
        self._warn_if_start_above_demonstrations(demonstrations)
        self._demonstrations_replayed = True
        # what the demonstrator did in each cell: the greedy policy's fallback where the table holds no evidence
        self.policy.count_demonstrated(
            self.policy.grid.cells(demonstrations.observations), self.policy.codec.to_index(demonstrations.actions)
        )
        segments = self._demonstration_segments(demonstrations)
        if replay_order == "reverse":
            segments.reverse()
        if not self._custom_logger and not self._logger_from_pretrain:  # the next learn() continues this run
            self._logger = configure_logger(self.verbose, self.tensorboard_log, type(self).__name__)
            self._logger_from_pretrain = True
        self._reset_log_accumulators()
        row_max, table = self.policy.row_max, self.policy.q_values
        online_rule = self.rule
        if self.demo_rule == "standard":
            self.rule = StandardRule()
        try:
            for _ in range(n_epochs):
                for cell, action, ret, discount, steps, next_cell, terminated, next_action in segments:
                    # bootstrap from the cell reached, or from the action switched to inside the cell
                    bootstrap = row_max[next_cell] if next_action < 0 else table.item(cell, next_action)
                    self._apply_segment(cell, action, ret, discount, steps, None if terminated else bootstrap)
        finally:
            self.rule = online_rule
        self.logger.record("pretrain/transitions", len(demonstrations) * n_epochs)
        self.logger.record("pretrain/episodes", demonstrations.n_episodes * n_epochs)
        self._record_update_stats("pretrain")
        self.logger.dump(step=self.num_timesteps)
        return self

    def _warn_if_start_above_demonstrations(self, demonstrations: Demonstrations) -> None:
        """Untried actions keep the start value: above every demonstrated return, they outrank what was shown."""
        start, best = self.initial_q_value(), demonstrations.best_return(self.gamma)
        if start > best:
            warnings.warn(
                f"{type(self).__name__}: the table starts at {start:g}, above every discounted return the "
                f"demonstrations reached (best {best:.1f}), so untried actions will outrank the demonstrated "
                "ones and the greedy policy will ignore them. Start the table low, e.g. q_init = (smallest reward)"
                " / (1 − gamma).",
                UserWarning,
                stacklevel=3,
            )

    def _demonstration_segments(self, demonstrations: Demonstrations) -> list[tuple]:
        """Cut the recording into this algorithm's segments, in time order, with the collector that learns.

        Each segment is ``(cell, action, return, discount, steps, next cell, terminated, next action)``;
        ``next action`` is the action the demonstrator switched to inside ``cell`` (the segment bootstraps
        from ``Q(cell, next action)``), or −1 when the segment bootstraps from ``max Q(next cell, ·)``.
        """
        cells = self.policy.grid.cell_list(demonstrations.observations)
        next_cells = self.policy.grid.cell_list(demonstrations.next_observations)
        actions = self.policy.codec.to_index(demonstrations.actions).tolist()
        ends = (demonstrations.terminated | demonstrations.truncated).tolist()
        terminated, rewards = demonstrations.terminated.tolist(), demonstrations.rewards.tolist()
        replay, segments = self.collector_class(1, self.gamma), []
        for t, action in enumerate(actions):
            held, start = replay.held[0], replay.start[0]
            if held >= 0 and action != held:  # switched inside the cell: bootstrap from Q(s, a_next)
                segments.append((*replay.pop(0), start, False, action))
            if replay.held[0] < 0:
                replay.begin(0, cells[t], action)
            replay.accumulate(0, rewards[t])
            if replay.segment_ends(0, next_cells[t], ends[t]):
                segments.append((*replay.pop(0), next_cells[t], terminated[t], -1))
        return segments

    def _check_demonstration_spaces(self, demonstrations: Demonstrations) -> None:
        for kind, ours, theirs in (
            ("observation", self.observation_space, demonstrations.observation_space),
            ("action", self.action_space, demonstrations.action_space),
        ):
            if space_to_json(ours) != space_to_json(theirs):
                raise ValueError(
                    f"The demonstrations' {kind} space {theirs} is not this model's {ours}; record them on the "
                    "same env."
                )

    def replace_last_observation(self, observation: np.ndarray) -> None:
        """Tell the learner that the training env now shows ``observation`` (shape ``(n_envs, ...)``).

        For callbacks that step the training env themselves between two learning episodes (the
        exploitation protocol): segments in progress are dropped, learning resumes from this observation.
        """
        self._last_obs = observation
        self._last_cells = self.policy.grid.cell_list(observation)
        self.collector.reset()

    def truncate_open_segments(self) -> int:
        """End every held action's segment as a truncation: one update that bootstraps from the cell the last
        step reached, as a time limit does. What an operator's stop does to the episode in progress on a robot
        whose episode cannot be continued (:mod:`sb3_pwcq.checkpoints`); the next ``learn()`` starts afresh.

        :return: how many segments were closed
        """
        if self._last_obs is None:  # the last step never reached the learner (an interrupt inside env.step)
            return 0
        open_envs = [i for i, action in enumerate(self.collector.held) if action >= 0]
        for env_index in open_envs:
            self._close_segment(self._last_cells[env_index], False, env_index)
        self._last_obs = None  # the episode is over: the next learn() resets the env
        return len(open_envs)

    # ------------------------------------------------------------------ logging
    def _reset_log_accumulators(self) -> None:
        self._log_updates = 0
        self._log_td_sum = 0.0
        self._log_lower = 0
        self._log_segments = 0
        self._log_hold_steps = 0

    def dump_logs(self) -> None:
        """Write the logs now (SB3's public name, which ``LogEveryNTimesteps`` calls)."""
        self._dump_logs()

    def _dump_logs(self) -> None:
        """Write SB3's usual keys plus the tabular ones, then clear the accumulators."""
        elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        log = self.logger.record
        if self.ep_info_buffer:
            log("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in self.ep_info_buffer]))
            log("rollout/ep_len_mean", safe_mean([ep["l"] for ep in self.ep_info_buffer]))
        if self.ep_success_buffer:  # the envs report info["is_success"] at the end of an episode
            log("rollout/success_rate", safe_mean(self.ep_success_buffer))
        log("rollout/exploration_rate", self.exploration_rate)
        log("time/episodes", self._episode_num, exclude="tensorboard")
        log("time/fps", fps)
        log("time/time_elapsed", int(elapsed), exclude="tensorboard")
        log("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        if self.rule.uses_step_size:
            log("train/learning_rate", self._current_lr)
        self._record_update_stats("train")
        self.logger.dump(step=self.num_timesteps)
        self._episodes_at_last_dump = self._episode_num

    def _record_update_stats(self, prefix: str) -> None:
        """Record the table statistics accumulated since the last dump under ``prefix/``, then clear them."""
        log = self.logger.record
        log(f"{prefix}/n_updates", self._n_updates, exclude="tensorboard")
        log(f"{prefix}/q_mean", float(self.policy.q_values.mean()))
        if self._log_updates:
            log(f"{prefix}/td_error", self._log_td_sum / self._log_updates)
            if self.rule.logs_lower_bound_fraction:
                log(f"{prefix}/lower_bound_fraction", self._log_lower / self._log_updates)
        if self.collector.logs_hold_steps and self._log_segments:
            log(f"{prefix}/hold_steps_mean", self._log_hold_steps / self._log_segments)
        self._reset_log_accumulators()


REPLAY_ORDERS = ("chronological", "reverse")
FIRST_UPDATES = ("step", "replace")
DEMO_RULES = ("same", "standard")
DISCOUNT_BY = ("steps", "elapsed_time")


def _check_replay(n_epochs: Any, order: Any, epochs_name: str, order_name: str) -> None:
    """Validate a number of passes over the demonstrations and their replay order."""
    if not isinstance(n_epochs, int | np.integer) or isinstance(n_epochs, bool) or n_epochs < 1:
        raise ValueError(f"{epochs_name}={n_epochs!r} must be an int ≥ 1.")
    if order not in REPLAY_ORDERS:
        raise ValueError(f"{order_name}={order!r}: choose one of {REPLAY_ORDERS}.")


def _accept_sb3_argument_order(
    env: Any, policy: Any, aliases: dict[str, type[BasePolicy]]
) -> tuple[Any, str | type[BasePolicy]]:
    """Accept SB3's positional order ``Algo("TabularPolicy", env)`` as well as ``Algo(env)``."""
    env_is_policy = (isinstance(env, str) and env in aliases) or (isinstance(env, type) and issubclass(env, BasePolicy))
    if env_is_policy and not (isinstance(policy, str) and policy in aliases):
        return policy, env
    return env, policy


def _env_id(env: Any) -> str | None:
    """The registered id of a VecEnv's first env, if it has one."""
    if env is None:
        return None
    try:
        spec = env.get_attr("spec", indices=[0])[0]
    except AttributeError:
        return None
    return spec.id if spec is not None else None
